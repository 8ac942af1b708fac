"""Analysis checks what it is given: the subject a run belongs to, runs used twice, runs
of a condition that disagree, samples that disagree with their own metadata, and files
that cannot be verified.  Each refusal is one line naming the file."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from analysis.loading import load_run, select_runs
from analysis.subject import analyse_subject
from experiment.runfile import META_KEY
from hoid.errors import DataError
from hoid.exitcodes import ExitCode
from tests.analysis.test_loading import _rewrite


@pytest.fixture()
def subject(sim_subject, tmp_path):
    folder = tmp_path / "S01"
    shutil.copytree(sim_subject, folder)
    return folder


def _runs(folder, cond):
    return sorted(folder.glob(f"*_{cond}_meas_*.parquet"))


def _replace(path, **kw):
    """Rewrite ``path`` in place through :func:`_rewrite` (consistent checksum)."""
    tmp = path.with_name("tmp.bin")
    path.rename(tmp)
    _rewrite(tmp, path, **kw)
    tmp.unlink()
    return path


def _meta(path):
    return json.loads(pq.read_schema(path).metadata[META_KEY])


def _errors(sel):
    return {f: m for f, m in sel.errors}


def test_a_copied_subject_folder_is_refused_and_batch_fails_it(subject, tmp_path, capsys):
    from analysis.__main__ import main

    root = subject.parent
    shutil.copytree(subject, root / "B3")  # cp -r d/S01 d/B3: not a second subject
    with pytest.raises(DataError, match="session manifest is of subject 'S01', but it is in "
                                        "folder 'B3'"):
        select_runs(root / "B3")
    (root / "B3" / "session.json").unlink()  # without the manifest each run says it
    sel = select_runs(root / "B3")
    assert not sel.runs and len(sel.errors) == 6
    assert all("the run is of subject 'S01', but it is in folder 'B3'" in m
               for m in _errors(sel).values())
    (root / "empty").mkdir()   # folders batch does not analyse are named, not passed over
    (root / ".hidden").mkdir()
    rc = main(["batch", str(root), "--out", str(tmp_path / "out"), "--workers", "1",
               "--no-processes", "--quiet", "--no-report", "--methods", "CLDF_t"])
    out = capsys.readouterr().out
    assert rc == ExitCode.PARTIAL
    status = pd.read_csv(tmp_path / "out" / "_cohort" / "status.csv").set_index("subject")
    assert status.loc["S01", "status"] == "ok" and status.loc["B3", "status"] == "failed"
    summary = pd.read_parquet(tmp_path / "out" / "_cohort" / "summary.parquet")
    assert set(summary["subject"]) == {"S01"}  # S01 counted once
    assert "B3" in out and "FAILED" in out
    assert f"{root / 'empty'}: not analysed: no run files" in out
    assert f"{root / '.hidden'}: not analysed: a hidden folder" in out


def test_a_run_in_two_subject_folders_is_counted_once_in_a_batch(subject, tmp_path, capsys):
    """``cp -r d/S01 d/B3`` after S01 was analysed, B3 holding an earlier result of its
    own: B3 fails (exit 7) in one line naming its file and S01's, and the cohort counts
    S01's runs once."""
    from analysis.__main__ import main

    root, out = subject.parent, tmp_path / "out"
    argv = ["batch", str(root), "--out", str(out), "--workers", "1", "--no-processes",
            "--quiet", "--no-report", "--methods", "CLDF_t"]
    assert main(argv) == ExitCode.OK
    n_rows = len(pd.read_parquet(out / "_cohort" / "summary.parquet"))
    shutil.copytree(subject, root / "B3")
    shutil.copytree(out / "S01", out / "B3")  # what an earlier batch left for B3
    capsys.readouterr()
    assert main(argv) == ExitCode.PARTIAL
    text = capsys.readouterr().out
    status = pd.read_csv(out / "_cohort" / "status.csv").set_index("subject")
    assert status.loc["S01", "status"] == "unchanged" and status.loc["B3", "status"] == "failed"
    line = next(x for x in text.splitlines() if x.strip().startswith("B3 "))
    first = _runs(subject, "DI-ft")[0]
    assert (f"{root / 'B3' / first.name}: the same run as {first} (data checksum" in line
            and "its subject id is 'S01'" in line and "subject B3 is not analysed" in line), line
    assert "(and 5 more runs that other folders hold)" in line
    summary = pd.read_parquet(out / "_cohort" / "summary.parquet")
    assert set(summary["subject"]) == {"S01"} and len(summary) == n_rows


def test_a_run_whose_ids_were_rewritten_names_both_folders(subject, tmp_path):
    from analysis.checks import shared_runs

    src = _runs(subject, "SI-ftfd")[0]
    (tmp_path / "S02").mkdir()
    twin = _rewrite(src, tmp_path / "S02" / src.name.replace("S01", "S02"),
                    meta_update={"subject": "S02"})  # the same samples, another subject id
    found = shared_runs([subject, tmp_path / "S02"])
    assert sorted(found) == ["S01", "S02"]
    assert found["S01"].startswith(f"{src}: the same run as {twin}")
    assert found["S02"].startswith(f"{twin}: the same run as {src}")
    assert all("cannot tell which folder is its own" in m for m in found.values())
    assert shared_runs([subject]) == {}  # within one folder: refuse_duplicates' case


