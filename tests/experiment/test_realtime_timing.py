"""Timing quality is data: the verdict against the protocol's [timing] limits, status
"timing" for a run that fails them, and a full disk that stops a run at once."""

import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from hoid.errors import ProtocolError
from hoid.protocol import RunTiming, load_protocol

from experiment import runfile as rf
from experiment.inputs import VirtualInput
from experiment.protocol_adapter import load_spec
from experiment.realtime import ControlWorker
from experiment.replay import replay_run
from experiment.runloop import RunRequest, execute_run
from experiment.timing import timing_verdict
from experiment.virtual import OperatorFactory

ROOT = Path(__file__).resolve().parents[2]


def test_verdict_against_limits():
    ok = {"missed_steps": 0, "doubled_steps": 0, "lateness_p99_ms": 4.9}
    v = timing_verdict(ok)
    assert v == {"ok": True, "reasons": [],
                 "limits": {"max_missed_steps": 0, "max_lateness_p99_ms": 5.0}}
    v = timing_verdict({"missed_steps": 3, "doubled_steps": 3, "lateness_p99_ms": 12.5})
    assert not v["ok"] and v["reasons"] == ["3 missed control steps (limit 0)",
                                            "3 doubled control steps (limit 0)",
                                            "step lateness p99 12.50 ms (limit 5 ms)"]
    assert timing_verdict({"missed_steps": 3, "doubled_steps": 3, "lateness_p99_ms": 12.5},
                          {"max_missed_steps": 3, "max_lateness_p99_ms": 20.0})["ok"]
    assert timing_verdict({"missed_steps": 9, "lateness_p99_ms": 99.0}, realtime=False)["ok"]


def _protocol_with(tmp_path, timing_lines: str) -> Path:
    text = (ROOT / "protocols" / "smoke.toml").read_text()
    text = text.replace("fs = 100.0\n", "fs = 100.0\n" + timing_lines, 1)
    p = tmp_path / "smoke_limits.toml"
    p.write_text(text)
    return p


def test_protocol_timing_limits_are_validated(tmp_path):
    assert RunTiming().limits() == {"max_missed_steps": 0, "max_lateness_p99_ms": 5.0}
    p = _protocol_with(tmp_path, "max_missed_steps = 2\nmax_lateness_p99_ms = 1.5\n")
    assert load_protocol(p).timing.limits() == {"max_missed_steps": 2,
                                               "max_lateness_p99_ms": 1.5}
    assert load_spec(p).timing.limits() == {"max_missed_steps": 2, "max_lateness_p99_ms": 1.5}
    for line, msg in (("max_missed_steps = 1.5\n", "timing.max_missed_steps' = 1.5 is invalid"),
                      ("max_missed_steps = -1\n", "must be an integer >= 0"),
                      ("max_missed_steps = true\n", "timing.max_missed_steps' = True"),
                      ("max_lateness_p99_ms = 0\n", "timing.max_lateness_p99_ms' = 0 is invalid"),
                      ("max_lateness_p99_ms = 'x'\n", "must be a number > 0 \\(ms\\)"),
                      ("max_late_ms = 1\n", "unknown key")):
        with pytest.raises(ProtocolError, match=msg):
            load_protocol(_protocol_with(tmp_path, line))


def _stall_control(k):
    if k == 100:
        time.sleep(0.06)  # the control path itself stalls for 60 ms: 5-6 slots lost


def _run(folder, spec, *, name="S_SI-td_train_r001.parquet", on_step=None, limits=None,
         priority="fifo", loop="process", worker=None):
    req = RunRequest(spec.conditions[0], "training", 1, 1, 1, folder / name,
                     {"subject": "S"}, seed=5, timing_limits=limits)
    return execute_run(spec, req, VirtualInput(OperatorFactory()), priority=priority,
                       on_step=on_step, loop=loop, worker=worker)


@pytest.mark.slow
def test_stall_in_the_control_path_is_flagged_timing_and_not_analysed(tmp_path, smoke_spec):
    spec = smoke_spec.with_timing(run_in=0.5, measurement=1.5)
    with ControlWorker(spec.timing.n_samples) as worker:  # one control process for both runs
        pid = worker._proc.pid
        out = _run(tmp_path, spec, on_step=_stall_control, worker=worker)
        # limits from the protocol: looser ones accept the same stall (and a shorter run
        # fits the same worker); loose enough for what a loaded machine adds in 1.5 s
        short = smoke_spec.with_timing(run_in=0.5, measurement=1.0)
        out2 = _run(tmp_path, short, name="S_SI-td_train_r002.parquet", on_step=_stall_control,
                    limits={"max_missed_steps": 60, "max_lateness_p99_ms": 1000.0},
                    worker=worker)
        assert worker.is_alive() and worker._proc.pid == pid
    assert out2.status == "complete" and out2.timing_verdict["ok"] and out2.n_samples == 150
    assert replay_run(out2.path).ok  # its columns were not mixed up in the wider worker
    assert out.status == "timing" and out.n_samples == 200  # every sample kept
    v = out.timing_verdict
    assert not v["ok"] and v["limits"] == {"max_missed_steps": 0, "max_lateness_p99_ms": 5.0}
    assert any("missed control steps" in r for r in v["reasons"])
    assert out.timing["missed_steps"] >= 5
    run = rf.read_run(out.path)
    assert run.status == "timing" and run.meta["timing_verdict"] == v
    assert "timing outside the protocol's limits" in run.meta["status_reason"]
    assert replay_run(out.path).ok
    # analysis selection skips it like every status but "complete"
    assert rf.find_runs(tmp_path) == [out2.path]
    assert rf.find_runs(tmp_path, status="timing") == [out.path]


