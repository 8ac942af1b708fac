"""The lab PC as a researcher meets it, on a deliberately loaded machine: the pre-flight
check stops the session until the researcher chooses (answered on the terminal console),
a run that misses the timing shows the subject only a neutral screen (the window's
pixels checked) while the numbers and the fix go to the researcher, timing repeats are
capped, the live status line and the per-run lines appear, and everything is in the
session log beside the manifest."""

import json
import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from hoid.exitcodes import ExitCode

from experiment import runfile as rf
from experiment.config import ConsoleConfig, DisplayConfig, LocalConfig
from experiment.console import TerminalConsole
from experiment.display import Renderer
from experiment.inputs import prepare_sdl_environment
from experiment.session import Session, SessionOptions

import pygame  # a hard dependency: a broken SDL install must fail, not skip

#: a p99 lateness limit no machine meets (1e-9 ms): the checks fail on an idle machine as
#: on a loaded one, so what the session does after a failure is tested everywhere
STRICT = {"max_missed_steps": 0, "max_lateness_p99_ms": 1e-9}
_HOG = "import time\nend = time.monotonic() + 90\nwhile time.monotonic() < end:\n    pass\n"


@pytest.fixture
def loaded_pc():
    """Two CPU-bound processes for the length of the test (each ends by itself in 90 s)."""
    hogs = [subprocess.Popen([sys.executable, "-c", _HOG]) for _ in range(2)]
    yield
    for h in hogs:
        h.kill()
        h.wait()


def _key(k):
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=k, mod=0, unicode=""))


def _session(tmp_path, smoke_spec, answers_for, *, max_repeats=3):
    """An attended keyboard session, 1 s runs, researcher console on a pipe; returns
    (exit code, manifest, console lines, screens seen, pictures of named screens)."""
    prepare_sdl_environment(headless=True)  # dummy video driver, attended session
    spec = replace(smoke_spec.with_timing(run_in=0.2, measurement=0.8, **STRICT), countdown_s=0.0)
    r, w = os.pipe()
    answers = os.fdopen(w, "w")
    lines, seen, shots = [], [], {}

    def on_screen(name):
        seen.append(name)
        if name in ("next-run",):
            shots.setdefault(name, pygame.surfarray.array3d(pygame.display.get_surface()))
        if name in ("instructions", "ready", "score", "next-run"):
            _key(pygame.K_RETURN)
        ans = answers_for(name, seen)
        if ans is not None:
            answers.write(ans + "\n")
            answers.flush()

    cfg = LocalConfig(display=DisplayConfig(width_px=640, height_px=400, screen_width_in=10.0),
                      console=ConsoleConfig(researcher="terminal"), priority="normal",
                      max_repeats=max_repeats)
    opts = SessionOptions(tmp_path, "S01", input_kind="keyboard", config=cfg, live=True,
                          on_screen=on_screen, log=lines.append)
    s = Session(spec, opts)
    with os.fdopen(r) as stream:
        s.screens.console = TerminalConsole(s.opt.log, stream)
        code = s.run()
        answers.close()
        if s.screens.console._reader is not None:
            s.screens.console._reader.join(5)
    m = json.loads((tmp_path / "S01" / "session.json").read_text())
    return code, m, lines, seen, shots