def test_a_run_of_another_subject_is_refused(subject):
    victim = _runs(subject, "DI-ft")[1]
    _replace(victim, meta_update={"subject": "S09"})
    sel = select_runs(subject)
    assert [r.path.name for r in sel.runs["DI-ft"]] == [p.name for p in _runs(subject, "DI-ft")
                                                         if p != victim]
    assert list(_errors(sel)) == [victim.name]
    assert f"{victim}: the run is of subject 'S09'" in sel.errors[0][1]
    with pytest.raises(DataError, match="subject 'S09'"):
        select_runs(subject, strict=True)


def test_a_run_used_twice_is_refused(subject):
    (subject / "session.json").unlink()
    src = _runs(subject, "SI-ftfd")[0]
    twin = subject / src.name.replace("_r001", "_r091")
    shutil.copy(src, twin)  # the same run under a second name
    sel = select_runs(subject)
    assert len(sel.runs["SI-ftfd"]) == 3
    assert list(_errors(sel)) == [twin.name]
    assert f"the same data as {src.name}" in sel.errors[0][1]


@pytest.mark.parametrize("change, what", [
    ({"plant": {"kind": "double_integrator", "K": 50.0}}, "plant"),
    ({"preview_time": 1.0}, "preview time"),
])
def test_one_run_of_a_condition_with_other_settings_is_refused(subject, change, what):
    victim = _runs(subject, "DI-ft")[2]
    meta = _meta(victim)
    if "plant" in change:
        change = {"plant": {**meta["plant"], "K": 1e3}}
    _replace(victim, meta_update=change)
    sel = select_runs(subject)
    assert len(sel.runs["DI-ft"]) == 2 and victim not in [r.path for r in sel.runs["DI-ft"]]
    assert list(_errors(sel)) == [victim.name]
    assert f"condition 'DI-ft' run with {what}" in sel.errors[0][1]


def test_without_a_majority_every_disagreeing_run_is_refused(subject):
    a, b, c = _runs(subject, "DI-ft")
    _replace(a, meta_update={"preview_time": 1.0})
    _replace(b, meta_update={"preview_time": 1.5})
    sel = select_runs(subject)
    assert "DI-ft" not in sel.runs and set(_errors(sel)) == {a.name, b.name, c.name}
    assert all("no value is shared by most runs" in m for m in _errors(sel).values())


@pytest.mark.parametrize("key", ["phase", "amplitude"])
def test_forcing_metadata_changed_after_the_run_is_refused(subject, key):
    victim = _runs(subject, "SI-ftfd")[0]
    meta = _meta(victim)
    tg = dict(meta["forcing"]["target"])
    tg[key] = list(np.asarray(tg[key]) + (0.3 if key == "phase" else 0.01))
    _replace(victim, meta_update={"forcing": {**meta["forcing"], "target": tg}})
    with pytest.raises(DataError, match=f"{victim.name}: f_t is not the target forcing its "
                                        "metadata declare"):
        load_run(victim)
    sel = select_runs(subject)
    assert list(_errors(sel)) == [victim.name] and len(sel.runs["SI-ftfd"]) == 2


def test_samples_that_disagree_with_their_metadata_are_refused(subject, good_cols=None):
    runs = _runs(subject, "DI-ft")
    cols = {n: pq.read_table(runs[0]).column(n).to_numpy().copy() for n in ("e", "k")}
    e = cols["e"].copy()
    e[500] += 1e-6  # e must be f_t - x
    _replace(runs[0], columns={"e": e})
    with pytest.raises(DataError, match=r"e is not f_t − x \(max deviation 1e-06 inch"):
        load_run(runs[0])
    k = pq.read_table(runs[1]).column("k").to_numpy().copy()
    k[300:] += 1  # a gap in k
    _replace(runs[1], columns={"k": k})
    with pytest.raises(DataError, match="column 'k' is not 0, 1, …, .*row 300 holds 301"):
        load_run(runs[1])
    _replace(runs[2], meta_update={"timing_verdict": "ok"})
    with pytest.raises(DataError, match="timing_verdict = 'ok'; allowed: null or a JSON object"):
        load_run(runs[2])
    sel = select_runs(subject)
    assert "DI-ft" not in sel.runs and set(_errors(sel)) == {p.name for p in runs}


def test_a_format_1_file_is_used_and_listed_as_unverifiable(subject, tmp_path):
    from analysis.tables import subject_tables

    victim = _runs(subject, "SI-ftfd")[1]
    table = pq.read_table(victim)
    meta = json.loads(table.schema.metadata[META_KEY])
    meta["format_version"] = 1  # no checksum: what the file holds cannot be verified
    victim.unlink()
    pq.write_table(table.replace_schema_metadata({META_KEY: json.dumps(meta).encode()}), victim)
    sel = select_runs(subject)
    assert len(sel.runs["SI-ftfd"]) == 3 and not sel.errors
    assert sel.unverifiable == [(victim.name, sel.unverifiable[0][1])]
    assert "cannot be verified" in sel.unverifiable[0][1]
    res = analyse_subject(subject, methods=["CLDF_t"])
    issues = subject_tables(res)["issues"]
    row = issues[issues["kind"] == "unverifiable"]
    assert list(row["item"]) == [victim.name]
