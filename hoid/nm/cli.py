"""``python -m hoid identify DATA --methods NAMES|all [--starts N] [--seed S] [--json]``.

Identifies the preview-model parameters from a frequency-data file (Parquet, written by
:meth:`hoid.frequency.data.FrequencyData.to_parquet`, e.g. by ``analysis``) with one or more
registered methods.  ``all`` means every Nelder–Mead method that suits the data (the
``*_td`` and ``*_n`` two-forcing methods are skipped for single-forcing data; naming one
explicitly gives an error instead).  Other registered families (e.g. SSID) may be named
explicitly; they get only the data.
"""

from __future__ import annotations

import argparse
import json
import sys

from hoid.errors import ArgumentParser, HoidError, cli_main
from hoid.exitcodes import epilog

__all__ = ["main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="python -m hoid identify",
                       description="identify operator parameters from a frequency-data file",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog=epilog("python -m hoid identify fd.parquet --methods U2_td,OLDF",
                                     "python -m hoid identify fd.parquet --starts 200 --polish --json"))
    p.add_argument("data", help="frequency-data Parquet file")
    p.add_argument("--methods", default="all",
                   help="comma-separated method names (exact, e.g. U2_td,OLDF) or 'all' (default)")
    p.add_argument("--starts", type=int, default=100, help="random Nelder-Mead starts (default 100)")
    p.add_argument("--seed", type=int, default=0, help="seed of the starts (default 0)")
    p.add_argument("--implementation", choices=("fast", "reference"), default="fast",
                   help="fast (compiled/batched) or the plain scipy loop")
    p.add_argument("--weights", choices=("uniform", "inverse_omega", "sml"), default="uniform",
                   help="cost weights per frequency: 1 (the thesis), 1/omega, or sml (U methods: each "
                        "residual divided by its run-to-run standard deviation, the other methods "
                        "uniform; default uniform)")
    p.add_argument("--omega-max", type=float, default=None,
                   help="highest remnant frequency of U1_n/U2_n and the VAF, rad/s "
                        "(default: highest forcing frequency)")
    p.add_argument("--interpolation", choices=("linear", "polar"), default="linear",
                   help="OLDF coefficient interpolation (default linear)")
    pol = p.add_mutually_exclusive_group()
    pol.add_argument("--polish", dest="polish", action="store_true", default=False,
                     help="polish the best start with tight tolerances (not in the thesis)")
    pol.add_argument("--no-polish", dest="polish", action="store_false",
                     help="multi-start Nelder-Mead as the thesis ran it (the default)")
    p.add_argument("--threads", type=int, default=1, help="threads of the compiled optimiser")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    return p


def _format(res) -> str:
    head = (f"{res.method}: cost {res.cost:.4e}  VAF {res.vaf:.1f} %  nfev {res.nfev}  "
            f"{res.wall_time:.2f} s  {'converged' if res.converged else 'NOT converged'}")
    lines = [head, f"  data: {res.data_used}"]
    for n, v in res.params.items():
        se = res.stderr.get(n)
        sd = f" ± {se:.4f}" if se is not None else ""
        lines.append(f"  {n:10s} {v:10.4f}{sd} {res.units.get(n, '')}")
    if res.at_bound:
        lines.append(f"  at a bound: {', '.join(res.at_bound)}")
    lines.append(f"  {res.message}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return cli_main("hoid identify", lambda: _identify(args))


def _identify(args) -> int:
    from hoid.frequency.data import read_parquet
    from hoid.identify.registry import get_method
    from hoid.identify.rows import METHODS, U_METHODS

    data = read_parquet(args.data)
    if args.methods.strip() == "all":
        names = [m for m in METHODS if get_method(m).not_applicable(data) is None]
    else:
        names = [m.strip() for m in args.methods.split(",") if m.strip()]
        if not names:
            raise HoidError("--methods is empty; give method names or 'all'")
    fns = [(n, get_method(n)) for n in names]  # unknown names fail here, listing valid ones
    results = []
    for name, fn in fns:
        if name in METHODS:
            r = fn(data, starts=args.starts, seed=args.seed, implementation=args.implementation,
                   weights=args.weights if args.weights != "sml" or name in U_METHODS else "uniform",
                   omega_max=args.omega_max,
                   interpolation=args.interpolation, polish=args.polish,
                   threads=args.threads)
        else:
            r = fn(data)
        results.append(r)
        if not args.json:
            print(_format(r))
    if args.json:
        print(json.dumps({"data": str(args.data), "results": [r.to_dict() for r in results]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
