"""Reference tables in data/reference: content against the printed tables and Eqs. 20-21."""

import re
import math

import numpy as np
import pytest

from hoid import reference as ref
from hoid.errors import DataError

PAPER_I_POOL = ("K_e", "T_Le", "tau_v", "omega_nms", "zeta_nms", "T_lf")   # gridded in Φ (not tau_f, K_f)


def test_all_tables_load_and_cite_their_source():
    names = ref.available_tables()
    assert {"paper1_table3", "paper2_table2", "app_table4_1", "app_table5_1", "prelim_table7_2",
            "paper2_table3", "app_table1_3", "app_table2_1", "app_table2_2", "paper1_table4"} <= set(names)
    for n in names:
        t = ref.load_table(n)
        # cited by thesis part and table (or equation), never by lines of a text file
        assert re.match(r"(Paper I{1,2}|App\.|Prelim\.) (Table|Eq\.|Sec\.) ", t.source), (n, t.source)
        assert not re.search(r"\blines?\b", t.source), (n, t.source)


def test_parameter_sets_as_printed():
    assert ref.parameter_set("paper2_table2", "DI") == {
        "K_e": 0.33, "T_Le": 1.27, "tau_v": 0.33, "omega_nms": 7.4, "zeta_nms": 0.13, "K_f": 0.95,
        "tau_f": 1.05, "T_lf": 1.15}
    # the τ_f inconsistency is kept: Paper I 0.95 s, Paper II 1.05 s
    assert ref.parameter_set("paper1_table3", "DI")["tau_f"] == 0.95
    si = ref.condition("paper2_table2", "SI")
    assert si.plant.kind == "SI" and si.plant_printed == "1.5/(jw)^2"   # printed wrong, stored as SI
    assert ref.condition("app_table5_1", "DI").plant.K == 5.0
    assert ref.condition("paper2_table2", "DI").plant.K == 1.5
    assert ref.conditions("prelim_table7_2") == ("SIPS", "SIPR", "DIPS", "DIPR")
    dipr = ref.condition("prelim_table7_2", "DIPR")
    assert dipr.preview_time == 1.0 and dipr.params["tau_n"] == 0.0 and dipr.params["T_ln"] == 5.89
    assert "tau_f" not in ref.parameter_set("prelim_table7_2", "SIPS")
    assert ref.condition("app_table4_1", "SI").plant is None


def test_paper2_step_sizes_follow_eq21():
    lim, n, step = ref.limits("paper2_table3"), ref.pool_steps("paper2_table3"), ref.step_sizes("paper2_table3")
    for name, k in n.items():
        lo, hi = lim[name]
        # printed to two decimals
        assert round((hi - lo) / (k - 1), 2) == pytest.approx(step[name], abs=1e-12), name
        v = ref.pool_vector(lo, hi, k)
        # Eq. 21 end point: rounding only (measured 1.1e-16)
        assert v[0] == lo and v[-1] == pytest.approx(hi, rel=1e-14, abs=0) and v.size == k
    # Paper II Sec. IV-B4: DI ≈ 2.6e9 before filtering, SI ≈ 7e7 (T_Le omitted); the exact
    # products against those counts to two significant digits, 1 % a regression tripwire
    # (measured 0.77 % and 0.47 %)
    di = math.prod(n[p] for p in PAPER_I_POOL)
    assert di == pytest.approx(2.6e9, rel=0.01)
    assert di / n["T_Le"] == pytest.approx(7.2e7, rel=0.01)


@pytest.mark.parametrize("pool", ["CP1", "CP2", "CP3", "CP4", "CP5", "CP6", "CP7", "CP10", "CP12"])
def test_app_table2_1_pools(pool):
    lim = ref.limits("app_table2_1")
    steps, sizes = ref.pool_steps("app_table2_1", pool), ref.step_sizes("app_table2_1", pool)
    d = int(pool[2:])
    # Eq. 20: n = n_theta,1 · d_CP with n_theta,1 of Paper I Table IV
    assert steps == ref.pool_steps("paper1_table4", density=d)
    for name, k in steps.items():
        lo, hi = lim[name]
        # printed with three decimals at most: rounding error <= 0.0005 (+ float slack)
        assert (hi - lo) / (k - 1) == pytest.approx(sizes[name], abs=5.1e-4), name


def test_app_table2_2_columns_swapped():
    printed = ref.pool_sizes(corrected=False)
    fixed = ref.pool_sizes()
    for pool, s in fixed.items():
        steps = ref.pool_steps("app_table2_1", pool)
        di = math.prod(steps[p] for p in PAPER_I_POOL)
        si = di / steps["T_Le"]
        # two significant digits printed: relative rounding error < 5 %
        assert s["DI"] == pytest.approx(di, rel=0.05) and s["SI"] == pytest.approx(si, rel=0.05), pool
        assert printed[pool]["SI"] == s["DI"]


def test_limit_columns_and_inconsistencies():
    assert ref.limits("app_table1_3")["zeta_nms"] == (0.1, 1.0)
    assert ref.limits("paper2_table3")["zeta_nms"] == (0.05, 1.0)
    assert ref.limits("app_table1_3", "combined_DI")["T_Le"] == (0.76, 2.97)
    with pytest.raises(DataError, match="no limits column 'combined_XX'"):
        ref.limits("app_table1_3", "combined_XX")
    with pytest.raises(DataError, match="give density"):
        ref.pool_steps("paper1_table4")
    with pytest.raises(DataError, match="pool='CP9' unknown"):
        ref.pool_steps("app_table2_1", "CP9")
    with pytest.raises(DataError, match="kind 'parameters'"):
        ref.limits("paper2_table2")
    with pytest.raises(DataError, match="unknown reference table 'nope'"):
        ref.load_table("nope")
    with pytest.raises(DataError, match="no condition 'GAIN'"):
        ref.parameter_set("paper2_table2", "GAIN")


