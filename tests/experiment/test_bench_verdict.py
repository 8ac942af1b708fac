"""``experiment bench`` ends with READY or NOT READY: <reason>, and its exit status says
which (8, ExitCode.TIMING: the timing target was not met) -- driven as typed."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from hoid.exitcodes import ExitCode

ROOT = Path(__file__).resolve().parents[2]


def _protocol(tmp_path, limits: str) -> Path:
    """bentinck2020 with other timing limits (the bench runs its DI-td condition)."""
    text = (ROOT / "protocols" / "bentinck2020.toml").read_text()
    p = tmp_path / "limits.toml"
    p.write_text(text.replace("[timing]\n", "[timing]\n" + limits, 1))
    return p


def _bench(tmp_path, limits, *extra):
    proto = _protocol(tmp_path, limits)
    return subprocess.run([sys.executable, "-m", "experiment", "bench", "--duration", "2",
                           "--skip-session", "--skip-baseline", "--protocol", str(proto), *extra],
                          cwd=ROOT, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(ROOT), "SDL_VIDEODRIVER": "dummy"})


@pytest.mark.slow
def test_bench_not_ready_names_the_limit_and_exits_8(tmp_path):
    # a p99 limit no machine meets (1e-9 ms): NOT READY on any machine, idle or loaded
    out = _bench(tmp_path, "max_lateness_p99_ms = 1e-9\n")
    assert out.returncode == ExitCode.TIMING == 8, out.stderr
    last = out.stdout.strip().splitlines()[-1]
    assert last.startswith("NOT READY: ") and "step lateness p99" in last
    assert "(limit 1e-09 ms)" in last
    fixes = [ln for ln in out.stdout.splitlines() if ln.startswith("  fix: ")]
    assert any("close other programs" in f for f in fixes)
    assert any("experiment bench" in f for f in fixes)


@pytest.mark.slow
def test_bench_ready_with_limits_the_run_meets(tmp_path):
    # limits no run fails: the only possible reason left is the frame rate, so the verdict
    # is READY unless the window drew fewer than 30 frames/s -- and the exit status and
    # the JSON agree with the line either way
    out = _bench(tmp_path, "max_missed_steps = 1000000\nmax_lateness_p99_ms = 10000.0\n", "--json")
    res = json.loads(out.stdout)
    assert out.returncode == (ExitCode.OK if res["ready"] else ExitCode.TIMING), out.stderr
    if res["ready"]:
        assert res["verdict"] == "READY" and res["advice"] == []
    else:
        assert res["verdict"].startswith("NOT READY: ") and "frames/s (target 30)" in res["verdict"]
        assert res["frames_per_s"] < 30
    assert res["steps"] == 200
    assert res["priority"] in ("fifo", "normal") or res["priority"].startswith("normal (")