def _mount_tmpfs(where: Path, size: str) -> None:
    where.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs for the full-disk test: {r.stderr.strip()}")


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("mount") is None, reason="no mount command")
def test_full_disk_stops_the_run_at_once_and_keeps_what_was_written(tmp_path, smoke_spec):
    disk = tmp_path / "disk"
    _mount_tmpfs(disk, "64k")
    try:
        # leave room for the journal's header and a few 1 s blocks of a 20 s run
        (disk / "filler").write_bytes(b"\0" * (64 * 1024 - 28 * 1024))
        spec = smoke_spec.with_timing(run_in=0.5, measurement=19.5)
        out = _run(disk, spec)
        path = disk / "S_SI-td_train_r001.parquet"
        journal = rf.journal_path(path)
        assert out.io_error is not None and out.io_error["path"] == str(journal)
        assert "No space left on device" in out.io_error["error"]
        # stopped at the first failed 1 s block, about 3 s into the 20 s run (28 KB free:
        # the header and 2-3 blocks of ~8 KB), not at its end
        assert 100 <= out.n_samples <= 1000
        assert out.status == "partial" and str(journal) in out.reason
        assert not path.exists() and journal.exists()
        # the reason counts what the journal holds, as recover will find it
        kept = len(rf.read_journal(journal)[0]["k"])
        assert f"keeps {kept} of the {out.n_samples} recorded samples" in out.reason and kept > 0
        # with space again, what was written is recovered
        subprocess.run(["mount", "-o", "remount,size=4m", str(disk)], check=True)
        got, what = rf.recover_journal(journal)
        assert what == "recovered"
        run = rf.read_run(got)
        assert run.status == "partial" and 100 <= len(run) <= out.n_samples
        np.testing.assert_array_equal(run["k"], np.arange(len(run)))
        assert replay_run(got).ok
    finally:
        subprocess.run(["umount", "-l", str(disk)], capture_output=True)


@pytest.mark.skipif(shutil.which("mount") is None, reason="no mount command")
def test_full_disk_stops_a_fast_mode_run_too(tmp_path, smoke_spec):
    disk = tmp_path / "disk"
    _mount_tmpfs(disk, "64k")
    try:
        (disk / "filler").write_bytes(b"\0" * (64 * 1024 - 40 * 1024))
        spec = smoke_spec.with_timing(run_in=0.5, measurement=59.5)  # 6000 rows, ~480 KB
        req = RunRequest(spec.conditions[0], "training", 1, 1, 1,
                         disk / "S_SI-td_train_r001.parquet", {"subject": "S"}, seed=5)
        out = execute_run(spec, req, VirtualInput(OperatorFactory()), realtime=False)
        journal = rf.journal_path(req.path)
        assert out.io_error["path"] == str(journal)
        assert "No space left on device" in out.io_error["error"]
        # fast mode journals 20 s blocks from the loop itself: the first one (2000 rows)
        # does not fit, and the run stops right there, on a fast machine as on a slow one
        assert out.status == "partial" and out.n_samples == 2000 and journal.exists()
        # nothing reached the journal, and the reason says so instead of promising a recovery
        assert len(rf.read_journal(journal)[0]["k"]) == 0
        assert f"its journal {journal} holds no samples" in out.reason and "recover" not in out.reason
    finally:
        subprocess.run(["umount", "-l", str(disk)], capture_output=True)


def test_journal_that_cannot_be_created_is_reported(tmp_path, smoke_spec):
    # the subject folder is gone (e.g. an unmounted data disk): nothing can be recorded
    spec = smoke_spec.with_timing(run_in=0.1, measurement=0.4)
    req = RunRequest(spec.conditions[0], "training", 1, 1, 1,
                     tmp_path / "missing" / "S_SI-td_train_r001.parquet", {"subject": "S"})
    out = execute_run(spec, req, VirtualInput(OperatorFactory()), realtime=False)
    journal = rf.journal_path(req.path)
    assert out.status == "partial" and out.n_samples == 0 and out.timing["steps"] == 0
    assert out.io_error["path"] == str(journal) and "No such file or directory" in out.reason