@pytest.mark.parametrize("text, match", [
    ('kind = "parameters"\nsource = "Paper II Table X"\n[conditions.A]\nparams = { K_x = 1.0 }\n',
     r"key 'conditions\.A\.params\.K_x' = 1\.0 is invalid: unknown parameter"),
    ('kind = "limits"\nsource = "x"\n[limits]\nK_e = [2.0, 0.1]\n',
     r"key 'limits\.K_e' = \[2\.0, 0\.1\] is invalid: must be \[min, max\] with min < max"),
    ('kind = "limits"\n[limits]\nK_e = [0.1, 2.0]\n', r"key 'source' = None"),
    ('kind = "table"\nsource = "x"\n', r"key 'kind' = 'table' is invalid: one of parameters"),
    ('kind = "parameters"\nsource = "x"\n[conditions.A]\nparams = { K_e = 1.0 }\nplant = { type = "XI" }\n',
     r"key 'conditions\.A\.plant'.*unknown plant type 'XI'"),
    ('kind = "limits"\nsource = "x"\n[limits]\nK_e = [0.1, 2.0]\n[pool_steps]\nK_e = 1.5\n',
     r"key 'pool_steps\.K_e' = 1\.5 is invalid: must be an integer >= 2"),
])
def test_invalid_tables(tmp_path, text, match):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(DataError, match=r"bad\.toml: " + match):
        ref.load_table(p)


def test_pool_vector_eq21():
    # rounding only (measured 1.8e-16)
    assert ref.pool_vector(0.1, 2.0, 6).tolist() == pytest.approx([0.1, 0.48, 0.86, 1.24, 1.62, 2.0], rel=1e-14, abs=0)
    with pytest.raises(DataError, match="n >= 2"):
        ref.pool_vector(0.0, 1.0, 1)
    assert np.all(np.diff(ref.pool_vector(4, 16, 48)) > 0)


#: Paper II Table III, top half, as printed: [min, max] per parameter (s, rad/s, -)
_TABLE3_PRINTED = {"K_e": (0.1, 2.0), "T_Le": (0.6, 3.0), "tau_v": (0.1, 0.4), "omega_nms": (4.0, 16.0),
                   "zeta_nms": (0.05, 1.0), "K_f": (0.1, 2.0), "tau_f": (0.3, 2.0), "T_lf": (0.1, 1.6)}


@pytest.mark.parametrize("kind", ["SI", "DI"])
def test_nm_bounds_and_ssid_pool_are_one_table(kind):
    # Paper II applies the Table III limits to every identification method: the
    # Nelder-Mead bounds (the model's parameter spec, with the task rule for a 2 s
    # preview) and the ends of the SSID candidate-pool grids are the printed limits
    from hoid.identify.bounds import task_spec
    from hoid.models.operator import PARAMETERS, PreviewModel
    from hoid.ssid.pool import DEFAULT_LIMITS, CandidatePool

    assert {k: tuple(v) for k, v in ref.limits("paper2_table3").items()} == _TABLE3_PRINTED
    spec = task_spec(PreviewModel(kind, "preview").spec, 2.0)
    pool = CandidatePool.from_steps(kind)
    for name in spec.names:
        lo, hi = _TABLE3_PRINTED[name]
        i = spec.names.index(name)
        assert (spec.lower[i], spec.upper[i]) == (lo, hi), name
        assert (PARAMETERS[name].lower, PARAMETERS[name].upper) == (lo, hi), name
        if name != "K_f":  # K_f is not gridded: SSID finds it by the quadratic minimisation
            assert DEFAULT_LIMITS[name] == (lo, hi), name
            assert (pool.grids[name][0], pool.grids[name][-1]) == pytest.approx((lo, hi), abs=1e-12), name
    assert "K_f" in spec.names and "K_f" not in pool.grids


def test_table3_file_changes_both_families(tmp_path, monkeypatch):
    # one source: a changed limit in the data file moves the NM bound and the SSID grid
    import shutil

    from hoid import resources
    from hoid.models import operator
    from hoid.ssid import pool

    data = tmp_path / "data"
    shutil.copytree(resources.data_dir(), data)
    table = data / "reference" / "paper2_table3.toml"
    table.write_text(table.read_text(encoding="utf-8").replace("tau_v = [0.1, 0.4]", "tau_v = [0.12, 0.38]"),
                     encoding="utf-8")
    caches = (operator._parameters, operator._spec_of, pool._reference_defaults)
    for c in caches:
        c.cache_clear()
    monkeypatch.setattr(resources, "data_dir", lambda: data)
    try:
        i = operator.PreviewModel("DI").spec.names.index("tau_v")
        assert operator.PreviewModel("DI").spec.lower[i] == 0.12
        assert operator.PreviewModel("DI").spec.upper[i] == 0.38
        g = pool.CandidatePool.from_steps("DI").grids["tau_v"]
        assert (g[0], g[-1]) == pytest.approx((0.12, 0.38), abs=1e-12)
    finally:
        monkeypatch.undo()
        for c in caches:
            c.cache_clear()
