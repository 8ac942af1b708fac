"""``python -m hoid demo``: the virtual operator on every condition of a protocol.

For each condition it simulates one run per target realisation (run-in plus one base
period, the protocol's sample rate), with the condition's reference operator
parameters and requested noise ratio, and prints σ²_e, σ²_u over the measurement
windows and the noise ratio reached against the one requested.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from hoid.errors import ArgumentParser, cli_main
from hoid.models.operator import PreviewModel
from hoid.models.remnant import RemnantSpec
from hoid.protocol import load_protocol
from hoid.simulate import simulate_time
from hoid.exitcodes import epilog


def summarise(protocol_name: str, seed: int = 0) -> list[dict]:
    """Per-condition summary rows (means over the condition's target realisations)."""
    proto = load_protocol(protocol_name)
    rows = []
    ss = np.random.SeedSequence(seed)
    for cond, child in zip(proto.conditions, ss.spawn(len(proto.conditions))):
        forcing = proto.forcing_for(cond)
        model = PreviewModel(cond.plant.kind, cond.display)
        theta = {k: cond.model_params[k] for k in model.names}
        rng = np.random.default_rng(child)
        var_e, var_u, nr = [], [], []
        for r in cond.target_realisations:
            run = simulate_time(cond.plant, model, theta, forcing.target(r),
                                proto.disturbance_for(cond),
                                fs=proto.timing.fs, run_in=proto.timing.run_in,
                                remnant=RemnantSpec(cond.noise_ratio, cond.T_lr), seed=rng,
                                preview_time=cond.preview_time)
            w = run.window()
            var_e.append(float(np.var(run.e[w])))
            var_u.append(float(np.var(run.u[w])))
            nr.append(run.noise_ratio)
        rows.append({"condition": cond.id, "plant": cond.plant.describe(), "runs": len(var_e),
                     "var_e": float(np.mean(var_e)), "var_u": float(np.mean(var_u)),
                     "nr_requested": cond.noise_ratio, "nr_reached": float(np.mean(nr))})
    return rows


def main(argv: list[str] | None = None) -> int:
    return cli_main("hoid demo", lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    ap = ArgumentParser(prog="python -m hoid demo", description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter,
                        epilog=epilog("python -m hoid demo --protocol bentinck2020",
                                      "python -m hoid demo --protocol my_protocol.toml --seed 3"))
    ap.add_argument("--protocol", default="bentinck2020", help="protocol name or TOML path")
    ap.add_argument("--seed", type=int, default=0, help="remnant seed")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    rows = summarise(args.protocol, args.seed)
    print(f"Virtual operator on protocol {args.protocol!r} (one run per target realisation)")
    print(f"{'condition':10s} {'plant':8s} {'runs':>4s} {'var_e [in^2]':>13s} {'var_u':>10s} "
          f"{'NR requested':>13s} {'NR reached':>11s}")
    for r in rows:
        print(f"{r['condition']:10s} {r['plant']:8s} {r['runs']:4d} {r['var_e']:13.4f} {r['var_u']:10.4f} "
              f"{r['nr_requested']:13.2f} {r['nr_reached']:11.3f}")
    print(f"({time.perf_counter() - t0:.1f} s)")
    return 0
