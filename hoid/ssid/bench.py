"""``python -m hoid bench ssid [--plant SI|DI] [--density D] [--vs-baseline] [--json]`` — SSID speed.

``--vs-baseline [--repeats N] [--serial]`` times the default (bound-first) pool search
against the baseline search of :mod:`hoid.ssid.search` in the same run, pair by pair.

Data: the Paper II Table II operator (``hoid.reference``), the shipped ``bentinck2020``
target (N_f = 10), exact closed-loop data times ``1 + noise·(complex Gaussian)``
(seeded; default 0.2).  The search time depends on the data through the lower-bound
pruning, so the worst case without pruning is measured too (on a sub-pool).

Measured in one run, same machine: the pool search (default the full Paper II pool),
its split into stability filtering and cost evaluation, an argmin check against the
plain float64 reference on a sub-pool, and a plain numpy implementation of Eqs. 10–18
(:func:`hoid.ssid.reference.entry_costs`) on a sample of stable entries for the ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import numba as nb
import numpy as np
from hoid.exitcodes import epilog

__all__ = ["main", "run_bench"]

THESIS_RATE = 7.23e3      # Paper I Table V: entries per core-second (MATLAB, DI d_CP = 12)


def _data(plant_kind: str, noise: float, seed: int, plant_gain: float | None):
    from hoid.forcing import load_forcing
    from hoid.models.operator import PreviewModel
    from hoid.models.plants import double_integrator, single_integrator
    from hoid.reference import condition
    from hoid.simulate import simulate_frequency

    cond = condition("paper2_table2", plant_kind)
    plant = cond.plant
    if plant_gain is not None:
        plant = (double_integrator if plant_kind == "DI" else single_integrator)(plant_gain)
    model = PreviewModel(plant_kind, "preview")
    data = simulate_frequency(plant, model, model.vector(dict(cond.params)),
                              load_forcing("bentinck2020").targets[0], preview_time=2.0)
    rng = np.random.default_rng(seed)
    H = data.H_cl_t * (1 + noise * (rng.standard_normal(data.H_cl_t.size)
                                    + 1j * rng.standard_normal(data.H_cl_t.size)) / np.sqrt(2))
    return data.omega_t, H, plant, dict(cond.params)


def vs_baseline(plant_kind: str = "DI", density: int | None = None, *, noise: float = 0.2,
                seed: int = 1, repeats: int = 3, parallel: bool = True) -> dict:
    """The pool search against the baseline search of the same pool and data, pair by pair.

    Each repeat times the default (bound-first) search and then the baseline search
    (:data:`hoid.ssid.search.ALGORITHMS`); medians and the median of the per-pair
    ratios are reported, with CPU seconds beside wall seconds (the wall clock of a
    shared machine is noisy; one thread's CPU time less so).  Both must return the same
    argmin (checked).
    """
    from hoid.ssid.pool import CandidatePool
    from hoid.ssid.search import search_pool

    omega, H, plant, _ = _data(plant_kind, noise, seed, None)
    pool = (CandidatePool.from_density(plant_kind, density) if density
            else CandidatePool.from_steps(plant_kind))
    small = CandidatePool.from_density(plant_kind, 1)
    for alg in ("bound-first", "baseline"):
        search_pool(omega, H, plant, small, progress=False, algorithm=alg, parallel=parallel)
    rows = []
    for _ in range(int(repeats)):
        pair = {}
        for alg in ("bound-first", "baseline"):
            c0, w0 = time.process_time(), time.perf_counter()
            r = search_pool(omega, H, plant, pool, progress=False, algorithm=alg, parallel=parallel)
            pair[alg] = {"wall_s": time.perf_counter() - w0, "cpu_s": time.process_time() - c0,
                         "argmin": (r["best"]["entry"], r["best"]["psi_index"]),
                         "tested_entries": r["tested_entries"]}
        rows.append(pair)
    med = lambda key, alg: float(np.median([p[alg][key] for p in rows]))  # noqa: E731
    ratio = lambda key: float(np.median([p["baseline"][key] / p["bound-first"][key] for p in rows]))  # noqa: E731
    return {"plant": plant_kind, "entries": pool.n_entries, "repeats": int(repeats),
            "threads": nb.get_num_threads() if parallel else 1,
            "wall_s": med("wall_s", "bound-first"), "cpu_s": med("cpu_s", "bound-first"),
            "baseline_wall_s": med("wall_s", "baseline"), "baseline_cpu_s": med("cpu_s", "baseline"),
            "speedup_wall": ratio("wall_s"), "speedup_cpu": ratio("cpu_s"),
            "same_argmin": all(p["bound-first"]["argmin"] == p["baseline"]["argmin"] for p in rows),
            "load_average_1min": os.getloadavg()[0], "pairs": rows,
            "machine": {"platform": platform.platform(), "processor": platform.processor(),
                        "cpu_count": os.cpu_count(), "numpy": np.__version__, "numba": nb.__version__}}


def run_bench(plant_kind: str = "DI", density: int | None = None, *, noise: float = 0.2,
              seed: int = 1, dtype: str = "float64", plant_gain: float | None = None,
              check_density: int = 2, numpy_entries: int = 20000,
              noprune_thin: int = 6, progress: bool | None = None) -> dict:
    from hoid.ssid.pool import CandidatePool
    from hoid.ssid.reference import entry_costs, reference_search
    from hoid.ssid.search import search_pool

    omega, H, plant, truth = _data(plant_kind, noise, seed, plant_gain)
    pool = (CandidatePool.from_density(plant_kind, density) if density
            else CandidatePool.from_steps(plant_kind))
    cores = nb.get_num_threads()
    # warm-up: compile / load the kernels outside the timings
    search_pool(omega, H, plant, CandidatePool.from_density(plant_kind, 1), dtype=dtype,
                progress=False)
    search_pool(omega, H, plant, CandidatePool.from_density(plant_kind, 1), dtype=dtype,
                progress=False, prune=False)

    cpu0 = time.process_time()
    res = search_pool(omega, H, plant, pool, dtype=dtype, progress=progress)
    cpu_s = time.process_time() - cpu0       # all threads; wall/cpu shows contention

    # exactness on a sub-pool: fast search vs brute-force float64 reference
    sub = CandidatePool.from_density(plant_kind, check_density)
    fast = search_pool(omega, H, plant, sub, dtype=dtype, progress=False)
    ref = reference_search(omega, H, plant, sub)
    match = (fast["best"]["entry"], fast["best"]["psi_index"]) == (ref["entry"], ref["psi_index"])

    # worst case (no pruning): the same pool with K_e (and T_Le) thinned by `noprune_thin`,
    # so the per-entry work (all T_lf and τ_f values) is the full pool's
    thin = {"K_e": slice(None, None, noprune_thin)}
    if plant_kind == "DI":
        thin["T_Le"] = slice(None, None, noprune_thin)
    npool = pool.subset(**thin)
    t0 = time.perf_counter()
    nop = search_pool(omega, H, plant, npool, dtype=dtype, progress=False, prune=False)
    t_nop = time.perf_counter() - t0

    # plain numpy implementation of Eqs. 10–18 on a sample of stable entries
    rng = np.random.default_rng(0)
    names = sub.names
    sample = {n: rng.choice(pool.grids[n], numpy_entries) for n in names}
    from hoid.ssid.stability import closed_loop_stable

    st = closed_loop_stable(plant, plant_kind, {k: v for k, v in sample.items() if k != "T_lf"})
    sample = {k: v[st] for k, v in sample.items()}
    t0 = time.perf_counter()
    entry_costs(omega, H, plant, plant_kind, "preview", sample, pool.psi, blas=True)
    t_np = time.perf_counter() - t0
    np_rate = st.sum() / t_np          # numpy runs on one core here (no BLAS-heavy step)

    wall = res["wall_s"]
    rate = pool.n_entries / (wall * cores)
    return {
        "plant": plant_kind, "plant_num": list(plant.num), "plant_den": list(plant.den),
        "noise": noise, "seed": seed, "dtype": dtype,
        "pool": pool.describe(), "entries": pool.n_entries,
        "stable_entries": res["stable_entries"],
        "stable_fraction": res["stable_entries"] / pool.n_entries,
        "pruned_feedback_entries": res["pruned_feedback_entries"],
        "wall_s": wall, "stability_s": res["stability_s"], "cost_s": res["cost_s"],
        "refine_s": res["refine_s"], "cores": cores, "cpu_s": cpu_s,
        "load_average_1min": os.getloadavg()[0],
        "entries_per_core_s": rate,
        "stable_entries_per_core_s": res["stable_entries"] / (wall * cores),
        "thesis_entries_per_core_s": THESIS_RATE, "speedup_vs_thesis": rate / THESIS_RATE,
        "argmin_matches_reference": bool(match),
        "reference_pool_entries": sub.n_entries, "reference_cost": ref["cost"],
        "fast_cost": fast["best"]["cost"],
        "noprune_pool_entries": npool.n_entries, "noprune_wall_s": t_nop,
        "noprune_entries_per_core_s": npool.n_entries / (t_nop * cores),
        "noprune_stable_entries_per_core_s": nop["stable_entries"] / (t_nop * cores),
        "noprune_full_pool_estimate_s": pool.n_entries / (npool.n_entries / t_nop),
        "numpy_stable_entries_per_s": float(np_rate),
        "speedup_vs_numpy_per_core": float(nop["stable_entries"] / (t_nop * cores) / np_rate),
        "best": {k: v for k, v in res["best"].items()}, "truth": truth,
        "machine": {"platform": platform.platform(), "processor": platform.processor(),
                    "cpu_count": os.cpu_count(), "numba_threads": cores,
                    "numpy": np.__version__, "numba": nb.__version__},
    }


def main(argv: list[str] | None = None) -> int:
    from hoid.errors import cli_main

    return cli_main("hoid bench ssid", lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    from hoid.errors import ArgumentParser

    ap = ArgumentParser(prog="python -m hoid bench ssid",
                        description="SSID pool-search benchmark (default: full Paper II pool)",
                        formatter_class=argparse.RawDescriptionHelpFormatter,
                        epilog=epilog("python -m hoid bench ssid --plant DI",
                                      "python -m hoid bench ssid --vs-baseline --serial --repeats 3 --json"))
    ap.add_argument("--plant", choices=("SI", "DI"), default="DI", help="plant (default: %(default)s)")
    ap.add_argument("--density", type=int, help="Paper I d_CP (default: the full pool = 12)")
    ap.add_argument("--noise", type=float, default=0.2, help="relative complex noise on H")
    ap.add_argument("--seed", type=int, default=1, help="seed of the data noise (default: %(default)s)")
    ap.add_argument("--dtype", choices=("float64", "float32"), default="float64",
                    help="precision of the screened cost (the argmin is re-checked in float64)")
    ap.add_argument("--plant-gain", type=float, help="override the plant gain K (DI: 1.5 or 5)")
    ap.add_argument("--check-density", type=int, default=2,
                    help="density of the sub-pool checked against the brute-force reference")
    ap.add_argument("--vs-baseline", action="store_true",
                    help="time the search against the baseline search in the same run (pairs)")
    ap.add_argument("--repeats", type=int, default=3, help="pairs for --vs-baseline (default 3)")
    ap.add_argument("--serial", action="store_true", help="one thread (numba parallelism off)")
    ap.add_argument("--json", action="store_true", help="print JSON instead of text")
    a = ap.parse_args(argv)
    if a.vs_baseline:
        out = vs_baseline(a.plant, a.density, noise=a.noise, seed=a.seed, repeats=a.repeats,
                          parallel=not a.serial)
        if a.json:
            print(json.dumps(out, default=float))
        else:
            print(f"SSID pool search {a.plant}, {out['entries']:,} entries, {out['threads']} thread(s), "
                  f"{out['repeats']} pairs: {out['wall_s']:.2f} s wall / {out['cpu_s']:.2f} s CPU; "
                  f"baseline {out['baseline_wall_s']:.2f} s / {out['baseline_cpu_s']:.2f} s; "
                  f"ratio x{out['speedup_wall']:.2f} wall, x{out['speedup_cpu']:.2f} CPU; "
                  f"same argmin: {out['same_argmin']}")
        return 0 if out["same_argmin"] else 1
    out = run_bench(a.plant, a.density, noise=a.noise, seed=a.seed, dtype=a.dtype,
                    plant_gain=a.plant_gain, check_density=a.check_density)
    if a.json:
        print(json.dumps(out, default=float))
        return 0
    print(f"SSID bench {a.plant} ({out['plant_num']}/{out['plant_den']}), {out['entries']:,} entries "
          f"({out['stable_fraction']:.0%} stable), {out['cores']} cores")
    print(f"  wall {out['wall_s']:.2f} s = stability {out['stability_s']:.2f} s + cost "
          f"{out['cost_s']:.2f} s; {out['entries_per_core_s']:.3g} entries/core/s "
          f"({out['speedup_vs_thesis']:.0f}x the thesis' {THESIS_RATE:.3g})")
    print(f"  process CPU {out['cpu_s']:.2f} s (load average {out['load_average_1min']:.1f})")
    print(f"  no pruning: {out['noprune_entries_per_core_s']:.3g} entries/core/s (whole pool "
          f"≈ {out['noprune_full_pool_estimate_s']:.0f} s); plain numpy "
          f"{out['numpy_stable_entries_per_s']:.3g} stable entries/s "
          f"(x{out['speedup_vs_numpy_per_core']:.2g} per core)")
    print(f"  argmin matches the float64 reference on {out['reference_pool_entries']:,} entries: "
          f"{out['argmin_matches_reference']}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
