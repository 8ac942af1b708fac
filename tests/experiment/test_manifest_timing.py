"""Manifest atomicity (a killed writer never leaves a torn file) and the step clock."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from experiment.manifest_writer import Manifest, SessionExistsError
from experiment.runfile import timing_stats
from experiment.timing import StepClock

ROOT = Path(__file__).resolve().parents[2]

_WRITER = """
import sys
from pathlib import Path
from experiment.manifest_writer import Manifest
m = Manifest.create(Path(sys.argv[1]), subject="S01", session="s", protocol={{}},
                    plan={{"order": ["a", "b"]}}, input_kind="virtual")
print("ready", flush=True)
i = 0
while True:
    i += 1
    m.data["events"].append({{"what": "x" * {pad}, "i": i}})
    m.save()
"""


def test_manifest_survives_sigkill_during_writes(tmp_path):
    path = tmp_path / "S01" / "session.json"
    proc = subprocess.Popen([sys.executable, "-c", _WRITER.format(pad=2000), str(path)],
                            cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)},
                            stdout=subprocess.PIPE)
    try:
        assert proc.stdout.readline().strip() == b"ready"
        seen = 0
        t_end = time.time() + 1.0
        while time.time() < t_end:  # a reader never sees a torn manifest either
            seen = max(seen, len(json.loads(path.read_text())["events"]))
        proc.send_signal(signal.SIGKILL)
        proc.wait(5)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stdout.close()
    data = Manifest.load(path).data  # parses: the last complete version
    assert data["subject"] == "S01" and len(data["events"]) >= seen > 5
    with pytest.raises(SessionExistsError, match="already exists"):
        Manifest.create(path, subject="S01", session="s", protocol={}, plan={"order": []},
                        input_kind="virtual")


def test_step_clock_absolute_schedule():
    fs = 100.0
    clock = StepClock(fs, spin_s=0.0005)
    clock.start(0.01)
    n = 150
    wall = np.empty(n)
    late = np.empty(n)
    for k in range(n):
        wall[k], late[k] = clock.wait(k)
        if k == 50:
            time.sleep(0.035)  # a 35 ms hiccup: steps 51-53 run late, none is skipped
    assert np.all(late >= 0)  # never early
    np.testing.assert_allclose(wall - late, np.arange(n) / fs, atol=1e-9)  # no drift
    s = timing_stats(late, fs, wall)
    # step 50 runs at 0.50 s, the hiccup ends at >= 0.535 s: steps 51, 52, 53 all run in
    # slot 53, slots 51 and 52 stay empty (2 missed, 2 doubled)
    assert s["missed_steps"] >= 2 and s["doubled_steps"] == s["missed_steps"]
    assert s["steps"] == n
    # the schedule is not re-based by the hiccup: later steps are on time again (a clock
    # that counted from the late step would keep every later step >= 35 ms late); min, not
    # median, because a loaded CI machine can delay many single wake-ups
    assert np.min(late[60:]) < 1e-3
    fast = StepClock(fs, realtime=False)
    assert fast.wait(7) == (0.07, 0.0)


def test_realtime_priority_is_granted_or_refused_cleanly():
    from experiment.timing import realtime_priority

    before = os.sched_getscheduler(0)
    with realtime_priority(False) as g:
        assert g == "normal" and os.sched_getscheduler(0) == before
    with realtime_priority(True) as g:
        if g == "fifo":  # root or an rtprio limit
            assert os.sched_getscheduler(0) == os.SCHED_FIFO
        else:
            assert g.startswith("normal (fifo refused")
    assert os.sched_getscheduler(0) == before  # restored
