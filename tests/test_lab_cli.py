"""Small things a lab trips over, driven as typed: one --version string for the three
command lines, config errors exit 3 as documented, calibrate's hint names only options
that exist."""

import os
import subprocess
import sys
from pathlib import Path

from hoid import __version__
from hoid.exitcodes import ExitCode

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "SDL_VIDEODRIVER": "dummy"}


def _cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", *args], cwd=ROOT, env=ENV, capture_output=True,
                          text=True, timeout=120, **kw)


def test_one_version_string_for_every_command_line():
    outs = {m: _cli(m, "--version") for m in ("hoid", "experiment", "analysis")}
    assert {m: (o.returncode, o.stdout) for m, o in outs.items()} == {
        m: (0, f"manctl {__version__}\n") for m in outs}


def test_a_bad_lab_config_exits_3_naming_the_key(tmp_path):
    cfg = tmp_path / "lab.toml"
    cfg.write_text('[timing]\npriority = "high"\n')
    out = _cli("experiment", "session", "--protocol", "smoke", "--subject", "S01", "--input",
               "virtual", "--fast", "--config", str(cfg), "--data-dir", str(tmp_path / "d"))
    assert out.returncode == ExitCode.DATA == 3, out.stderr
    err = out.stderr.strip()
    assert str(cfg) in err and "priority='high' is invalid" in err and "\n" not in err
    assert not (tmp_path / "d").exists()


def test_calibrate_without_a_stick_suggests_no_option_it_lacks(tmp_path):
    out = _cli("experiment", "calibrate", "--out", str(tmp_path / "cal.json"))
    assert out.returncode != 0 and "no joystick" in out.stderr
    helptext = _cli("experiment", "calibrate", "--help").stdout
    assert "--input" not in helptext  # calibrate has no --input ...
    # ... so the hint points at the session's option, by the command that has it
    assert "`experiment session --input keyboard|mouse|virtual`" in out.stderr
    assert "or use --input" not in out.stderr
