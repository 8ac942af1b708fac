"""The subject's window is findable by lab scripts: title and WM class ``manctl`` on a
real X server (Xvfb), looked up with xdotool as a lab script would."""

import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

_OPEN = """
import sys
from experiment.config import DisplayConfig
from experiment.display import Display
from experiment.inputs import prepare_sdl_environment
prepare_sdl_environment()
d = Display(DisplayConfig(width_px=640, height_px=400, screen_width_in=10.0))
d.message("ready")
print("OPEN", d.driver, flush=True)
sys.stdin.readline()
d.close()
"""


def _xdotool(env, *args) -> list[str]:
    out = subprocess.run(["xdotool", *args], env=env, capture_output=True, text=True, timeout=30)
    return out.stdout.split()


@pytest.mark.slow
def test_xdotool_finds_the_window_by_class_and_title(x11_env):
    if shutil.which("xdotool") is None:
        pytest.fail("xdotool is not installed (apt-get install xdotool): the check needs it")
    env = {**x11_env, "PYTHONPATH": str(ROOT)}
    env.pop("SDL_VIDEO_X11_WMCLASS", None)
    assert _xdotool(env, "search", "--class", "manctl") == []  # nothing before the window
    proc = subprocess.Popen([sys.executable, "-c", _OPEN], cwd=ROOT, env=env, text=True,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        assert proc.stdout.readline().split() == ["OPEN", "x11"], proc.stderr.read()
        deadline = time.monotonic() + 20  # the window manager-less X server maps it at once;
        found = []                          # a loaded machine may take a moment
        while not found and time.monotonic() < deadline:
            found = _xdotool(env, "search", "--class", "manctl")
            time.sleep(0.05)
        assert len(found) >= 1
        assert set(_xdotool(env, "search", "--classname", "manctl")) & set(found)
        assert set(_xdotool(env, "search", "--name", "^manctl$")) & set(found)
        names = {subprocess.run(["xdotool", "getwindowname", w], env=env, capture_output=True,
                                text=True, timeout=30).stdout.strip() for w in found}
        assert "manctl" in names
        cls = subprocess.run(["xprop", "-id", found[0], "WM_CLASS"], env=env,
                             capture_output=True, text=True, timeout=30).stdout
        assert cls.strip() == 'WM_CLASS(STRING) = "manctl", "manctl"', cls
    finally:
        proc.communicate("\n", timeout=30)
    assert proc.returncode == 0
