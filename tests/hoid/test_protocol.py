"""Protocols: shipped files, immutability, and one clear error per kind of mistake."""

import dataclasses
import hashlib
import re

import pytest

from hoid import reference as ref
from hoid.errors import ProtocolError
from hoid.forcing import load_forcing
from hoid.latin import is_carryover_balanced, is_latin
from hoid.resources import shipped_protocol_dir
from hoid.protocol import RunTiming, TrainingRule, available_protocols, load_protocol

PROTOCOL_DIR = shipped_protocol_dir()
SMOKE = (PROTOCOL_DIR / "smoke.toml").read_text()


def test_shipped_protocols():
    assert {"bentinck2020", "vanderel2016", "smoke"} <= set(available_protocols())
    for n in available_protocols():
        p = load_protocol(n)
        assert p.content_hash == hashlib.sha256((PROTOCOL_DIR / f"{n}.toml").read_bytes()).hexdigest()
        assert p.source and p.conditions


def test_bentinck2020():
    p = load_protocol("bentinck2020")
    assert p.condition_ids == ("SI-t", "SI-td", "DI-t", "DI-td")
    assert p.timing == RunTiming(128.0, 8.0, 120.0, 100.0)
    assert p.session.measurement_runs == 5 and p.session.training.min_runs == 6
    assert p.session.break_every == 2 and p.session.break_s == 600.0
    for c in p.conditions:
        assert c.preview_time == 2.0 and c.display == "preview" and c.forcing == "bentinck2020"
        assert c.target_realisations == (1, 2, 3, 4, 5)
        assert c.disturbance == c.id.endswith("td")
        kind = c.id[:2]
        assert c.model_params == ref.parameter_set("paper2_table2", kind)   # Paper II Table II values
        assert c.T_lr == {"SI": 0.2, "DI": 12.0}[kind]
    assert p.condition("DI-t").plant.K == 5.0 and p.condition("DI-t").operator["tau_f"] == 1.05
    assert p.condition("SI-t").noise_ratio == 0.25 and p.condition("DI-td").noise_ratio == 0.7
    # App. Table 6.1 kept as printed: Latin, not carry-over balanced
    assert p.order.kind == "table" and is_latin(p.order.table) and not is_carryover_balanced(p.order.table)
    assert [c.id for c in p.order_for(1)] == ["DI-td", "SI-t", "DI-t", "SI-td"]
    assert p.order.order_for("S03") == ("SI-td", "DI-t", "SI-t", "DI-td")
    assert p.order.order_for("S05") == p.order.order_for(1)
    assert p.forcing_for("SI-td").has_disturbance


def test_vanderel2016():
    p = load_protocol("vanderel2016")
    assert p.order.kind == "williams" and p.order.carryover_balanced
    assert {c.id: c.preview_time for c in p.conditions} == {"SIPS": 0.0, "SIPR": 1.0, "DIPS": 0.0, "DIPR": 1.0}
    for c in p.conditions:
        assert c.model_params == ref.parameter_set("prelim_table7_2", c.id)
        assert c.plant.K == ref.condition("prelim_table7_2", c.id).plant.K
        assert c.display == ("pursuit" if c.preview_time == 0 else "preview")
    assert p.forcing["vanderel2016"].targets == load_forcing("vanderel2016").targets


def test_smoke_is_small():
    p = load_protocol("smoke")
    assert len(p.conditions) == 2
    f = p.forcing["smoke"]
    assert p.timing.measurement == f.base_period and p.timing.duration == p.timing.run_in + f.base_period
    assert p.timing.measurement_slice == slice(200, 3200)
    runs = len(p.conditions) * (p.session.familiarisation_runs + p.session.training.max_runs)
    assert runs * p.timing.duration <= 300.0   # at most 5 simulated minutes per session


def test_immutable():
    p = load_protocol("smoke")
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.name = "x"
    with pytest.raises(TypeError):
        p.conditions[0].operator["K_e"] = 2.0


def test_to_dict_json():
    import json
    d = json.loads(json.dumps(load_protocol("smoke").to_dict()))
    assert d["conditions"][1]["plant"]["kind"] == "DI" and "smoke" in d["forcing"]


