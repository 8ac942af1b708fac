"""``python -m hoid sensitivity``: App. 5 cost-function sensitivity table and figure.

Uses the Paper II reference parameters (Table II / App. Table 5.1; DI τ_f = 1.05 s as in
Paper II Table II and App. Table 5.2; DI plant 5/s²) and the Paper II-like forcing of
:mod:`hoid.nm.scenarios`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from hoid.errors import ArgumentParser, ParameterError, cli_main
from hoid.exitcodes import epilog

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    return cli_main("hoid sensitivity", lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    p = ArgumentParser(prog="python -m hoid sensitivity",
                       description="parameter sensitivity of the cost functions (App. 5)",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog=epilog("python -m hoid sensitivity --plant DI --figure sens.png"))
    p.add_argument("--plant", choices=("SI", "DI", "both"), default="both", help="plant(s) (default: %(default)s)")
    p.add_argument("--factors", default="1.1,1.33,2,4", help="comma-separated f_theta values")
    p.add_argument("--figure", type=Path, default=None,
                   help="write a PNG per plant (suffix _SI/_DI added before the extension)")
    p.add_argument("--csv", type=Path, default=None, help="write the long table as CSV")
    p.add_argument("--overwrite", action="store_true", help="replace existing output files")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    a = p.parse_args(argv)
    from hoid.nm.scenarios import paper2_forcing, reference_case
    from hoid.sensitivity import sensitivity

    try:
        factors = [float(f) for f in a.factors.split(",") if f.strip()]
    except ValueError:
        raise ParameterError(f"--factors={a.factors!r}: give comma-separated numbers, e.g. 1.1,1.33,2,4") from None
    (ft,), fd = paper2_forcing(1)
    results = []
    for kind in (("SI", "DI") if a.plant == "both" else (a.plant,)):
        plant, model, theta0 = reference_case(kind)
        results.append(sensitivity(plant, model, theta0, ft, fd, factors=factors,
                                   label=f"{kind} {plant.describe()}"))
    outs = []
    if a.figure is not None:
        for r in results:
            kind = r.label.split()[0]
            path = a.figure.with_name(f"{a.figure.stem}_{kind}{a.figure.suffix or '.png'}")
            if path.exists() and not a.overwrite:
                raise ParameterError(f"{path} exists; pass --overwrite to replace it")
            r.figure(path)
            outs.append(str(path))
    if a.csv is not None:
        if a.csv.exists() and not a.overwrite:
            raise ParameterError(f"{a.csv} exists; pass --overwrite to replace it")
        import pandas as pd

        pd.concat([r.to_frame() for r in results]).to_csv(a.csv, index=False)
        outs.append(str(a.csv))
    if a.json:
        print(json.dumps({"results": [r.to_dict() for r in results], "files": outs}))
    else:
        for r in results:
            print(r.format_table())
        for o in outs:
            print(f"wrote {o}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
