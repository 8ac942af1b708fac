"""Cohort batch on a real Dask LocalCluster: failure isolation, incremental re-runs."""

from __future__ import annotations

import json
import shutil

import pandas as pd
import pytest

from analysis.__main__ import main
from analysis.batch import COHORT_DIR, discover_subjects, input_hash, run_batch
from analysis.synth import write_simulated_subject
from tests.analysis.conftest import SMALL_CONDITIONS

OPTS = {"methods": ["CLDF_t"]}


@pytest.fixture()
def cohort(sim_subject, tmp_path):
    root = tmp_path / "root"
    root.mkdir()
    shutil.copytree(sim_subject, root / "S01")
    # a second subject of its own (a copy of S01 under another name is refused: the
    # run files name their subject)
    write_simulated_subject(root / "S02", "S02", conditions=SMALL_CONDITIONS, n_runs=3, seed=8)
    bad = sorted((root / "S02").glob("*SI-ftfd*.parquet"))[0]
    bad.write_bytes(b"garbage")                         # one bad file: S02 is partial
    (root / "S03").mkdir()
    (root / "S03" / "S03_SI-t_meas_r001.parquet").write_bytes(b"PAR1")  # nothing usable
    (root / "notes").mkdir()                            # not a subject folder
    return root, bad


@pytest.mark.slow
def test_batch_isolates_failures_and_skips_unchanged_subjects(cohort, tmp_path):
    root, bad = cohort
    out = tmp_path / "out"
    assert [p.name for p in discover_subjects(root)] == ["S01", "S02", "S03"]
    # real LocalCluster, 2 worker processes × 1 thread
    s = run_batch(root, out, n_workers=2, threads_per_worker=1, processes=True, progress=False,
                  report=False, **OPTS)
    status = {r["subject"]: r for r in s.records}
    assert not s.ok
    assert status["S01"]["status"] == "ok"
    assert status["S02"]["status"] == "partial" and status["S02"]["n_issues"] == 1
    assert status["S03"]["status"] == "failed"
    assert "no usable measurement runs" in status["S03"]["message"]
    assert "processes" in s.cluster
    issues = pd.read_parquet(out / "S02" / "issues.parquet")
    assert list(issues["item"]) == [bad.name]
    cohort = pd.read_parquet(out / COHORT_DIR / "summary.parquet")
    assert sorted(set(cohort["subject"])) == ["S01", "S02"] and len(cohort) == 4
    assert set(pd.read_csv(out / COHORT_DIR / "status.csv")["status"]) == {"ok", "partial", "failed"}
    assert "S03 " in s.text() and "FAILED" in s.text()

    # unchanged inputs: skipped; this time on an existing cluster given by its address
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=":0") as lc:
        s2 = run_batch(root, out, scheduler=lc.scheduler_address, progress=False, report=False, **OPTS)
    assert s2.cluster == f"scheduler {lc.scheduler_address}"
    st2 = {r["subject"]: r["status"] for r in s2.records}
    assert st2 == {"S01": "unchanged", "S02": "unchanged", "S03": "failed"}
    assert not s2.ok  # S02 was partial and still is
    # --force re-analyses; a changed input is re-analysed without it
    s3 = run_batch(root, out, n_workers=1, processes=False, progress=False, report=False,
                   force=True, subjects=["S01"], **OPTS)
    assert [r["status"] for r in s3.records] == ["ok"] and s3.ok
    before = input_hash(root / "S01", OPTS)
    (root / "S01" / "session.json").unlink()  # now runs are selected from their metadata
    assert input_hash(root / "S01", OPTS) != before
    s4 = run_batch(root, out, n_workers=1, processes=False, progress=False, report=False,
                   subjects=["S01"], **OPTS)
    assert [r["status"] for r in s4.records] == ["ok"]
    assert json.loads((out / "S01" / "result.json").read_text())["source"] == "metadata"
    # a file the manifest lists but that is gone makes the subject partial
    sorted((root / "S02").glob("*DI-ft*.parquet"))[0].unlink()
    s5 = run_batch(root, out, n_workers=1, processes=False, progress=False, report=False,
                   subjects=["S02"], **OPTS)
    assert s5.records[0]["n_issues"] == 2 and not s5.ok


@pytest.mark.slow
def test_batch_command_line_exit_status(cohort, tmp_path, capsys):
    root, bad = cohort
    rc = main(["batch", str(root), "--out", str(tmp_path / "o"), "--workers", "2", "--no-processes",
               "--quiet", "--no-report", "--methods", "none"])
    assert rc == 7  # ExitCode.PARTIAL: something failed
    text = capsys.readouterr().out
    assert "S03" in text and "failed" in text
    shutil.rmtree(root / "S03")
    bad.unlink()
    (root / "S02" / "session.json").unlink()  # it lists the bad file
    rc = main(["batch", str(root), "--out", str(tmp_path / "o2"), "--workers", "2", "--no-processes",
               "--quiet", "--no-report", "--methods", "none"])
    assert rc == 0
