"""A researcher console on the terminal: the decision is asked there, the subject's window
shows "please wait" and its keys decide nothing; the decision screen lists var(e),
var(u) and the CV the rule used."""

import json
import os
from dataclasses import replace

import pytest

from hoid.exitcodes import ExitCode

from experiment.config import ConsoleConfig, LocalConfig
from experiment.console import TerminalConsole
from experiment.inputs import prepare_sdl_environment
from experiment.plan import SteadyRule
from experiment.session import Session, SessionOptions
from tests.experiment.lax import lax

import pygame  # a hard dependency: a broken SDL install must fail, not skip


def _key(k):
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=k, mod=0, unicode=""))


@pytest.mark.slow
def test_decision_on_the_terminal(tmp_path, smoke_spec):
    prepare_sdl_environment(headless=True)  # dummy video driver, attended session
    spec = replace(lax(smoke_spec.with_timing(run_in=0.2, measurement=0.3)).with_plan(
        training=SteadyRule(window=2, tolerance=1e-9, min_runs=2, max_runs=2)), countdown_s=0.0)
    r, w = os.pipe()
    answers = os.fdopen(w, "w")
    lines, seen = [], []

    def on_screen(name):
        seen.append(name)
        if name in ("instructions", "score"):
            _key(pygame.K_RETURN)
        elif name == "ready":
            if seen.count("ready") == 1:
                _key(pygame.K_RETURN)
            else:  # the second condition's gate: stop here
                pygame.event.post(pygame.event.Event(pygame.QUIT))
        elif name == "decision":
            _key(pygame.K_a)  # the subject's keyboard (A = accept on a screen console): no answer
            answers.write("x\n" if seen.count("decision") == 1 else "a\n")
            answers.write("c\n" if seen.count("decision") == 1 else "")
            answers.flush()

    cfg = LocalConfig(console=ConsoleConfig(researcher="terminal"))
    opts = SessionOptions(tmp_path, "S01", input_kind="keyboard", config=cfg,
                          on_screen=on_screen, log=lines.append,
                          preflight=False)  # the pre-flight check: test_lab_session.py
    s = Session(spec, opts)
    with os.fdopen(r) as stream:
        s.screens.console = TerminalConsole(lines.append, stream)
        code = s.run()
        answers.close()  # EOF ends the console's reader thread before the stream closes
        s.screens.console._reader.join(5)
    assert code == ExitCode.RESUMABLE
    m = json.loads((tmp_path / "S01" / "session.json").read_text())
    first = m["plan"]["order"][0]
    st = m["conditions"][first]
    # C on the terminal: 2 more runs; then A: the last 2 runs are the measurement runs
    assert [e["until"] for e in m["events"] if e["what"] == "continue training"] == [4]
    assert st["done"] and st["steady"] is False and st["decision"] == "researcher accepted (A)"
    runs = [x for x in m["runs"] if x["condition"] == first]
    assert [x["phase"] for x in runs] == ["familiarisation", "training", "training",
                                          "measurement", "measurement"]
    text = "\n".join(lines)
    assert "== Researcher: performance not steady" in text
    assert "'x' is not an answer; type one of a, c" in text
    # var(e), var(u) of the last two runs and the CV the rule used, with the tolerance
    assert text.count("var(e) = ") >= 4 and "CV over these runs: var(e) " in text
    assert "steady needs both <= 1e-09" in text
    assert "ready: condition 1 of 2" in text and "ready: condition 2 of 2" in text
    assert seen.count("decision") == 2
