"""Measure the coverage of each method's 95 % intervals on the studies' simulated data.

Every (cell, realisation) is one file under OUT/rows/ (resumable: finished files are
skipped), so several processes can share the work by realisation ranges, e.g. on a
2-core machine::

    python scripts/interval_coverage.py run --out cov --realisations 1-20 &
    python scripts/interval_coverage.py run --out cov --realisations 21-40 &
    python scripts/interval_coverage.py table cov          # Markdown table + cov/coverage.csv

Defaults: paper2 cells of the ``bentinck2020`` protocol (the experiment's forcing and
output-equivalent disturbance), SI and DI, NR 0.25, 0.5 and 0.75, every Nelder–Mead
method, realisations 1-40, the methods' own 100 starts (``--starts`` reduces them) and
the fold fits of :mod:`hoid.identify.resampling` and the bootstrap refits of
:mod:`hoid.identify.bootstrap`.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path


def _range(text: str) -> list[int]:
    a, _, b = text.partition("-")
    return list(range(int(a), int(b or a) + 1))


def _spec(args):
    from hoid.studies.spec import build_study

    nm = {"starts": args.starts} if args.starts else {}
    return build_study("paper2", plants=args.plants.split(","),
                       noise_ratios=[float(v) for v in args.noise_ratios.split(",")],
                       methods=args.methods.split(","), nm_options=nm,
                       realisations=max(_range(args.realisations)), protocol=args.protocol or None,
                       interpolation=args.interpolation, normalise=not args.raw_interpolation,
                       u_weights=args.u_weights)


def run(args) -> int:
    from hoid.identify.calibration import measure_realisation

    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    spec = _spec(args)
    out = Path(args.out)
    (out / "rows").mkdir(parents=True, exist_ok=True)
    (out / "settings.json").write_text(json.dumps({**vars(args), "command": " ".join(sys.argv),
                                                   "machine": platform.platform(),
                                                   "cpus": os.cpu_count()}, indent=1, default=str))
    methods = args.methods.split(",")
    for r in _range(args.realisations):
        for cell in spec.cells:
            path = out / "rows" / f"{cell.id}_r{r:03d}.json"
            if path.exists():
                continue
            t0 = time.perf_counter()
            rows = measure_realisation(spec, cell, r, methods, fold_starts=args.fold_starts,
                                       replicates=args.replicates)
            tmp = path.with_suffix(".tmp")
            tmp.write_text(json.dumps(rows))
            os.replace(tmp, path)
            print(f"{cell.id} r{r:03d}: {time.perf_counter() - t0:.1f} s", flush=True)
    return 0


def table(args) -> int:
    import pandas as pd

    from hoid.identify.calibration import summarise

    out = Path(args.out)
    rows = [row for p in sorted((out / "rows").glob("*.json")) for row in json.loads(p.read_text())]
    df = pd.DataFrame(rows)
    df.to_parquet(out / "rows.parquet", index=False)
    s = summarise(df)
    s.to_csv(out / "coverage.csv", index=False)
    by_plant = pd.concat([summarise(g).assign(plant=p) for p, g in df.groupby("plant")])
    by_plant.to_csv(out / "coverage_by_plant.csv", index=False)
    print(f"{df[['cell', 'realisation']].drop_duplicates().shape[0]} realisations, "
          f"cells {', '.join(sorted(df['cell'].unique()))}")
    print("| method | estimator | intervals | covering | coverage | 95 % CI |")
    print("|---|---|---:|---:|---:|---|")
    for _, r in s.iterrows():
        print(f"| {r.method} | {r.estimator} | {r.intervals} | {r.covering} | {100 * r.coverage:.1f} % | "
              f"{100 * r.ci_low:.1f}–{100 * r.ci_high:.1f} % |")
    # one row per fit: the held-out validation and the fit VAF behind the verdict thresholds
    fits = df.drop_duplicates(["cell", "realisation", "method"])
    drop = fits["reference_vaf"] - fits["validation_vaf"]
    print("\n| method | fits | validation drop median | 99th percentile | share > 10 points | share VAF < 60 % |")
    print("|---|---:|---:|---:|---:|---:|")
    for m, g in fits.assign(drop=drop).groupby("method", sort=False):
        print(f"| {m} | {len(g)} | {g['drop'].median():.2f} | {g['drop'].quantile(0.99):.2f} | "
              f"{100 * (g['drop'] > 10).mean():.1f} % | {100 * (g['vaf'] < 60).mean():.1f} % |")
    by_plant.to_csv(out / "coverage_by_plant.csv", index=False)
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="fit realisations and write their rows")
    r.add_argument("--out", required=True)
    r.add_argument("--plants", default="SI,DI")
    r.add_argument("--noise-ratios", default="0.25,0.5,0.75")
    r.add_argument("--methods", default="CLDF_t,CLDF_td,OLDF,U1_t,U2_td,U1_n,U2_n")
    r.add_argument("--realisations", default="1-40", help="range, e.g. 1-20")
    r.add_argument("--starts", type=int, default=0, help="NM starts (default: the methods' own)")
    r.add_argument("--fold-starts", type=int, default=None, help="starts of a fold fit")
    r.add_argument("--replicates", type=int, default=None,
                   help="bootstrap replicates per fit (default: hoid.identify.bootstrap.REPLICATES; 0: none)")
    r.add_argument("--interpolation", default="linear", choices=["linear", "polar"],
                   help="OLDF's interpolation of the other forcing set's coefficients")
    r.add_argument("--raw-interpolation", action="store_true",
                   help="OLDF on the raw coefficients (preliminary report Eqs. 2.1-2.4) instead of "
                        "the forcing-normalised ones")
    r.add_argument("--u-weights", default="uniform", choices=["uniform", "sml"],  # hoid.identify.rows.U_WEIGHTS
                   help="the U methods' row weights: Paper II Eq. 8 as printed, or each residual "
                        "divided by its run-to-run standard deviation (sample ML)")
    r.add_argument("--protocol", default="bentinck2020", help="protocol of the cells ('' = reference tables)")
    r.add_argument("--workers", type=int, default=1, help="processes (this script runs one; start "
                   "several with disjoint --realisations)")
    t = sub.add_parser("table", help="summarise OUT/rows into the coverage table")
    t.add_argument("out")
    args = p.parse_args(argv)
    return run(args) if args.cmd == "run" else table(args)


if __name__ == "__main__":
    sys.exit(main())
