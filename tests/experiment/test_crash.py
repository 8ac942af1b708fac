"""Crash safety: SIGKILL of a running session loses at most the last second of samples;
`recover` and `--resume` work afterwards; an error inside a run leaves its journal."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hoid.exitcodes import ExitCode

from experiment import runfile as rf
from experiment.replay import replay_run
from experiment.session import Session, SessionOptions

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_sigkill_loses_at_most_one_second_then_recover_and_resume(tmp_path):
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "PYTHONPATH": str(ROOT)}
    timing = ["--run-in", "0.5", "--measurement", "4", "--allow-unanalysable"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "experiment", "session", "--protocol", "smoke", "--subject", "S07",
         "--data-dir", str(tmp_path), "--input", "virtual", "--headless", "--quiet", *timing],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    subj = tmp_path / "S07"
    try:
        deadline = time.time() + 60
        meta = None
        while meta is None and time.time() < deadline and proc.poll() is None:
            time.sleep(0.05)
            for j in subj.glob(".*.journal.arrows") if subj.exists() else []:
                _, meta = rf.read_journal(j)  # journals appear with their header (renamed)
        assert meta, proc.stderr.read().decode() if proc.poll() is not None else "no journal"
        t0 = meta["timing"]["t0_unix"]
        time.sleep(max(0.0, t0 + 2.7 - time.time()))  # 2.7 s into the first 4.5 s run
        t_kill = time.time()
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stdout.close()
        proc.stderr.close()
    from experiment.__main__ import main

    assert main(["recover", str(tmp_path)]) == 0  # the CLI, in this process
    assert not list(subj.glob(".*.journal.arrows"))
    m = json.loads((subj / "session.json").read_text())
    rec = m["runs"][-1]
    assert rec["status"] == "partial"
    run = rf.read_run(subj / rec["file"])
    produced = (t_kill - t0) * 100.0  # samples due by the time of the kill (fs = 100 Hz)
    # journal batches are 1 s (100 samples): at most one batch, plus the step running at
    # the kill, may be lost; on a loaded machine the loop may also run behind its schedule
    # by its recorded lateness; nothing later than the kill can be there
    behind = np.ceil(run["lateness"].max() * 100.0) if len(run) else 0
    assert produced - 100 - 2 - behind <= len(run) <= produced + 1, (len(run), produced, behind)
    assert run.status == "partial" and replay_run(run.path).ok
    np.testing.assert_array_equal(run["k"], np.arange(len(run)))
    # resume (fast) finishes the session
    assert main(["session", "--protocol", "smoke", "--subject", "S07", "--data-dir",
                 str(tmp_path), "--input", "virtual", "--fast", "--resume", "--quiet",
                 *timing]) == 0
    m = json.loads((subj / "session.json").read_text())
    assert m["state"] == "complete"
    assert m["runs"][0]["status"] == "partial"
    assert all(r["status"] == "complete" for r in m["runs"][1:])


class _Crash(Exception):
    pass


def test_error_mid_run_leaves_journal_that_resume_recovers(tmp_path, smoke_spec):
    spec = smoke_spec.with_timing(run_in=0.5, measurement=3.0)

    def boom(k):
        if k == 230:
            raise _Crash("simulated crash")

    opts = SessionOptions(tmp_path, "S03", input_kind="virtual", fast=True, on_step=boom,
                          log=lambda s: None)
    with pytest.raises(_Crash):
        Session(spec, opts).run()
    subj = tmp_path / "S03"
    (journal,) = subj.glob(".*.journal.arrows")
    m = json.loads((subj / "session.json").read_text())
    assert m["runs"][0]["status"] == "running"
    opts = SessionOptions(tmp_path, "S03", input_kind="virtual", fast=True, resume=True,
                          stop_after_runs=1, log=lambda s: None)
    assert Session(spec, opts).run() == ExitCode.RESUMABLE
    assert not journal.exists()
    m = json.loads((subj / "session.json").read_text())
    assert [r["status"] for r in m["runs"]] == ["partial", "complete"]
    part = rf.read_run(subj / m["runs"][0]["file"])
    assert len(part) == 230  # every row before the failing step was kept
    assert m["runs"][1]["phase"] == "familiarisation"  # a partial run does not count


def test_resume_refuses_other_timing(tmp_path, smoke_spec):
    opts = SessionOptions(tmp_path, "S04", input_kind="virtual", fast=True, stop_after_runs=0,
                          log=lambda s: None)
    assert Session(smoke_spec, opts).run() == ExitCode.RESUMABLE
    other = smoke_spec.with_timing(measurement=60.0)
    opts = SessionOptions(tmp_path, "S04", input_kind="virtual", fast=True, resume=True,
                          log=lambda s: None)
    with pytest.raises(ValueError, match="measurement=30.0, not 60.0"):
        Session(other, opts).run()


def test_crash_between_run_file_and_manifest_update(tmp_path, smoke_spec, monkeypatch):
    from experiment.manifest_writer import Manifest

    from experiment.plan import SteadyRule

    # a rule every pair of runs meets: steady right after the 2nd training run
    spec = smoke_spec.with_timing(run_in=0.5, measurement=2.0).with_plan(
        training=SteadyRule(window=2, tolerance=100.0, min_runs=2, max_runs=3))
    real = Manifest.finish_run
    calls = []

    def crash_on_third(self, run_index, **fields):
        calls.append(run_index)
        if len(calls) == 3:  # the 2nd training run is on disk; the process dies here
            raise _Crash("power cut")
        return real(self, run_index, **fields)

    monkeypatch.setattr(Manifest, "finish_run", crash_on_third)
    opts = SessionOptions(tmp_path, "S08", input_kind="virtual", fast=True, log=lambda s: None)
    with pytest.raises(_Crash):
        Session(spec, opts).run()
    monkeypatch.setattr(Manifest, "finish_run", real)
    m = json.loads((tmp_path / "S08" / "session.json").read_text())
    assert m["runs"][2]["status"] == "running"
    opts = SessionOptions(tmp_path, "S08", input_kind="virtual", fast=True, resume=True,
                          stop_after_runs=0, log=lambda s: None)
    assert Session(spec, opts).run() == ExitCode.RESUMABLE
    m = json.loads((tmp_path / "S08" / "session.json").read_text())
    first = m["plan"]["order"][0]
    assert m["runs"][2]["status"] == "complete"  # settled from the run file
    st = m["conditions"][first]
    assert st["done"] and st["steady"] and st["measurement_runs"] == [2, 3]
    assert [m["runs"][i - 1]["phase"] for i in (2, 3)] == ["measurement"] * 2
    assert all((tmp_path / "S08" / m["runs"][i - 1]["file"]).exists() for i in (2, 3))
    assert not list((tmp_path / "S08").glob("*_train_*"))


def test_recover_command_recovers_everything_it_can(tmp_path, smoke_spec, capsys):
    """`recover DATA_DIR`: one subject's unreadable journal does not stop the others; each
    failure is one line, the exit status (3) comes at the end, manifests are updated."""
    from experiment.__main__ import main

    spec = smoke_spec.with_timing(run_in=0.5, measurement=3.0)

    def boom(k):
        if k == 150:
            raise _Crash("simulated crash")

    opts = SessionOptions(tmp_path, "S05", input_kind="virtual", fast=True, on_step=boom,
                          log=lambda s: None)
    with pytest.raises(_Crash):
        Session(spec, opts).run()
    (tmp_path / "S04").mkdir()
    bad = tmp_path / "S04" / ".S04_SI-td_train_r001.parquet.journal.arrows"
    bad.write_bytes(b"torn before the header")
    stale = tmp_path / "S05" / ".session.json.abc123.tmp"
    stale.write_bytes(b"{")
    os.utime(stale, (1e9, 1e9))
    capsys.readouterr()
    assert main(["recover", str(tmp_path)]) == 3  # ExitCode.DATA, after recovering S05
    out, err = capsys.readouterr()
    assert len(err.strip().splitlines()) == 1 and str(bad) in err
    assert f"removed temporary file: {stale}" in out and not stale.exists()
    m = json.loads((tmp_path / "S05" / "session.json").read_text())
    assert m["runs"][0]["status"] == "partial" and m["runs"][0]["n_samples"] == 150
    assert bad.exists() and not list((tmp_path / "S05").glob(".*.journal.arrows"))


def test_crash_during_final_write_keeps_the_run_complete(tmp_path, smoke_spec, monkeypatch):
    """Killed while the finished run's Parquet is written: every sample is in the journal,
    so resume files the run as complete (it is not repeated) and removes the temp file."""
    spec = smoke_spec.with_timing(run_in=0.5, measurement=2.0)
    real = rf.write_run

    def crash(path, columns, meta):
        Path(path).with_name(f".{Path(path).name}.tmp-999999999").write_bytes(b"PAR1")
        raise _Crash("power cut during the final write")

    monkeypatch.setattr(rf, "write_run", crash)
    opts = SessionOptions(tmp_path, "S09", input_kind="virtual", fast=True, log=lambda s: None)
    with pytest.raises(_Crash):
        Session(spec, opts).run()
    monkeypatch.setattr(rf, "write_run", real)
    subj = tmp_path / "S09"
    assert len(list(subj.glob(".*.journal.arrows"))) == 1
    opts = SessionOptions(tmp_path, "S09", input_kind="virtual", fast=True, resume=True,
                          stop_after_runs=0, log=lambda s: None)
    assert Session(spec, opts).run() == ExitCode.RESUMABLE
    m = json.loads((subj / "session.json").read_text())
    rec = m["runs"][0]
    assert rec["status"] == "complete" and rec["n_samples"] == 250  # 2.5 s at 100 Hz
    run = rf.read_run(subj / rec["file"])
    assert run.status == "complete" and replay_run(run.path).ok
    assert not list(subj.glob(".*.tmp-*")) and not list(subj.glob(".*.journal.arrows"))