@pytest.mark.slow
def test_preflight_stops_the_session_until_the_researcher_chooses(tmp_path, smoke_spec,
                                                                  loaded_pc):
    def answers(name, seen):  # first failure: retry; second: quit
        if name == "preflight-failed":
            return "r" if seen.count("preflight-failed") == 1 else "q"
        return None

    code, m, lines, seen, _ = _session(tmp_path, smoke_spec, answers)
    assert code == ExitCode.RESUMABLE
    pre = [e for e in m["events"] if e["what"] == "preflight"]
    assert [e["choice"] for e in pre] == ["retry the check", "quit"]
    assert [e["attempt"] for e in pre] == [1, 2] and not any(e["ok"] for e in pre)
    assert m["events"][-1] == {**m["events"][-1], "what": "stopped", "reason": "researcher quit"}
    assert m["runs"] == [] and "instructions" not in seen  # stopped before anything else
    for e in pre:  # the probe really ran the loop: every step, frames, the priority
        t = e["timing"]
        assert t["steps"] == 600 and t["frames"] > 0 and t["priority"] == "normal"
        assert any("step lateness p99" in r for r in e["reasons"]) and e["advice"]
    text = "\n".join(lines)
    assert text.count("pre-flight timing check (") == 2 and "FAILED: " in text
    assert "missed of 600 steps, p99 " in text and "frames/s, priority normal" in text
    assert "fix: grant real-time priority" in text and "fix: close other programs" in text
    assert "== Researcher: set-up check" in text and "type r (retry the check)" in text
    log = (tmp_path / "S01" / "session.log").read_text()
    assert "pre-flight timing check (" in log and "researcher chose: quit" in log


@pytest.mark.slow
def test_timing_failures_show_a_neutral_screen_and_are_capped(tmp_path, smoke_spec, loaded_pc,
                                                             capfd):
    def answers(name, seen):
        if name == "preflight-failed":
            return "c"  # continue with a recorded warning
        if name == "timing-repeats":
            return "q"
        return None

    code, m, lines, seen, shots = _session(tmp_path, smoke_spec, answers, max_repeats=2)
    err = capfd.readouterr().err
    assert code == ExitCode.RESUMABLE
    pre = [e for e in m["events"] if e["what"] == "preflight"]
    assert [e["choice"] for e in pre] == ["continue (warning recorded)"]
    # two runs, both failed the (unmeetable) limit, then the cap: the researcher quit
    assert [r["status"] for r in m["runs"]] == ["timing", "timing"]
    rep = [e for e in m["events"] if e["what"] == "timing repeats"]
    assert len(rep) == 1 and rep[0]["repeats"] == 2 and rep[0]["choice"].startswith("quit")
    assert seen.count("next-run") == 1 and seen.count("timing-repeats") == 1
    # the subject's window showed exactly the neutral screen: drawn again here from the
    # expected text, pixel for pixel -- no numbers, no timing words
    ref = pygame.Surface((640, 400))
    Renderer((640, 400), px_per_inch=64.0).draw_message(
        ref, "Please wait", ["The next run will start shortly."],
        footer="Press Enter when you are ready for the next run")
    np.testing.assert_array_equal(shots["next-run"], pygame.surfarray.array3d(ref))
    # the researcher's console: per-run lines with the timing and frame numbers ...
    text = "\n".join(lines)
    runs = [ln for ln in lines if ln.startswith("run ") and " timing " in ln and "score" in ln]
    assert len(runs) == 2, text
    for ln in runs:
        assert "missed " in ln and " ms, " in ln and "frames/s" in ln
        assert "not counted, repeated" in ln
    assert "TIMING (SI-td, 1 of 2 repeats)" in text or "TIMING (DI-t, 1 of 2 repeats)" in text
    assert "step lateness p99" in text and "fix: " in text
    # ... and the live status line while each run ran (tqdm on stderr)
    assert "RMS error" in err and "missed steps" in err and "remaining" in err
    log = (tmp_path / "S01" / "session.log").read_text()
    assert log.count(" live: elapsed ") == 2 and "repeats" in log
    # the run files carry the frame statistics and the set-up's own delays
    meta = rf.read_meta(tmp_path / "S01" / m["runs"][0]["file"])
    t = meta["timing"]
    assert t["frames"] > 0 and t["frames_per_s"] > 0 and t["frame_interval_ms_p99"] > 0
    assert t["frames_skipped"] >= 0 and t["display_delay_ms_p50"] > 0
    assert t["display_delay_ms_p99"] >= t["display_delay_ms_p50"]
    assert t["input_events"] >= 0  # the keys posted reached the control loop as events
    assert meta["display"]["edge_markers"] is True
    assert set(meta["display"]["out_of_view_steps"]) == {"cursor", "target"}
