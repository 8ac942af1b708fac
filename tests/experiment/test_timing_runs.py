"""A run whose control-loop timing fails the protocol's limits (status "timing") is
reported at once, does not count and is repeated: a stall injected in the control path
(the input device's read) of a real real-time run."""

import json
import time

import pytest

from hoid.exitcodes import ExitCode

from experiment import runfile as rf
from experiment.inputs import VirtualInput
from experiment.session import Session, SessionOptions
from experiment.virtual import OperatorFactory


class StallingOperator(VirtualInput):
    """The virtual operator, 500 ms late once at step 30 of the first run (~49 slots
    missed).

    Its state is its own (not the class's): a control loop in another process gets a
    copy of the device as it is at the start of the run.
    """

    def start_run(self, **kw):
        super().start_run(**kw)
        self.n_runs = getattr(self, "n_runs", 0) + 1
        self._k = 0

    def read(self, preview, x):
        self._k += 1
        if self.n_runs == 1 and self._k == 30:
            time.sleep(0.5)
        return super().read(preview, x)


@pytest.mark.slow
def test_timing_run_is_reported_not_counted_and_repeated(tmp_path, smoke_spec):
    # 1 s real-time runs; limits that the 500 ms stall fails (~49 missed slots) and that a
    # loaded machine's own delays do not reach in 1 s (so the repeat is complete however
    # busy the machine is; the default limits are tested in test_realtime_timing.py)
    spec = smoke_spec.with_timing(run_in=0.2, measurement=0.8, max_missed_steps=20,
                                  max_lateness_p99_ms=1e9)
    lines, seen = [], []
    opts = SessionOptions(tmp_path, "S01", input_kind="virtual", headless=True,
                          stop_after_runs=2, on_screen=seen.append, log=lines.append)
    assert Session(spec, opts, device=StallingOperator(OperatorFactory())).run() == \
        ExitCode.RESUMABLE
    m = json.loads((tmp_path / "S01" / "session.json").read_text())
    first = rf.read_meta(tmp_path / "S01" / m["runs"][0]["file"])
    assert first["timing"]["missed_steps"] >= 40  # the stall really cost control slots
    assert first["timing_verdict"]["ok"] is False
    r1, r2 = m["runs"]
    assert r1["status"] == "timing" and r1["timing_verdict"]["ok"] is False
    assert r1["timing_verdict"]["reasons"]
    assert (r2["status"], r2["phase"]) == ("complete", "familiarisation")  # repeated
    assert r1["realisation"] == r2["realisation"]
    assert any("TIMING" in s and "repeated" in s for s in lines)
    # a neutral "next run" screen after the timing run, the score after the other
    assert seen.count("next-run") == 1 and seen.count("score") == 1
