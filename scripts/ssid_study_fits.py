"""Time SSID fits on the paper2 study's own data: one process, one thread, as a study worker.

    python scripts/ssid_study_fits.py                                  # DI, NR 0.5, realisation 1
    python scripts/ssid_study_fits.py --algorithm group-bound          # the previous search
    python scripts/ssid_study_fits.py --noise-ratios 0.25,0.5,0.75 --realisations 1-2

For each (noise ratio, realisation) the target-only realisation of the paper2 cell is
simulated with the study's own seed (the data the study's SSID task fits: default
protocol, 5 runs averaged), then SSID is fitted with the study's options (the full
Paper II Table III pool, numba's own parallelism off) and ``--algorithm``
(:data:`hoid.ssid.search.ALGORITHMS`).  One JSON line per fit: the fit's wall and CPU
seconds (simulation and start-up excluded), argmin, cost and the search's counters.
Several fits in one process share what a study worker shares (compiled kernels, the
stability results of the pool).
"""

from __future__ import annotations

import argparse
import json
import sys
import time


def _range(text: str) -> list[int]:
    a, _, b = text.partition("-")
    return list(range(int(a), int(b or a) + 1))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algorithm", default="bound-first", help="pool search (default bound-first)")
    ap.add_argument("--plant", default="DI", choices=("SI", "DI"))
    ap.add_argument("--noise-ratios", default="0.5", help="comma-separated (default 0.5)")
    ap.add_argument("--realisations", default="1", help="range, e.g. 1-3 (default 1)")
    a = ap.parse_args(argv)

    import numba

    from hoid.identify.registry import get_method
    from hoid.studies.spec import build_study, derive_seed
    from hoid.studies.work import simulate_realisation

    numba.set_num_threads(1)
    ratios = [float(v) for v in a.noise_ratios.split(",")]
    spec = build_study("paper2", plants=[a.plant], noise_ratios=ratios, methods=["SSID"])
    opts = dict(next(v.options for v in spec.variants if v.method == "SSID"), algorithm=a.algorithm)
    ssid = get_method("SSID")
    for cell in spec.cells:
        if cell.noise_ratio not in ratios:
            continue
        for r in _range(a.realisations):
            data = simulate_realisation(spec, cell, r, "t", derive_seed(spec.seed, cell.id, r, "data:t"))
            c0, w0 = time.process_time(), time.perf_counter()
            res = ssid(data, **opts)
            x = res.extra
            print(json.dumps({
                "cell": cell.id, "realisation": r, "algorithm": a.algorithm,
                "fit_wall_s": round(time.perf_counter() - w0, 3),
                "fit_cpu_s": round(time.process_time() - c0, 3),
                "entry": x["entry"], "psi_index": x["psi_index"], "cost": res.cost,
                "tested_entries": x["tested_entries"], "stable_entries": x["stable_entries"],
                "seed_threshold": x["seed_threshold"]}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
