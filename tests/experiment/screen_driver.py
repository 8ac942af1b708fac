"""A researcher at a real session, in its own process (run by test_stop.py).

``python screen_driver.py MODE TARGETS DATA_DIR`` runs one short real-time session per
target screen, answering every other screen with the key a person would press, and at the
target screen either posts an SDL quit event (MODE ``quit``) or prints ``AT <target>``
and waits for the test to send SIGTERM (MODE ``sigterm``).  After each session it prints
``RESULT <json>`` with the exit status and the manifest.

Target ``gate`` measures the ready gate: Enter is pressed 0.6 s after the "ready" screen
appears and the result holds when the screen appeared, when the key was posted, when the
countdown appeared and the run's t0.  ``SHOT_DIR`` set: a screenshot of the X display at every new screen (review).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import pygame

from experiment import runfile as rf
from experiment.config import LocalConfig
from experiment.inputs import Calibration
from experiment.plan import SteadyRule
from experiment.protocol_adapter import load_spec
from experiment.session import Session, SessionOptions
from tests.experiment.lax import lax

ANSWER = {"instructions": pygame.K_RETURN, "ready": pygame.K_RETURN, "score": pygame.K_RETURN,
          "decision": pygame.K_a, "break": pygame.K_e, "calibration-rest": pygame.K_RETURN}


def post(key=None):
    if key is None:
        pygame.event.post(pygame.event.Event(pygame.QUIT))
    else:
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=key, mod=0, unicode=""))


def main():
    mode, targets, data = sys.argv[1], sys.argv[2].split(","), Path(sys.argv[3])
    shots = os.environ.get("SHOT_DIR")
    base = lax(load_spec("smoke").with_timing(run_in=0.2, measurement=0.3))  # 0.5 s runs
    # max_runs = 2 with a tolerance no run meets: the decision comes after 2 training runs;
    # a break after every condition
    base = replace(base.with_plan(training=SteadyRule(window=2, tolerance=1e-9, min_runs=2, max_runs=2),
                                  break_every=1, break_s=30.0), countdown_s=0.0)
    for i, target in enumerate(targets):
        subject = f"T{i + 1:02d}"
        spec = replace(base, countdown_s=1.0) if target in ("countdown", "gate") else base
        if target == "run":  # 3 s runs: the close comes while the control loop is stepping
            spec = spec.with_timing(measurement=2.8)
        stick = target in ("reconnect", "calibration-rest", "calibration-sweep")
        vj = None
        cal_file = None
        if stick:
            from experiment.virtual_joystick import VirtualJoystick

            pygame.display.init()
            pygame.joystick.init()
            vj = VirtualJoystick.attach(n_axes=2)
            if target == "reconnect":
                cal_file = data / "cal.json"
                cal_file.write_text(json.dumps(Calibration().to_dict()))
        seen: list[str] = []
        times: dict[str, float] = {}
        holder: dict = {}

        def when_stepping(action):
            """Call ``action`` once the run is stepping: its crash journal has grown past
            its first write (the control process may take seconds to start on a loaded
            machine, so a fixed delay is not enough)."""
            def watch():
                t_end = time.monotonic() + 30
                first = None
                while time.monotonic() < t_end:
                    for j in (data / subject).glob(f".*{rf.JOURNAL_SUFFIX}"):
                        try:
                            size = j.stat().st_size
                        except FileNotFoundError:
                            continue
                        if first is None:
                            first = size
                        elif size > first:
                            time.sleep(0.3)  # some more steps
                            action()
                            return
                    time.sleep(0.02)
                action()  # never stepped: the assertions on the samples report it

            threading.Thread(target=watch, daemon=True).start()

        def wait_for_signal():
            t_end = time.monotonic() + 10
            while time.monotonic() < t_end and holder["s"].screens.stop_reason is None:
                time.sleep(0.01)

        def on_screen(name):
            first = name not in seen
            seen.append(name)
            if shots and first:
                subprocess.run(["import", "-window", "root", "-display", os.environ["DISPLAY"],
                                f"{shots}/{target}_{len(seen):02d}_{name}.png"], check=False)
            if name == target and first:
                if mode == "quit":
                    if name == "run":  # mid-run, from another thread, as a window close is
                        when_stepping(post)
                    else:
                        post()
                else:
                    if name == "run":  # well inside the run
                        when_stepping(lambda: print("AT run", flush=True))
                    else:
                        print(f"AT {target}", flush=True)
                        wait_for_signal()
                return
            if target == "gate" and name == "countdown" and first:
                times["countdown_shown"] = time.time()
            if target == "gate" and name == "ready":
                times["ready_shown"] = time.time()

                def press():
                    times["key_posted"] = time.time()
                    post(pygame.K_RETURN)

                threading.Timer(0.6, press).start()
                return
            if target == "reconnect" and name == "run" and vj is not None and first:
                threading.Timer(0.2, vj.detach).start()  # unplugged mid-run
                return
            if name in ANSWER:
                post(ANSWER[name])

        opts = SessionOptions(data, subject, input_kind="joystick" if stick else "keyboard",
                              config=LocalConfig(), on_screen=on_screen, log=lambda s: None,
                              preflight=False,  # tested in test_lab_session.py
                              calibration_file=cal_file,
                              stop_after_runs=1 if target == "gate" else None)
        s = Session(spec, opts)
        holder["s"] = s
        code = s.run()
        if vj is not None and target != "reconnect":
            vj.detach()
        m = json.loads((data / subject / "session.json").read_text())
        runs = m["runs"]
        t0 = None
        if target == "gate" and runs:
            t0 = rf.read_meta(data / subject / runs[0]["file"])["timing"]["t0_unix"]
        files = sorted(p.name for p in (data / subject).glob("*.parquet"))
        print("RESULT " + json.dumps({"target": target, "code": int(code), "manifest": m,
                                      "files": files, "seen": seen, "times": times, "t0": t0}),
              flush=True)
        pygame.event.clear()


# a control process started with "spawn" imports this module again: run only as a script
if __name__ == "__main__":
    main()
