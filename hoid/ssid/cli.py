"""``python -m hoid ssid DATA [--density D | --pool FILE] [--json]`` — SSID on a
frequency-data file (``FrequencyData`` Parquet, e.g. written by ``analysis``).

The pool search runs in this process, on a local Dask cluster (``--workers N``,
loopback only) or on an existing scheduler (``--scheduler tls://HOST:PORT --security
FILE``, :func:`hoid.parallel.connect`: several machines talk over TLS only)."""

from __future__ import annotations

import argparse
import json
import sys

from hoid.errors import ArgumentParser, cli_main, in_range
from hoid.exitcodes import epilog
from hoid.parallel import add_scheduler_options

__all__ = ["main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    from hoid.identify.bounds import MAX_POOL_DENSITY

    ap = ArgumentParser(prog="python -m hoid ssid",
                        description="Subsystem identification (Paper I Sec. III) of the "
                                    "preview/pursuit model from H_cl,t = X/F_t.", formatter_class=argparse.RawDescriptionHelpFormatter,
                        epilog=epilog("python -m hoid ssid results/S01/DI-ft/frequency_data.parquet --density 5",
                                      "python -m hoid ssid fd.parquet --workers 2 --json",
                                      "python -m hoid ssid fd.parquet --scheduler tls://lab1:8786 --security /etc/manctl/dask.toml"))
    ap.add_argument("data", help="FrequencyData Parquet file")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--density", type=in_range("--density", 1, MAX_POOL_DENSITY, integer=True),
                   help=f"Paper I pool density d_CP (12 = full pool; at most {MAX_POOL_DENSITY})")
    g.add_argument("--pool", help="pool JSON file (grids, or limits + steps, or density)")
    ap.add_argument("--display", choices=("preview", "pursuit"),
                    help="default: preview if the data's preview time > 0")
    ap.add_argument("--phase-margin", type=float, default=0.0, metavar="DEG",
                    help="stability margin: crossover phases at least DEG from -180 deg")
    ap.add_argument("--alpha-positive", action="store_true", help="keep only alpha > 0")
    ap.add_argument("--dtype", choices=("float64", "float32"), default="float64",
                    help="screening precision (the answer is re-checked in float64)")
    ap.add_argument("--k-best", type=in_range("--k-best", 1, 1000, integer=True), default=10,
                    help="number of best entries reported (1..1000)")
    ap.add_argument("--workers", type=int, default=0,
                    help="run on a local Dask cluster with this many workers (default 0: in this "
                         "process, on numba threads)")
    ap.add_argument("--dashboard", action="store_true",
                    help="with --workers: serve the Dask dashboard on loopback, print its URL")
    add_scheduler_options(ap, default="none: the search runs here (--workers)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    return ap


def main(argv: list[str] | None = None) -> int:
    return cli_main("hoid ssid", lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    args = build_parser().parse_args(argv)
    from hoid.frequency.data import read_parquet
    from hoid.ssid.method import ssid
    from hoid.ssid.pool import CandidatePool

    data = read_parquet(args.data)
    pool = CandidatePool.from_file(args.pool) if args.pool else None
    client = cluster = None
    if args.scheduler or args.security is not None:
        from hoid.parallel import connect

        client, cluster = connect(args.scheduler, security=args.security)
    elif args.workers:
        from hoid.parallel import connect

        client, cluster = connect(n_workers=args.workers, dashboard=args.dashboard)
        if args.dashboard:
            print(f"Dask dashboard: {client.dashboard_link}", file=sys.stderr, flush=True)
    try:
        res = ssid(data, pool=pool, density=args.density, display=args.display,
                   phase_margin_deg=args.phase_margin, alpha_positive=args.alpha_positive,
                   dtype=args.dtype, k_best=args.k_best, client=client)
    finally:
        if client is not None:
            from hoid.parallel import close

            close(client, cluster)
    if args.json:
        print(json.dumps(res.to_dict()))
        return 0
    x = res.extra
    print(f"SSID on {args.data}: {x['entries']:,} pool entries, {x['stable_entries']:,} stable, "
          f"{x['psi_values']} tau_f values")
    print(f"  time: {res.wall_time:.2f} s (stability {x['stability_s']:.2f} s, cost "
          f"{x['cost_s']:.2f} s, float64 re-check {x['refine_s']:.3f} s)")
    print(f"  cost Q = {res.cost:.6g}")
    for k, v in res.params.items():
        print(f"  {k:10s} = {v:10.4f} {res.units[k]}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
