"""Command line: one-line errors, latin-square, replay exit status, render."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from hoid.exitcodes import ExitCode

from experiment.__main__ import main

ROOT = Path(__file__).resolve().parents[2]


def _cli(*args):
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "experiment", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("args, status, message", [
    (["--protocol", "nope", "--subject", "S01", "--input", "virtual", "--fast"],
     ExitCode.DATA, "nope"),
    (["--protocol", "smoke", "--subject", "S01", "--input", "keyboard", "--fast"],
     ExitCode.USAGE, "--fast runs without a person and needs --input virtual"),
    (["--protocol", "smoke", "--subject", "S01", "--headless"], ExitCode.DEVICE_LOST,
     "no joystick"),
    (["--protocol", "smoke", "--subject", "S01", "--input", "trackball"], ExitCode.USAGE,
     "invalid choice"),
    # analysis reads exactly one base period (30 s for smoke): refused before anything runs
    (["--protocol", "smoke", "--subject", "S01", "--input", "virtual", "--fast",
      "--measurement", "7"], ExitCode.USAGE, "measurement = 7 s is not one base period of the "
     "forcing of condition(s) SI-td, DI-t; allowed: 30 s"),
    (["--protocol", "smoke", "--subject", "S01", "--input", "virtual", "--fast",
      "--order-row", "3"], ExitCode.USAGE, "--order-row 3 is invalid; allowed: 1..2"),
])
def test_user_errors_are_one_line(tmp_path, capsys, args, status, message):
    code = main(["session", "--data-dir", str(tmp_path), *args]) if "trackball" not in args \
        else None
    if code is None:  # argparse errors exit
        with pytest.raises(SystemExit) as exc:
            main(["session", "--data-dir", str(tmp_path), *args])
        code = exc.value.code
    err = capsys.readouterr().err.strip()
    assert code == status and message in err and "\n" not in err and "Traceback" not in err
    assert not (tmp_path / "S01").exists()  # nothing was created


def test_latin_square_command(capsys):
    assert main(["latin-square", "4", "--labels", "a,b,c,d"]) == 0
    out = capsys.readouterr().out.splitlines()
    rows = [line.split()[1:] for line in out if not line.startswith("#")]
    assert len(rows) == 4 and all(sorted(r) == ["a", "b", "c", "d"] for r in rows)
    assert "each ordered neighbour pair occurs 1x (min) .. 1x (max)" in out[-1]


@pytest.mark.slow
def test_session_replay_render_through_the_cli(tmp_path, capsys):
    args = ["session", "--protocol", "smoke", "--subject", "S05", "--data-dir", str(tmp_path),
            "--input", "virtual", "--fast", "--quiet", "--run-in", "0.5", "--measurement", "3"]
    assert main(args + ["--allow-unanalysable"]) == 0
    runs = sorted((tmp_path / "S05").glob("*_meas_*.parquet"))
    assert len(runs) == 4
    strip = tmp_path / "strip.png"
    # the real entry point, in a fresh process
    out = _cli("replay", str(runs[0]), "--render", str(strip), "--every", "0.5")
    assert out.returncode == 0 and out.stdout.startswith("OK"), out.stdout + out.stderr
    import pygame

    img = pygame.image.load(str(strip))
    assert img.get_size() == (7 * 480, 300)  # 3.5 s every 0.5 s: 7 frames in one row
    capsys.readouterr()
    assert main(args + ["--allow-unanalysable"]) == ExitCode.USAGE
    assert "already exists" in capsys.readouterr().err
    assert main(["replay", str(tmp_path / "missing.parquet")]) == ExitCode.DATA


def test_version_help_and_examples():
    out = _cli("--version")
    assert out.returncode == 0 and out.stdout.startswith("manctl ")
    top = _cli("--help").stdout
    assert "examples:" in top and "4 stopped, resumable" in top
    for cmd in ("session", "plan", "devices", "calibrate", "latin-square", "replay", "recover",
                "bench"):
        from experiment.__main__ import _parser

        sub = _parser()._subparsers._group_actions[0].choices[cmd]
        for act in sub._actions:
            assert act.help, f"{cmd} {act.option_strings or act.dest} has no help text"


def test_plan_prints_the_whole_session(capsys):
    assert main(["plan", "--protocol", "bentinck2020", "--subject", "S03"]) == 0
    out = capsys.readouterr().out
    # App. Table 6.1 as printed, row 3 for subject 3
    assert "order: row 3 of 4 (table, row from subject id): SI-td -> DI-t -> SI-t -> DI-td" in out
    assert out.count("1 familiarisation run(s), then 6..20 training runs") == 4
    assert "break 600 s" in out and "NOT ANALYSABLE" not in out
    assert main(["plan", "--protocol", "bentinck2020", "--subject", "S03", "--order-row", "1"]) == 0
    assert "order: row 1 of 4 (table, row from --order-row)" in capsys.readouterr().out


def test_order_row_overrides_the_subject_row(tmp_path, capsys):
    assert main(["session", "--protocol", "smoke", "--subject", "S01", "--data-dir", str(tmp_path),
                 "--input", "virtual", "--fast", "--quiet", "--order-row", "2",
                 "--run-in", "0.2", "--measurement", "0.3", "--allow-unanalysable"]) == 0
    import json

    plan = json.loads((tmp_path / "S01" / "session.json").read_text())["plan"]
    # S01 alone would take row 1 (SI-td first)
    assert plan["order"] == ["DI-t", "SI-td"] and plan["row"] == 1
    assert plan["row_from"] == "--order-row" and plan["analysable"] is False


def test_without_lab_config_the_session_warns_scaling_is_not_physical(tmp_path, capsys,
                                                                       monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path))  # no ~/.config/manctl/experiment.toml
    monkeypatch.delenv("MANCTL_EXPERIMENT_CONFIG", raising=False)
    # a window would open (dummy driver), then the missing joystick stops the session
    code = main(["session", "--protocol", "smoke", "--subject", "S01", "--data-dir",
                 str(tmp_path / "d")])
    err = capsys.readouterr().err
    assert code == ExitCode.DEVICE_LOST and "no joystick" in err
    assert ("warning: no lab config: the display scaling is not physical (a 1280 x 800 px "
            "window taken as 20 inch wide); give --config FILE") in err
