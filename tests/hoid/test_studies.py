"""Tests of hoid.studies: seeds, task keys, Dask runs, checkpoint/resume, tables, figures.

The Dask tests use real LocalClusters: the paper2 and paper1 runs with 2 workers as
threads of this process (processes=False, start-up < 1 s), the umethods CLI run with one
worker *process* (the CLI default is processes; it checks that tasks pickle; one worker
because each process start-up costs seconds on the shared 2-core machine).
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd
import pytest


from hoid.errors import HoidError, ParameterError
from hoid.studies import build_study, derive_seed, load_results, run_study
from hoid.studies.figures import make_figures, mae_figure
from hoid.studies.tables import ci95, df_spread_summary, method_summary, write_tables

# methods that use the target forcing only (Paper II Table I, App. Table 8.1)
SINGLE_FORCING = frozenset({"SSID", "CLDF_t", "U1_t", "U1_n"})


NM5 = ["CLDF_t", "CLDF_td", "OLDF", "U1_t", "U2_td"]
# fields that legitimately differ between two runs of the same task
TIMING = {"wall_time", "task_time", "sim_time", "fold_time"}


def _same_row(a: dict, b: dict) -> bool:
    keys = (set(a) | set(b)) - TIMING
    for k in keys:
        x, y = a.get(k), b.get(k)
        if isinstance(x, float) and isinstance(y, float) and np.isnan(x) and np.isnan(y):
            continue
        if x != y:
            return False
    return True


# ----------------------------------------------------------------------------- seeds, specs
def test_seed_rule_is_documented_seedsequence():
    import zlib

    # by hand: the documented rule, SeedSequence(seed, spawn_key=(crc32 cell, r, crc32 stream))
    ss = np.random.SeedSequence(7, spawn_key=(zlib.crc32(b"DI_nr0.50"), 3, zlib.crc32(b"fit:U2_td")))
    expect = int(ss.generate_state(1, np.uint64)[0] >> np.uint64(2))
    assert derive_seed(7, "DI_nr0.50", 3, "fit:U2_td") == expect
    # differs in every component
    others = {derive_seed(8, "DI_nr0.50", 3, "fit:U2_td"), derive_seed(7, "SI_nr0.50", 3, "fit:U2_td"),
              derive_seed(7, "DI_nr0.50", 4, "fit:U2_td"), derive_seed(7, "DI_nr0.50", 3, "fit:U1_t")}
    assert expect not in others and len(others) == 4


def test_tasks_unique_order_independent_and_sized():
    spec = build_study("paper2", realisations=3, noise_ratios=[0.0, 0.25], methods=NM5)
    tasks = spec.tasks()
    # noiseless cells get 1 realisation; (5 methods + DF spread) per realisation
    assert len(tasks) == 2 * (1 + 3) * (len(NM5) + 1)
    assert len({t.key for t in tasks}) == len(tasks)
    assert len({t.seed for t in tasks}) == len(tasks)
    # identical calls (same method, other realisation) carry different keys and seeds
    u = [t for t in tasks if t.variant.label == "U2_td" and t.cell.id == "SI_nr0.25"]
    assert len({t.key for t in u}) == 3 and len({t.data_seed for t in u}) == 3
    # all methods of one data kind share the realisation's data seed
    r1 = [t for t in tasks if t.cell.id == "DI_nr0.25" and t.realisation == 1]
    for kind in ("t", "td"):
        assert len({t.data_seed for t in r1 if t.variant.data_kind == kind}) == 1
    assert {t.variant.method for t in r1 if t.variant.data_kind == "t"} == SINGLE_FORCING & set(NM5)
    # seeds do not depend on the order of plants or methods
    spec2 = build_study("paper2", realisations=3, noise_ratios=[0.25, 0.0], plants=["DI", "SI"],
                        methods=NM5[::-1])
    assert {t.key for t in spec2.tasks()} == {t.key for t in tasks}


def test_spec_options_and_errors():
    s = build_study("paper2", quick=True, methods=["SSID", "U2_td"], di_gain=1.5)
    di = [c for c in s.cells if c.plant == "DI"][0]
    assert di.plant_gain == 1.5 and di.T_lr == 12.0 and di.params["tau_f"] == 1.05
    assert [c for c in s.cells if c.plant == "SI"][0].T_lr == 0.2
    assert s.variants[0].options["density"] == 1
    p1 = build_study("paper1", densities=[3, 12])
    assert [v.label for v in p1.variants] == ["SSID_d03", "SSID_d12"]
    assert [c for c in p1.cells if c.plant == "DI"][0].params["tau_f"] == 0.95  # Paper I Table III
    assert s.fingerprint() != build_study("paper2", quick=True, methods=["SSID", "U2_td"]).fingerprint()
    with pytest.raises(ParameterError, match="study='paper3'"):
        build_study("paper3")
    with pytest.raises(ParameterError, match="density d_CP=0 is not allowed; allowed: an integer from 1 to 50"):
        build_study("paper1", densities=[0])
    with pytest.raises(ParameterError, match=r"noise ratio 1\.0"):
        build_study("umethods", noise_ratios=[1.0])


def test_ci95_by_hand():
    # x = [1, 2, 3]: mean 2, s = 1, t_{0.975,2} = 4.302653 -> half width 4.302653/sqrt(3)
    m, lo, hi = ci95([1.0, 2.0, 3.0])
    assert m == 2.0 and hi - m == pytest.approx(4.302653 / np.sqrt(3), rel=1e-6)
    assert ci95([5.0]) == (5.0, 5.0, 5.0)


# ----------------------------------------------------------------------------- Dask runs
@pytest.fixture(scope="module")
def client():
    from hoid.studies.runner import make_client

    c = make_client(workers=2, processes=False)
    yield c
    cluster = c.cluster
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def paper2_quick(tmp_path_factory, client):
    out = tmp_path_factory.mktemp("paper2q")
    spec = build_study("paper2", quick=True, methods=["SSID"] + NM5)
    rep = run_study(spec, out, client=client, progress=False)
    return spec, out, rep


@pytest.mark.slow
def test_paper2_quick_run(paper2_quick):
    spec, out, rep = paper2_quick
    df = rep.results
    assert rep.n_errors == 0 and rep.n_run == rep.n_tasks == len(spec.tasks()) == len(df)
    assert (df["status"] == "ok").all()
    assert rep.n_simulations == 2 * (1 + 2) * 2  # plants x realisations x data kinds
    fits = df[df["method_name"] != "DF_spread"]
    # noiseless: the time simulation matches the exact response to ~1e-5 (simulate docs),
    # so the NM methods that fit U or H_cl recover the reference parameters to << 1 %
    noiseless = fits[(fits["noise_ratio"] == 0) & fits["method"].isin(["U2_td", "U1_t", "CLDF_td"])]
    assert len(noiseless) == 6 and (noiseless["mae"] < 1.0).all()
    assert (noiseless["vaf"] > 99.9).all()
    # noisy data are worse than noiseless for U2_td (a real effect of the remnant)
    u2 = fits[fits["method"] == "U2_td"]
    assert u2[u2["noise_ratio"] == 0.5]["mae"].min() > u2[u2["noise_ratio"] == 0]["mae"].max()
    # SSID and the single-forcing methods consumed target-only data
    assert set(df[df["method_name"].isin(SINGLE_FORCING)]["data_kind"]) == {"t"}
    # DF spread grows with the noise ratio (Paper II Fig. 5 trend)
    s = df_spread_summary(df)
    for plant in ("SI", "DI"):
        g = s[s["plant"] == plant].set_index("noise_ratio")
        assert g.loc[0.5, "sigma_cl_t_mean"] > g.loc[0.0, "sigma_cl_t_mean"]
    # checkpoint files: one per task, named by its key, holding the same row
    files = sorted(p.stem for p in (out / "tasks").glob("*.json"))
    assert files == sorted(t.key for t in spec.tasks())
    assert pd.read_parquet(out / "results.parquet").shape[0] == len(df)


@pytest.mark.slow
def test_resume_reruns_only_missing_and_reproduces(paper2_quick, client, tmp_path):
    spec, out, rep = paper2_quick
    work = tmp_path / "copy"
    shutil.copytree(out, work)
    before = {r["key"]: r for r in load_results(work).to_dict("records")}
    # an "interruption": 4 finished tasks lost (incl. a noisy realisation of each kind)
    lost = [k for k in sorted(before) if "_nr0.50__" in k and "__r002__" in k][:4]
    for k in lost:
        (work / "tasks" / f"{k}.json").unlink()
    # a damaged (half-written) file counts as not done
    (work / "tasks" / f"{lost[0]}.json").write_text('{"key": "trunc')
    seen = []
    r2 = run_study(spec, work, client=client, progress=False, max_tasks=2, on_result=lambda r: seen.append(r["key"]))
    assert r2.n_run == 2 and r2.n_skipped == len(before) - 4
    r3 = run_study(spec, work, client=client, progress=False, on_result=lambda r: seen.append(r["key"]))
    assert r3.n_run == 2 and sorted(seen) == sorted(lost)
    after = {r["key"]: r for r in load_results(work).to_dict("records")}
    assert set(after) == set(before)
    # re-run tasks reproduce the original rows exactly (seeds), timings aside
    for k in lost:
        assert _same_row(before[k], after[k]), k
    # a finished study resumes to nothing
    r4 = run_study(spec, work, client=client, progress=False)
    assert r4.n_run == 0 and r4.n_simulations == 0
    # the realisation count is not part of the fingerprint: a smaller (or larger) study
    # with otherwise equal settings reuses the finished realisations in place
    fewer = build_study("paper2", quick=True, methods=["SSID"] + NM5, realisations=1)
    r5 = run_study(fewer, work, client=client, progress=False)
    assert r5.n_run == 0 and r5.n_skipped == len(fewer.tasks())


def test_resume_refuses_other_settings(tmp_path):
    from hoid.studies.runner import CheckpointStore

    CheckpointStore(tmp_path).open(build_study("umethods", quick=True))
    with pytest.raises(HoidError, match="different settings"):
        run_study(build_study("umethods", quick=True, seed=1), tmp_path, progress=False)


@pytest.mark.slow
def test_tables_and_figures(paper2_quick, tmp_path):
    spec, out, rep = paper2_quick
    tabs = write_tables(rep.results, tmp_path)
    ms = tabs["methods"]
    assert set(ms["method"]) == {"SSID", *NM5}
    assert (tmp_path / "summary_methods.parquet").stat().st_size > 0
    # MAE median of a cell equals the median of its rows
    g = rep.results[(rep.results["method"] == "OLDF") & (rep.results["cell"] == "DI_nr0.50")]
    row = ms[(ms["method"] == "OLDF") & (ms["plant"] == "DI") & (ms["noise_ratio"] == 0.5)].iloc[0]
    assert row["mae_median"] == pytest.approx(float(np.median(g["mae"])))
    # the findings report quotes the table's numbers and judges them
    from hoid.studies.report import findings, holds_text

    rows = findings("paper2", tabs)
    # Paper II Sec. V-B1 states the U2_td figure as a mean ("lowest mean error of around 10%")
    (u2,) = [r for r in rows if r["finding"].startswith("U2_td 'shows the lowest mean error of around 10%")]
    mean = {p: float(ms[(ms["method"] == "U2_td") & (ms["plant"] == p) & (ms["noise_ratio"] == 0.5)]["mae_mean"].iloc[0])
            for p in ("SI", "DI")}
    assert u2["statistic"] == "mean" and f"DI {mean['DI']:.3g} %" in u2["ours"]
    assert u2["holds"] == holds_text({p: 5 <= v <= 15 for p, v in mean.items()})
    assert any(r["finding"].startswith("DF spread (Eqs. 10–11), SI") for r in rows)
    assert all(r["statistic"] for r in rows)  # every thesis number names its statistic (or "none named")
    paths = make_figures("paper2", rep.results, tmp_path, dpi=40)  # low dpi: test time
    assert set(paths) == {"mae", "params_feedback", "params_feedforward", "freq_error", "df_spread", "time"}
    for p in paths.values():
        assert p.exists() and p.stat().st_size > 3_000  # non-empty PNG; content: axes checks below
    # sane axes: the MAE figure plots the medians at the noise ratios, on a log axis
    fig = mae_figure(rep.results)["mae"]
    ax = fig.axes[0]
    assert ax.get_yscale() == "log" and "MAE" in ax.get_ylabel() and "noise ratio" in ax.get_xlabel()
    ys = np.concatenate([c.lines[0].get_ydata() for c in ax.containers])  # one errorbar per method
    si = method_summary(rep.results)
    si = si[si["plant"] == "SI"]
    assert np.allclose(np.sort(ys), np.sort(np.maximum(si["mae_median"].to_numpy(), 1e-3)))
    lo, hi = ax.get_xlim()
    assert lo < 0 < 0.5 < hi


@pytest.mark.slow
def test_paper1_quick(client, tmp_path):
    spec = build_study("paper1", quick=True, plants=["DI"], realisations=1)
    rep = run_study(spec, tmp_path, client=client, progress=False)
    df = rep.results
    assert rep.n_errors == 0 and len(df) == 2 * 2  # (noiseless + 1 noisy) x 2 densities
    assert sorted(set(df["density"])) == [1.0, 2.0]
    # pools of different densities are not nested (Eq. 21 grids of 6 vs 12 steps), so no
    # cost ordering is asserted; the estimates must lie on the pool grid limits though
    assert df["p_K_e"].between(0.1, 2.0).all() and df["p_tau_v"].between(0.1, 0.4).all()
    assert np.isfinite(df["mae"]).all() and (df["wall_time"] > 0).all()
    paths = make_figures("paper1", df, tmp_path, dpi=40)
    assert set(paths) == {"density_cost", "density_mae", "density_time"}
    assert all(p.stat().st_size > 3_000 for p in paths.values())


@pytest.mark.slow
def test_cli_umethods_processes(tmp_path):
    from hoid.studies.cli import main

    out = tmp_path / "um"
    rc = main(["umethods", "--quick", "--plants", "DI", "--noise-ratios", "0.5", "--realisations", "1",
               "--workers", "1", "--quiet", "--out", str(out)])
    assert rc == 0
    df = pd.read_parquet(out / "results.parquet")
    assert sorted(df["method"]) == ["U1_n", "U1_t", "U2_n", "U2_td"]
    assert (df["status"] == "ok").all()
    man = json.loads((out / "manifest.json").read_text())
    assert man["spec"]["name"] == "umethods" and len(man["fingerprint"]) == 16
    figs = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert figs == ["umethods_freq_error.png", "umethods_mae.png", "umethods_params_feedback.png",
                    "umethods_params_feedforward.png"]
    text = (out / "findings.md").read_text()
    assert "U1_n/U1_t" in text and "python -m hoid study umethods" in text
    # --report-only rebuilds from the task files; unknown methods are refused clearly
    assert main(["umethods", "--quick", "--report-only", "--out", str(out), "--plants", "DI",
                 "--noise-ratios", "0.5", "--realisations", "1"]) == 0
    assert main(["umethods", "--methods", "NOPE", "--out", str(tmp_path / "x")]) == 2


def test_failed_simulation_gives_error_rows_and_retry(client, tmp_path):
    # 6 runs per realisation but bentinck2020 has 5 target realisations: the simulation
    # (a dependency of every fit) fails; the study still finishes with error rows
    spec = build_study("umethods", quick=True, plants=["DI"], noise_ratios=[0.0], n_targets=6)
    rep = run_study(spec, tmp_path, client=client, progress=False, warmup=False)
    assert rep.n_errors == len(spec.tasks()) == 4
    assert rep.results["message"].str.contains("n_targets=6").all()
    # errors are not "done": a resume retries them
    again = run_study(spec, tmp_path, client=client, progress=False, warmup=False)
    assert again.n_run == 4 and again.n_skipped == 0


# ----------------------------------------------------------------------------- protocol set-up
def test_protocol_defines_the_study_and_overrides_are_recorded():
    from hoid.protocol import load_protocol

    prot = load_protocol("bentinck2020")
    s = build_study("paper2", quick=True, protocol="bentinck2020", plants=["DI"], noise_ratios=[0.5])
    di = prot.condition("DI-td")
    assert (s.forcing, s.disturbance_scaling, s.protocol) == ("bentinck2020", "output_equivalent", "bentinck2020")
    assert s.protocol_hash == prot.content_hash and (s.fs, s.run_in) == (prot.timing.fs, prot.timing.run_in)
    (cell,) = s.cells
    assert dict(cell.params) == di.model_params and cell.T_lr == di.T_lr == 12.0
    assert cell.plant_gain == 5.0 and cell.preview_time == 2.0
    o = build_study("paper2", quick=True, protocol="bentinck2020", plants=["DI"], noise_ratios=[0.5],
                    forcing="vanderel2016", disturbance_scaling="plant_input", di_gain=1.5)
    assert (o.forcing, o.disturbance_scaling, o.cells[0].plant_gain) == ("vanderel2016", "plant_input", 1.5)
    d = o.to_dict()
    assert d["forcing"] == "vanderel2016" and d["disturbance_scaling"] == "plant_input"
    assert d["protocol"] == "bentinck2020" and o.fingerprint() != s.fingerprint()
    # every setting that moves a row is in the fingerprint, the verdict's included
    d0 = build_study("paper2", quick=True, protocol="none").to_dict()
    assert d0["disturbance_scaling"] == "plant_input" and d0["protocol"] == ""
    assert d0["verdict"] == {"fold_fits": "local", "fold_starts": 5, "min_vaf": 60.0,
                             "max_validation_drop": 10.0, "max_halfwidth_ratio": 1.0}
    assert build_study("paper2", quick=True, fold_fits="none").fingerprint() != \
        build_study("paper2", quick=True).fingerprint()
    with pytest.raises(ParameterError, match="disturbance_scaling"):
        build_study("paper2", disturbance_scaling="plant_output")
    with pytest.raises(HoidError, match="unknown protocol 'nope'"):
        build_study("paper2", protocol="nope")


@pytest.mark.slow
def test_forcing_and_scaling_reach_the_simulator():
    # Known answer: with output-equivalent scaling the disturbance entering the plant is
    # the forcing set's multisine divided by the plant response at each omega_d, so the
    # recorded f_d coefficients are those of the plant-input reading times 1/H_ce(j omega_d)
    # (to rounding of the DFT); the target harmonics are the chosen forcing set's.
    from hoid.forcing import load_forcing
    from hoid.studies.work import _plant, simulate_realisation

    kw = dict(quick=True, plants=["DI"], noise_ratios=[0.0], n_targets=1, forcing="vanderel2016")
    pi = build_study("paper2", disturbance_scaling="plant_input", **kw)
    oe = build_study("paper2", disturbance_scaling="output_equivalent", **kw)
    cell = pi.cells[0]
    a = simulate_realisation(pi, cell, 1, "td", 7)
    b = simulate_realisation(oe, cell, 1, "td", 7)
    H = _plant(cell).freqresp(a.omega_d)
    np.testing.assert_allclose(b.coef("f_d", "d"), a.coef("f_d", "d") / H, rtol=1e-9)
    assert b.meta["disturbance_scaling"] == "output_equivalent" and b.meta["forcing"] == "vanderel2016"
    fs = load_forcing("vanderel2016")
    np.testing.assert_array_equal(b.k["t"], fs.targets[0].harmonics)
    np.testing.assert_array_equal(b.k["d"], fs.disturbance.harmonics)


@pytest.mark.slow
def test_remnant_options_fix_or_share_the_gain():
    from hoid.studies.work import remnant_gain, simulate_realisation

    kw = dict(quick=True, plants=["SI"], noise_ratios=[0.5], n_targets=1)
    tuned = build_study("paper2", **kw)
    fixed = build_study("paper2", remnant="fixed_gain", **kw)
    shared = build_study("paper2", remnant="shared_gain", **kw)
    cell = tuned.cells[0]
    assert remnant_gain(tuned, cell, "t") is None
    g_t, g_td = remnant_gain(fixed, cell, "t"), remnant_gain(fixed, cell, "td")
    # the disturbance adds forcing power to u, so the same noise ratio needs a larger K_r
    assert 0 < g_t < g_td
    assert remnant_gain(shared, cell, "td") == remnant_gain(shared, cell, "t") == g_t
    d = simulate_realisation(fixed, cell, 1, "td", 11)
    assert d.meta["remnant_gain"] == g_td
    assert fixed.to_dict()["remnant"] == "fixed_gain" and tuned.to_dict()["remnant"] == "noise_ratio"


def test_forcing_study_specs_and_side_by_side_table(tmp_path):
    from hoid.studies.forcing import KEY_METHODS, forcing_specs, side_by_side, write_side_by_side

    specs = forcing_specs(quick=True, plants=["DI"])
    assert set(specs) == {(f, s) for f in ("bentinck2020", "vanderel2016")
                          for s in ("plant_input", "output_equivalent")}
    for (f, s), spec in specs.items():
        assert (spec.forcing, spec.disturbance_scaling) == (f, s)
        assert tuple(v.label for v in spec.variants) == KEY_METHODS
    assert len({spec.fingerprint() for spec in specs.values()}) == 4
    rows = lambda m: pd.DataFrame({"status": "ok", "method_name": "U2_td", "plant": "DI",  # noqa: E731
                                   "noise_ratio": 0.5, "method": "U2_td", "mae": m})
    tab = side_by_side({("a", "x"): rows([1.0, 2.0, 9.0]), ("b", "y"): rows([4.0, 6.0])})
    assert tab.loc[("DI", 0.5, "U2_td"), "a / x"] == 2.0 and tab.loc[("DI", 0.5, "U2_td"), "b / y"] == 5.0
    text = write_side_by_side(tab, tmp_path, command="python -m hoid study forcing").read_text()
    assert "| DI | 0.5 | U2_td | 2 | 5 |" in text


def test_an_explicit_di_gain_overrides_the_protocol_even_at_5(tmp_path):
    # "not given" is None, not the default value: --di-gain 5 must beat a protocol's 1.5
    from hoid.protocol import protocol_path
    from hoid.studies.cli import build_parser

    text = protocol_path("bentinck2020").read_text(encoding="utf-8")
    assert text.count('{ type = "DI", gain = 5.0 }') == 2
    path = tmp_path / "di15.toml"
    path.write_text(text.replace('{ type = "DI", gain = 5.0 }', '{ type = "DI", gain = 1.5 }'), encoding="utf-8")
    kw = dict(quick=True, protocol=str(path), plants=["DI"], noise_ratios=[0.5])
    assert build_study("paper2", **kw).cells[0].plant_gain == 1.5
    for typed, gain in ((["--di-gain", "5"], 5.0), (["--di-gain", "5.0"], 5.0), ([], 1.5)):
        args = build_parser().parse_args(["paper2", *typed])
        assert build_study("paper2", di_gain=args.di_gain, **kw).cells[0].plant_gain == gain, typed
    # without a protocol the default is the thesis' simulation gain, 5/s^2
    assert build_study("paper2", quick=True, plants=["DI"], noise_ratios=[0.5]).cells[0].plant_gain == 5.0