def test_di_gain_1p5_expressible(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text(SMOKE.replace('{ type = "DI", gain = 5.0 }', '{ type = "DI", gain = 1.5 }'))
    assert load_protocol(f).condition("DI-t").plant.K == 1.5


def _with(tmp_path, old, new, append=""):
    assert old in SMOKE, old
    f = tmp_path / "bad.toml"
    f.write_text(SMOKE.replace(old, new, 1) + append)
    return f


INLINE = """
[forcing_sets.mine]
base_period = 30.0
target = { harmonics = [2, 5], amplitudes = [0.3, 0.3], phases = [[0.0, 1.0], [1.0, 2.0]] }
disturbance = { harmonics = [3, 5], amplitudes = [0.1, 0.1], phases = [0.0, 0.0] }
"""

CASES = [
    # (old, new, expected key, expected part of the message)
    ("[timing]\nduration = 32.0", "[timing_x]\nduration = 32.0", "timing_x", "unknown key"),
    ('plant = { type = "SI", gain = 1.5 }', 'plant = { type = "TI", gain = 1.5 }', "conditions[0].plant",
     "unknown plant type 'TI'"),
    ("run_in = 2.0", "run_in = -2.0", "timing.run_in", "must be >= 0"),
    ("run_in = 2.0", "run_inn = 2.0", "timing.run_inn", "unknown key; allowed keys: duration, fs"),
    ("duration = 32.0 ", "duration = 31.0 ", "timing.measurement", "must not exceed duration = 31 s"),
    ("measurement = 30.0", "measurement = 20.0", "timing.measurement", "whole number (>= 1) of base periods"),
    ("fs = 100.0", "fs = 0.0", "timing.fs", "must be > 0"),
    ('forcing = "smoke"', 'forcing = "mine"', "forcing_sets.mine.disturbance.harmonics",
     "[5] overlap the target harmonics"),
    ('kind = "williams"', 'kind = "table"\ntable = [["SI-td", "DI-t"], ["SI-td", "DI-t"]]', "order.table",
     "is not a Latin square"),
    ('kind = "williams"', 'kind = "table"\ntable = [["SI-td", "DI-x"], ["DI-t", "SI-td"]]', "order.table[0][1]",
     "must be a condition id"),
    ('kind = "williams"', 'kind = "random"', "order.kind", "must be 'williams'"),
    ('kind = "williams"', 'kind = "williams"\ntable = [["SI-td", "DI-t"]]', "order.table", "not allowed"),
    ("target_realisations = [1, 2]", "target_realisations = [1, 3]", "conditions[0].target_realisations",
     "distinct integers in 1..2"),
    ("preview_time = 2.0", "preview_time = 0.5", "conditions[0].operator.tau_f", "must be <= preview_time"),
    ('display = "preview"', 'display = "pursuit"', "conditions[0].preview_time", "must be 0 for display"),
    ('display = "preview"', 'display = "overhead"', "conditions[0].display", "must be one of preview"),
    ("T_Le = 1.27, ", "", "conditions[1].operator.T_Le", "missing; a DI plant"),
    ("noise_ratio = 0.2", "noise_ratio = 1.2", "conditions[1].operator.noise_ratio", "must be in [0, 1)"),
    ("noise_ratio = 0.2", "noise_ratio = 0.2, K_x = 1.0", "conditions[1].operator.K_x", "unknown operator key"),
    ("K_e = 0.33", "K_e = -0.33", "conditions[1].operator.K_e", "must be a finite number >= 0"),
    ('id = "DI-t"', 'id = "SI-td"', "conditions[1].id", "not used by another condition"),
    ("disturbance = false", "disturbance = true", "conditions[1].disturbance", None),
    ("min_runs = 2", "min_runs = 0", "session.training.min_runs", "must be an integer >= 1"),
    ("window = 2", "window = 3", "session.training", "window <= min_runs"),
    ("measurement_runs = 2", "measurement_runs = 4", "session.measurement_runs", "exceeds the training window"),
    ('forcing = "smoke"', 'forcing = "nosuchset"', "conditions[0].forcing", "unknown forcing set 'nosuchset'"),
    ('forcing = "smoke"', 'forcing = "smoke"\ndisturbance_scaling = "at_output"', "conditions[0].disturbance_scaling",
     "must be one of plant_input, output_equivalent"),
]


@pytest.mark.parametrize("old, new, key, part", CASES, ids=[c[2] for c in CASES])
def test_validation_errors(tmp_path, old, new, key, part):
    if key == "conditions[1].disturbance":
        # a disturbance requested from a set without one (sheffler2019: T = 60 s → measurement 60 s)
        f = _with(tmp_path, "disturbance = false", 'disturbance = true\nforcing = "sheffler2019"\n'
                  "target_realisations = [1]")
        part = "'sheffler2019' has no disturbance signal"
    else:
        f = _with(tmp_path, old, new, INLINE if key.startswith("forcing_sets") else "")
    pattern = re.escape(f"{f}: key '{key}'") + ".*" + re.escape(part)
    with pytest.raises(ProtocolError, match=pattern):
        load_protocol(f)


def test_missing_section_and_bad_toml(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(SMOKE.replace("[order]\nkind = \"williams\"\n", ""))
    with pytest.raises(ProtocolError, match=re.escape(f"{f}: key 'order' = None") + ".*missing"):
        load_protocol(f)
    f.write_text("name = [\n")
    with pytest.raises(ProtocolError, match="not valid TOML"):
        load_protocol(f)
    with pytest.raises(ProtocolError, match="unknown protocol 'nope'"):
        load_protocol("nope")


def test_expect_balanced_rejects_table_6_1(tmp_path):
    text = (PROTOCOL_DIR / "bentinck2020.toml").read_text().replace('kind = "table"',
                                                                      'kind = "table"\nexpect_balanced = true')
    f = tmp_path / "b.toml"
    f.write_text(text)
    with pytest.raises(ProtocolError, match="order.table.*not first-order carry-over balanced"):
        load_protocol(f)


def test_training_rule():
    r = TrainingRule(window=5, tolerance=0.15, min_runs=6, max_runs=8)
    assert r.is_steady([1.0] * 5, [2.0] * 5)
    # CV of [1, 2, 1, 2, 1] = sqrt(0.3)/1.4 = 0.39 > 0.15 (by hand)
    assert not r.is_steady([1, 2, 1, 2, 1], [1] * 5)
    assert not r.finished([1.0] * 5, [1.0] * 5)          # fewer than min_runs
    assert r.finished([1.0] * 6, [1.0] * 6)
    assert r.finished([1, 2] * 4, [1] * 8)               # max_runs reached
    assert not r.finished([1, 2] * 3 + [1], [1] * 7)


def test_inline_and_file_forcing(tmp_path):
    ok = INLINE.replace("[3, 5]", "[3, 7]")
    f = _with(tmp_path, 'forcing = "smoke"', 'forcing = "mine"', ok)
    p = load_protocol(f)
    assert p.forcing["mine"].disturbance.harmonics.tolist() == [3, 7]
    load_forcing("smoke").save(tmp_path / "my_smoke.toml")
    g = tmp_path / "g.toml"
    g.write_text(SMOKE.replace('forcing = "smoke"', 'forcing = "my_smoke.toml"'))   # relative to the protocol
    assert load_protocol(g).forcing["my_smoke.toml"].targets == load_forcing("smoke").targets


def test_smoke_runs_give_usable_frequency_data():
    """Two simulated measurement runs per smoke condition estimate H_cl,t in band well."""
    import numpy as np

    from hoid.models.operator import model_for_plant
    from hoid.models.remnant import RemnantSpec
    from hoid.simulate import simulate_frequency, simulate_runs

    p = load_protocol("smoke")
    for c in p.conditions:
        fs = p.forcing_for(c)
        m = model_for_plant(c.plant.kind, c.preview_time, c.display)
        theta = {k: c.model_params[k] for k in m.names}
        dist = fs.disturbance if c.disturbance else None
        exact = simulate_frequency(c.plant, m, theta, fs.target(1), dist)
        fd = simulate_runs(c.plant, m, theta, [fs.target(r) for r in c.target_realisations], dist,
                           remnant=RemnantSpec(c.noise_ratio, c.T_lr), seed=1, fs=p.timing.fs,
                           run_in=p.timing.run_in)
        # in-band sines (k <= 3): over seeds 0-9 the worst relative error was 0.12 (DI), 0.05 (SI);
        # 0.25 leaves a factor 2 and still fails for a broken loop or forcing
        err = np.abs(fd.H_cl_t[:3] / exact.H_cl_t[:3] - 1)
        assert err.max() < 0.25, (c.id, err)


def test_disturbance_scaling():
    from hoid.forcing import plant_input_disturbance

    p = load_protocol("bentinck2020")
    di_td = p.condition("DI-td")
    assert di_td.disturbance_scaling == "output_equivalent"
    expected = plant_input_disturbance(p.forcing_for(di_td).disturbance, di_td.plant)
    assert p.disturbance_for(di_td) == expected
    assert p.disturbance_for("DI-t") is None
    smoke = load_protocol("smoke")
    c = [c for c in smoke.conditions if c.disturbance][0]
    assert smoke.disturbance_for(c) == smoke.forcing_for(c).disturbance   # plant_input default
