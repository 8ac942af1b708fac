"""``python -m hoid bench nm``: the fast multi-start optimiser against the scipy loop.

Measures, side by side in one process, on the same data with the same starts:

* ``reference`` — the plain loop of ``scipy.optimize.minimize(method="Nelder-Mead")``
  over the starts, cost evaluated with the foundation's numpy model;
* ``fast`` — the default of :func:`hoid.nm.methods.identify` (compiled per-start
  Nelder–Mead fused with the compiled cost).

Data: Paper II-like forcing (:mod:`hoid.nm.scenarios`), reference parameters of Paper II
Table II, DI plant 5/s² (or SI 1.5/s).  The cost comparison uses noiseless data
(exact frequency-domain simulation): the best costs must agree to 1e-8 (absolute, the
costs are normalised by the data energy so this is relative to it).  With
``--realisations R`` the script also simulates R noisy realisations (5 runs of 120 s
each, time domain, remnant at ``--noise-ratio``) and reports, for both
implementations, how often the best start reaches the global optimum (the lowest cost
either found, to 1e-6 relative) and the mean fraction of starts that reach it.

Output: a text summary, or with ``--json`` one JSON object whose top-level keys
describe the first method (``method, plant, starts, reference_s, fast_s, speedup,
reference_best_cost, fast_best_cost``) and whose ``"methods"`` list holds all.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

import numpy as np
from hoid.exitcodes import epilog

__all__ = ["main", "run_bench"]


def _machine() -> dict:
    import numba
    import scipy

    try:
        load = os.getloadavg()
    except OSError:  # pragma: no cover - not on Linux
        load = (float("nan"),) * 3
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:  # pragma: no cover
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "numpy": np.__version__, "scipy": scipy.__version__, "numba": numba.__version__,
            "loadavg_at_start": list(load)}


def _data(plant_kind: str, noise_ratio: float = 0.0, seed: int = 0):
    from hoid.nm.scenarios import noiseless_data, noisy_data, reference_case

    theta = reference_case(plant_kind)[2]
    if noise_ratio <= 0:
        return noiseless_data(plant_kind), theta
    return noisy_data(plant_kind, noise_ratio, seed=seed), theta


def run_bench(methods=("U2_td",), plant: str = "DI", starts: int = 100, seed: int = 0,
              repeats: int = 3, realisations: int = 0, noise_ratio: float = 0.5,
              threads: int = 1, progress=None) -> dict:
    """Run the benchmark and return the JSON-able result (see module docstring)."""
    from hoid.nm.methods import identify

    say = progress or (lambda *_: None)
    out = {"machine": _machine(), "plant": plant, "starts": starts, "seed": seed,
           "repeats_fast": repeats, "methods": []}
    # warm the compiled kernels (numba cache load or compile) outside the timings
    warm, _ = _data(plant)
    identify("U1_t", warm, starts=2, seed=0)
    for m in methods:
        data, theta = _data(plant, 0.0) if not m.endswith("_n") else _data(plant, 0.25, seed=12345)
        say(f"{m}: reference ...")
        t = time.perf_counter()
        ref = identify(m, data, starts=starts, seed=seed, implementation="reference")
        t_ref = time.perf_counter() - t
        t_fast = []
        for _ in range(max(1, repeats)):
            t = time.perf_counter()
            fast = identify(m, data, starts=starts, seed=seed)
            t_fast.append(time.perf_counter() - t)
        tf = statistics.median(t_fast)
        entry = {"method": m, "plant": plant, "starts": starts,
                 "data": "noiseless" if not m.endswith("_n") else "noisy NR 0.25 (remnant frequencies need noise)",
                 "n_rows": ref.extra["n_rows"], "reference_s": t_ref, "fast_s": tf,
                 "fast_s_all": t_fast, "speedup": t_ref / tf,
                 "reference_best_cost": ref.cost, "fast_best_cost": fast.cost,
                 "abs_cost_difference": abs(ref.cost - fast.cost),
                 "reference_nfev": ref.nfev, "fast_nfev": fast.nfev,
                 "max_param_rel_difference": float(np.max(np.abs(
                     fast.vector(list(ref.params)) / ref.vector(list(ref.params)) - 1)))}
        if threads > 1 and m == methods[0]:
            identify(m, data, starts=2, seed=seed, threads=threads)  # compile the threaded build
            t_thr = []
            for _ in range(max(1, repeats)):
                t = time.perf_counter()
                thr = identify(m, data, starts=starts, seed=seed, threads=threads)
                t_thr.append(time.perf_counter() - t)
            entry["fast_threads"] = threads
            entry["fast_threads_s"] = statistics.median(t_thr)
            entry["fast_threads_same_result"] = bool(thr.params == fast.params and thr.cost == fast.cost)
        say(f"{m}: reference {t_ref:.2f} s, fast {tf:.3f} s, x{t_ref / tf:.1f}")
        out["methods"].append(entry)
    if realisations > 0:
        m = methods[0]
        hits = {"reference": 0, "fast": 0}
        frac = {"reference": [], "fast": []}
        times = {"reference": [], "fast": []}
        for r in range(realisations):
            data, _ = _data(plant, noise_ratio, seed=1000 + r)
            res = {}
            for impl in ("reference", "fast"):
                t = time.perf_counter()
                res[impl] = identify(m, data, starts=starts, seed=seed, implementation=impl)
                times[impl].append(time.perf_counter() - t)
            best = min(v.cost for v in res.values())
            for impl, v in res.items():
                tol = 1e-6 * best + 1e-15
                hits[impl] += int(v.cost <= best + tol)
                # fraction of starts that reach the global optimum (before polishing, so
                # use a looser 1e-3 relative band)
                frac[impl].append(float(np.mean(np.asarray(v.extra["f_starts"]) <= best * (1 + 1e-3) + 1e-15)))
            say(f"realisation {r + 1}/{realisations}: best {best:.6e}")
        out["realisations"] = {
            "method": m, "n": realisations, "noise_ratio": noise_ratio,
            "global_optimum_rate": {k: v / realisations for k, v in hits.items()},
            "mean_fraction_of_starts_at_optimum": {k: float(np.mean(v)) for k, v in frac.items()},
            "median_s": {k: statistics.median(v) for k, v in times.items()}}
    first = out["methods"][0]
    for k in ("method", "starts", "reference_s", "fast_s", "speedup", "reference_best_cost",
              "fast_best_cost"):
        out[k] = first[k]
    return out


def main(argv: list[str] | None = None) -> int:
    from hoid.errors import cli_main

    return cli_main("hoid bench nm", lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    from hoid.errors import ArgumentParser, check_option
    from hoid.identify.rows import METHODS

    p = ArgumentParser(prog="python -m hoid bench nm", description=__doc__.split("\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog=epilog("python -m hoid bench nm --methods all",
                                     "python -m hoid bench nm --realisations 40 --json"))
    p.add_argument("--methods", default="U2_td", help="comma-separated NM methods or 'all' (default U2_td)")
    p.add_argument("--plant", choices=("SI", "DI"), default="DI", help="plant (default: %(default)s)")
    p.add_argument("--starts", type=int, default=100, help="random Nelder-Mead starts (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the starts (default: %(default)s)")
    p.add_argument("--repeats", type=int, default=3, help="fast runs per method (median reported)")
    p.add_argument("--realisations", type=int, default=0,
                   help="noisy realisations for the global-optimum rate (thesis: 40)")
    p.add_argument("--noise-ratio", type=float, default=0.5,
                   help="noise ratio of the noisy realisations (default: %(default)s)")
    p.add_argument("--threads", type=int, default=1,
                   help="also time the compiled optimiser on this many threads (first method)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    a = p.parse_args(argv)
    methods = tuple(METHODS) if a.methods == "all" else tuple(s.strip() for s in a.methods.split(","))
    for m in methods:
        check_option("--methods", m, METHODS)
    res = run_bench(methods, a.plant, a.starts, a.seed, a.repeats, a.realisations, a.noise_ratio,
                    a.threads, progress=None if a.json else (lambda s: print(s, flush=True)))
    if a.json:
        print(json.dumps(res))
        return 0
    mc = res["machine"]
    print(f"\nmachine: {mc['cpu']} ({mc['cores']} cores), numpy {mc['numpy']}, scipy {mc['scipy']}, "
          f"numba {mc['numba']}, load {mc['loadavg_at_start'][0]:.2f}")
    print(f"{'method':8s} {'rows':>5s} {'reference s':>12s} {'fast s':>8s} {'speedup':>8s} "
          f"{'ref cost':>12s} {'fast cost':>12s}")
    for e in res["methods"]:
        print(f"{e['method']:8s} {e['n_rows']:5d} {e['reference_s']:12.2f} {e['fast_s']:8.3f} "
              f"{e['speedup']:8.1f} {e['reference_best_cost']:12.4e} {e['fast_best_cost']:12.4e}")
    first = res["methods"][0]
    if "fast_threads_s" in first:
        print(f"{first['method']} fast on {first['fast_threads']} threads: {first['fast_threads_s']:.3f} s "
              f"(same result: {first['fast_threads_same_result']})")
    if "realisations" in res:
        r = res["realisations"]
        print(f"\n{r['method']}, {r['n']} realisations, NR {r['noise_ratio']}: global-optimum rate "
              f"reference {r['global_optimum_rate']['reference']:.3f}, fast {r['global_optimum_rate']['fast']:.3f}; "
              f"fraction of starts at optimum reference "
              f"{r['mean_fraction_of_starts_at_optimum']['reference']:.3f}, "
              f"fast {r['mean_fraction_of_starts_at_optimum']['fast']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
