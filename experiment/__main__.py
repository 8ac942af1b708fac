"""Command line: ``python -m experiment {session,plan,devices,calibrate,latin-square,replay,recover,bench}``.

Mistakes end in one line on stderr and an exit status of :class:`hoid.exitcodes.ExitCode`
(2 usage, 3 invalid input, 4 stopped and resumable, 5 input device missing or lost,
6 output not writable), never a traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Callable

from hoid.errors import ArgumentParser, in_range
from hoid.exitcodes import EPILOG, ExitCode, epilog

__all__ = ["main"]

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

EXAMPLES = """examples:
  python -m experiment devices
  python -m experiment calibrate --config lab.toml --out cal.json
  python -m experiment plan --protocol bentinck2020 --subject S03
  python -m experiment session --protocol bentinck2020 --subject S03 --data-dir data --config lab.toml
  python -m experiment session --protocol bentinck2020 --subject S03 --data-dir data --config lab.toml --resume
  python -m experiment session --protocol smoke --subject S01 --input virtual --fast
"""


def _subject_id(text: str) -> str:
    from hoid.names import ID_RULE, is_id

    if not is_id(text):
        raise argparse.ArgumentTypeError(f"{text!r} is not a valid subject id; allowed: {ID_RULE}")
    return text


def _sub(sub, name: str, help: str, *examples: str):
    return sub.add_parser(name, help=help, description=help, epilog=epilog(*examples),
                          formatter_class=argparse.RawDescriptionHelpFormatter)


def _parser() -> argparse.ArgumentParser:
    from experiment import __version__

    p = ArgumentParser(prog="python -m experiment",
                description="Preview tracking experiments: sessions, devices, calibration, "
                            "replay.", epilog=EXAMPLES + "\n" + EPILOG,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"manctl {__version__}")
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=ArgumentParser)

    s = _sub(sub, "session", "run (or resume) a subject's session",
             "python -m experiment session --protocol bentinck2020 --subject S01 --data-dir data --config lab.toml",
             "python -m experiment session --protocol smoke --subject T1 --data-dir /tmp/d --input virtual --headless --fast")
    s.add_argument("--protocol", required=True, help="protocol name (protocols/) or TOML path")
    s.add_argument("--subject", required=True, type=_subject_id,
                   help="subject id, e.g. S01 (its digits pick the condition-order row)")
    s.add_argument("--data-dir", default="data-experiment",
                   help="data directory; the session goes to DATA_DIR/SUBJECT (default: %(default)s)")
    s.add_argument("--input", default="joystick", choices=["joystick", "keyboard", "mouse", "virtual"],
                   help="input device (default: %(default)s)")
    s.add_argument("--headless", action="store_true",
                   help="no window (SDL dummy driver); screens continue by themselves")
    s.add_argument("--fast", action="store_true",
                   help="with --input virtual: run as fast as the machine allows, no drawing")
    s.add_argument("--resume", action="store_true", help="continue an interrupted session")
    s.add_argument("--config", help="lab config TOML (display size and index, joystick, console); "
                   "default $MANCTL_EXPERIMENT_CONFIG or ~/.config/manctl/experiment.toml")
    s.add_argument("--order-row", type=in_range("--order-row", 1, 10_000, integer=True), metavar="N",
                   help="condition-order row N (1-based, as `latin-square` and `plan` print it) "
                        "instead of the row from the subject id")
    s.add_argument("--calibration", metavar="FILE",
                   help="joystick calibration written by `calibrate --out` (no calibration "
                        "screens)")
    s.add_argument("--run-in", type=in_range("--run-in", 0, 3600, "s"), metavar="S",
                   help="override the run-in, s")
    s.add_argument("--measurement", type=in_range("--measurement", 0.01, 3600, "s"), metavar="S",
                   help="override the measurement time, s (must be one base period of the "
                        "forcing, or analysis refuses the runs)")
    s.add_argument("--allow-unanalysable", action="store_true",
                   help="accept run timing that analysis will refuse (set-up checks, demos); "
                        "recorded in the manifest")
    s.add_argument("--reconnect-timeout", type=in_range("--reconnect-timeout", 0, 86400, "s"),
                   metavar="S",
                   help="s to wait for a lost joystick before stopping (default: forever; 0 headless)")
    s.add_argument("--seed", type=in_range("--seed", 0, 2**32 - 1, integer=True),
                   help="session seed (virtual operator remnant)")
    s.add_argument("--lsl", action="store_true",
                   help="publish LSL markers and the control signal (needs manctl[lsl]; "
                   "also [lsl] enabled = true in the lab config)")
    s.add_argument("--quiet", action="store_true",
                   help="no per-run lines and no live status line (the session log beside "
                        "the manifest still gets every line)")
    s.add_argument("--skip-preflight", action="store_true",
                   help="no pre-flight timing check before the first run (demos; it never "
                        "runs with --fast or --headless: no real-time loop or nobody to ask)")

    pl = _sub(sub, "plan", "print the planned session of a subject (order, runs, rule, time)",
             "python -m experiment plan --protocol bentinck2020 --subject S03")
    pl.add_argument("--protocol", required=True, help="protocol name (protocols/) or TOML path")
    pl.add_argument("--subject", required=True, type=_subject_id, help="subject id, e.g. S03")
    pl.add_argument("--order-row", type=in_range("--order-row", 1, 10_000, integer=True),
                    metavar="N", help="condition-order row N (1-based)")
    pl.add_argument("--run-in", type=in_range("--run-in", 0, 3600, "s"), metavar="S",
                    help="override the run-in, s")
    pl.add_argument("--measurement", type=in_range("--measurement", 0.01, 3600, "s"), metavar="S",
                    help="override the measurement time, s")

    d = _sub(sub, "devices", "list joysticks (name, GUID, axes) and displays (index, size)",
             "python -m experiment devices --json")
    d.add_argument("--json", action="store_true", help="print JSON instead of text")

    c = _sub(sub, "calibrate", "calibrate the joystick with a live axis readout",
             "python -m experiment calibrate --config lab.toml --out cal.json")
    c.add_argument("--config", help="lab config TOML ([joystick] name, axis; [display])")
    c.add_argument("--out", metavar="FILE",
                   help="write the calibration (JSON) for `session --calibration FILE`")

    ls = _sub(sub, "latin-square", "print a Williams balanced Latin square",
             "python -m experiment latin-square 4 --labels SI-t,SI-td,DI-t,DI-td")
    ls.add_argument("n", type=in_range("n", 1, 64, "conditions", integer=True),
                    help="number of conditions (1 to 64)")
    ls.add_argument("--labels", help="comma-separated condition names")

    r = _sub(sub, "replay", "re-simulate a run and check x and e",
             "python -m experiment replay data/S01/S01_SI-ft_meas_01.parquet")
    r.add_argument("runs", nargs="+", help="run file(s)")
    r.add_argument("--render", help="write a strip image (PNG) or, with --frames, a folder")
    r.add_argument("--frames", action="store_true", help="write single frames instead of a strip")
    r.add_argument("--every", type=in_range("--every", 1e-3, 3600, "s"), default=1.0,
                   help="s between rendered frames (default: 1)")
    r.add_argument("--json", action="store_true", help="print JSON instead of text")

    rc = _sub(sub, "recover", "turn leftover crash journals into run files and remove temporary "
                              "files (exit 0, or the status of the worst failure, each reported "
                              "in one line)",
              "python -m experiment recover data/S01")
    rc.add_argument("dir", help="data directory or subject folder")

    b = _sub(sub, "bench", "timing benchmarks (128 s real-time run, fast session); ends with "
                           "READY or NOT READY: <reason> (exit status 8)",
             "python -m experiment bench --priority fifo --skip-session")
    from experiment.bench import add_arguments as bench_arguments

    bench_arguments(b)
    return p


class _Usage(Exception):
    """A wrong combination of options (exit status 2)."""


def _check_timing(spec, run_in: float | None, measurement: float | None) -> None:
    """The protocol's timing rules (finite, whole samples, the longest run) for the
    --run-in/--measurement overrides, before anything is created."""
    from hoid.errors import ParameterError
    from hoid.protocol import RunTiming

    ri = spec.timing.run_in if run_in is None else run_in
    me = spec.timing.measurement if measurement is None else measurement
    try:
        RunTiming(duration=ri + me, run_in=ri, measurement=me, fs=spec.timing.fs)
    except ParameterError as exc:
        raise ParameterError(f"--run-in {ri:g} s, --measurement {me:g} s: {exc}") from None


def _spec(a):
    from experiment.protocol_adapter import load_spec

    spec = load_spec(a.protocol)
    if a.run_in is not None or a.measurement is not None:
        _check_timing(spec, a.run_in, a.measurement)
        spec = spec.with_timing(run_in=a.run_in, measurement=a.measurement)
    return spec


class _StdoutLog:
    """The session's lines on stdout.  When the reader of stdout goes away (``… | head``)
    the session is asked to stop, resumable (exit status 4, ``stopped`` in the manifest),
    rather than going on unseen or ending as if it had finished."""

    def __init__(self) -> None:
        self.on_closed: Callable[[str], None] | None = None

    def __call__(self, line: str) -> None:
        try:
            print(line, flush=True)
        except (BrokenPipeError, ValueError):  # ValueError: stdout itself was closed
            try:  # later lines (and the interpreter's last flush) go nowhere
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, sys.stdout.fileno())
            except (OSError, ValueError):
                pass
            if self.on_closed is not None:
                self.on_closed("stdout closed")


def _session(a) -> int:
    from hoid.errors import ParameterError, ProtocolError

    from experiment.config import load_config
    from experiment.session import Session, SessionOptions

    if a.headless or a.fast:
        os.environ["SDL_VIDEODRIVER"] = "dummy"
    cfg = load_config(a.config)
    spec = _spec(a)
    problems = spec.analysis_problems()
    if problems and not a.allow_unanalysable:
        # a command-line override is a usage mistake, the protocol's own timing bad input
        err = ParameterError if (a.run_in is not None or a.measurement is not None) else ProtocolError
        raise err(f"{problems[0]}; analysis would refuse every run (use "
                  "--allow-unanalysable for set-up checks)")
    if cfg.source is None and not (a.fast or a.headless):
        print("warning: no lab config: the display scaling is not physical (a "
              f"{cfg.display.width_px} x {cfg.display.height_px} px window taken as "
              f"{cfg.display.screen_width_in:g} inch wide); give --config FILE or set "
              "$MANCTL_EXPERIMENT_CONFIG with [display] width_px, height_px, screen_width_in "
              "(docs/experiment.md)", file=sys.stderr, flush=True)
    out = _StdoutLog()
    try:
        opts = SessionOptions(Path(a.data_dir), a.subject, input_kind=a.input,
                              headless=a.headless, fast=a.fast, resume=a.resume, config=cfg,
                              seed=a.seed, reconnect_timeout=a.reconnect_timeout,
                              order_row=a.order_row, calibration_file=a.calibration, lsl=a.lsl,
                              log=(lambda s: None) if a.quiet else out,
                              preflight=not a.skip_preflight, live=not a.quiet)
    except ParameterError as exc:
        raise _Usage(str(exc)) from None
    session = Session(spec, opts)
    out.on_closed = session.screens.request_stop
    return session.run()


def _plan(a) -> int:
    from experiment.planview import format_plan

    print(format_plan(_spec(a), a.subject, a.order_row))
    return ExitCode.OK


def _devices(a) -> int:
    from experiment.devices import format_devices, list_devices

    d = list_devices()
    print(json.dumps(d, indent=1) if a.json else format_devices(d))
    return ExitCode.OK


def _calibrate(a) -> int:
    from experiment.calibrate import run_calibration
    from experiment.config import load_config
    from experiment.display import Display
    from experiment.inputs import JoystickInput, prepare_sdl_environment
    from hoid.provenance import utc_now
    from experiment.screens import Screens, StopSession, stop_on_sigterm

    cfg = load_config(a.config)
    screens = Screens(None, headless=False, log=print)
    with stop_on_sigterm(screens):
        prepare_sdl_environment()
        dev = JoystickInput(cfg.joystick)
        # calibrate measures a joystick only (it has no --input); sessions run without one
        dev.require(" (a session without a joystick needs no calibration: "
                    "`experiment session --input keyboard|mouse|virtual`)")
        disp = Display(cfg.display)
        screens.attach(disp)
        screens.device = dev
        try:
            cal, info = run_calibration(screens, dev, allow_default=False)
        except StopSession as stop:
            print(f"calibration stopped ({stop.reason}); nothing written", file=sys.stderr)
            return ExitCode.RESUMABLE
        finally:
            disp.close()
    print(f"calibration of {dev.name!r} axis {dev.config.axis}: centre {cal.centre:+.4f}, "
          f"min {cal.minimum:+.4f}, max {cal.maximum:+.4f}")
    if a.out:
        from hoid.atomic import atomic_write_bytes

        rec = {**cal.to_dict(), "method": info["method"], "device": dev.name, "guid": dev.guid,
               "axis": dev.config.axis, "measured_utc": utc_now()}
        atomic_write_bytes(Path(a.out), json.dumps(rec, indent=1).encode())
        print(f"written to {a.out}")
    return ExitCode.OK


def _latin(a) -> int:
    import numpy as np

    from hoid.latin import carryover_counts, williams_square

    sq = williams_square(a.n)
    labels = a.labels.split(",") if a.labels else [str(i + 1) for i in range(a.n)]
    if len(labels) != a.n:
        raise _Usage(f"--labels has {len(labels)} names, expected {a.n}")
    w = max(len(x) for x in labels)
    print(f"# Williams design, {a.n} conditions, {len(sq)} rows; subject k -> row (k-1) mod {len(sq)}")
    for i, row in enumerate(sq):
        print(f"{i + 1:3d}  " + "  ".join(labels[j].rjust(w) for j in row))
    c = carryover_counts(sq)
    off = c[~np.eye(a.n, dtype=bool)]
    print(f"# each ordered neighbour pair occurs {int(off.min())}x (min) .. {int(off.max())}x (max)")
    return ExitCode.OK


def _replay(a) -> int:
    from experiment.replay import describe, render_run, replay_run

    bad = 0
    results = []
    for path in a.runs:
        res = replay_run(path)
        results.append(describe(res))
        bad += not res.ok
        if not a.json:
            print(res.summary())
        if a.render:
            out = Path(a.render)
            if len(a.runs) > 1:
                out = out.with_name(f"{Path(path).stem}_{out.name}")
            written = render_run(path, out, every_s=a.every, strip=not a.frames)
            if not a.json:
                print(f"rendered {len(written)} file(s) to {out}")
    if a.json:
        print(json.dumps(results if len(results) > 1 else results[0]))
    return ExitCode.DATA if bad else ExitCode.OK  # recorded data do not re-simulate


def _recover(a) -> int:
    from experiment import runfile as rf
    from experiment.manifest_writer import MANIFEST_NAME, Manifest
    from experiment.recovery import recovered_into
    from hoid.errors import error_line, exit_status

    d = Path(a.dir)
    problems: list[BaseException] = []

    def in_step(folder: Path, done: list) -> None:
        # under the folder's lock: the manifest follows its recovered runs (as resume does)
        man = folder / MANIFEST_NAME
        got = [r.run_path for r in done if r.error is None and r.what != "empty"]
        if not got or not man.is_file():
            return
        try:
            m = Manifest.load(man)
            if recovered_into(m, got):
                m.save()
        except (rf.RunFileError, OSError) as exc:
            print(f"failed: {error_line(exc)}", file=sys.stderr)
            problems.append(exc)

    # each folder while holding its session lock: one a session uses is left alone
    results = rf.recover_all(d, clean=True, on_folder=in_step)
    if not [r for r in results if r.what != "removed"]:
        print(f"no journals under {d}")
    status = ExitCode.OK
    for r in results:
        print(r.line(), file=sys.stderr if r.error else sys.stdout)
        if r.error is not None:
            status = max(status, exit_status(r.error))
    for exc in problems:
        status = max(status, exit_status(exc))
    return status


_COMMANDS = {"session": _session, "plan": _plan, "devices": _devices, "calibrate": _calibrate,
             "latin-square": _latin, "replay": _replay, "recover": _recover}


def main(argv: list[str] | None = None) -> int:
    from hoid.errors import cli_main

    from experiment.inputs import NoJoystickError
    from experiment.manifest_writer import SessionExistsError

    a = _parser().parse_args(argv)
    prog = f"python -m experiment {a.cmd}"

    def body() -> int:
        try:
            if a.cmd == "bench":
                from experiment.bench import main as bench_main

                return bench_main(a)
            return int(_COMMANDS[a.cmd](a))
        except (_Usage, SessionExistsError) as exc:
            print(f"{prog}: error: {exc}", file=sys.stderr)
            return ExitCode.USAGE
        except NoJoystickError as exc:
            print(f"{prog}: error: {exc}", file=sys.stderr)
            return ExitCode.DEVICE_LOST
        except KeyboardInterrupt:
            print(f"{prog}: interrupted; continue with --resume", file=sys.stderr)
            return ExitCode.INTERRUPTED

    # the rest (bad files and values, full disk, Ctrl-C, a closed pipe): one line and the
    # status of hoid.errors.exit_status; ValueError: a value refused by a library (3)
    return cli_main(prog, body, catch=(ValueError,))


if __name__ == "__main__":
    from hoid.errors import exit_with

    exit_with(main())
