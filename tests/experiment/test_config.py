"""The lab config is type-checked strictly; instructions follow the display type; the
shipped protocols pass the fail-early timing check."""

import pytest

from hoid.errors import ProtocolError

from experiment.config import ConfigError, load_config
from experiment.instructions import instruction_lines
from experiment.protocol_adapter import load_spec


@pytest.mark.parametrize("text, message", [
    ('[display]\nfullscreen = "no"\n', "[display]: fullscreen='no' is invalid; allowed: true or false"),
    ("[display]\nfullscreen = 0\n", "fullscreen=0 is invalid; allowed: true or false"),
    ("[joystick]\nsign = -1.5\n", "[joystick]: sign=-1.5 is invalid; allowed: an integer"),
    ("[joystick]\nsign = 2\n", "[joystick] sign=2 is invalid; allowed: 1, -1"),
    ("[display]\nwidth_px = 1920.7\n", "width_px=1920.7 is invalid; allowed: an integer"),
    ('[display]\nwidth_px = "1920"\n', "width_px='1920' is invalid; allowed: an integer"),
    ("[display]\nscreen_width_in = true\n", "screen_width_in=True is invalid; allowed: a finite number"),
    ("[display]\nindex = -1\n", "[display] index=-1 is invalid; allowed: >= 0"),
    ('[console]\nresearcher = "window2"\n', "researcher='window2' is invalid; allowed: 'screen', 'terminal'"),
    ("[display]\nwidth = 3\n", "[display]: unknown key 'width'; allowed: width_px"),
    ('[timing]\npriority = "high"\n', "priority='high' is invalid; allowed: 'normal', 'fifo'"),
    ("[lab]\n", "unknown table(s) 'lab'"),
])
def test_bad_values_are_refused_in_one_line(tmp_path, text, message):
    p = tmp_path / "lab.toml"
    p.write_text(text)
    with pytest.raises(ConfigError) as exc:  # an input file: exit status 3
        load_config(p)
    msg = str(exc.value)
    assert msg.startswith(str(p)) and message in msg and "\n" not in msg


def test_good_config_keeps_types(tmp_path):
    p = tmp_path / "lab.toml"
    p.write_text("[display]\nwidth_px = 1920\nheight_px = 1080\nfullscreen = true\n"
                 "screen_width_in = 21\nindex = 1\n[joystick]\nsign = -1\n"
                 '[console]\nresearcher = "terminal"\n')
    c = load_config(p)
    assert c.display.width_px == 1920 and type(c.display.width_px) is int
    assert c.display.fullscreen is True and c.display.index == 1
    assert c.display.screen_width_in == 21.0 and type(c.display.screen_width_in) is float
    assert c.joystick.sign == -1 and c.console.researcher == "terminal" and c.physical


def test_instructions_fit_display_type_and_orientation():
    up = instruction_lines("preview", orientation="up", preview_time=2.0, input_kind="keyboard")
    assert up[0] == "Keep the orange disc on the white ring at the bottom of the screen."
    assert up[1] == "The white line above it shows where the target goes in the next 2 s."
    assert up[2] == "Use the arrow keys to move the disc left and right."
    right = instruction_lines("preview", orientation="right", preview_time=1.0)
    assert "at the left of the screen" in right[0] and "to its right" in right[1]
    assert right[2] == "Move the stick to move the disc up and down."
    pursuit = instruction_lines("pursuit")
    assert not any("line" in s or "next" in s for s in pursuit)  # no preview to speak of
    comp = instruction_lines("compensatory", orientation="right")
    assert "only your error" in comp[1] and "white mark at the left" in comp[0]
    own = instruction_lines("pursuit", texts={"pursuit": ["Follow the ring {where}."]})
    assert own == ["Follow the ring at the bottom of the screen."]
    with pytest.raises(ProtocolError, match=r"unknown placeholder.*allowed: \{where\}"):
        instruction_lines("preview", texts={"preview": ["{nope}"]})


def test_protocol_instructions_key(tmp_path):
    from hoid.resources import shipped_protocol_dir

    text = (shipped_protocol_dir() / "smoke.toml").read_text()
    p = tmp_path / "mine.toml"
    p.write_text(text.replace("[timing]", '[instructions]\npreview = ["Stay on the line {ahead}."]\n\n[timing]'))
    spec = load_spec(p)
    assert spec.instructions == {"preview": ("Stay on the line {ahead}.",)}
    p.write_text(text.replace("[timing]", '[instructions]\nsideways = ["x"]\n\n[timing]'))
    with pytest.raises(ProtocolError, match="instructions.sideways"):
        load_spec(p)


@pytest.mark.parametrize("name", ["smoke", "bentinck2020", "vanderel2016"])
def test_shipped_protocols_are_analysable(name):
    assert load_spec(name).analysis_problems() == []
