"""Time the simulation of study realisations (``hoid.studies.work.simulate_realisation``).

A study simulates each (cell, realisation, data kind) once: 5 runs of 128 s at 100 Hz
(1 ms internal step) with remnant, phase-corrected and averaged.  This script simulates
realisations 2..N+1 of every noisy paper2 cell (both plants, NR 0.25-0.75, both data
kinds) after realisation 1 has filled the per-loop caches, as a worker does within a
study, and prints the median CPU and wall seconds per realisation.  Baseline: the same
script with ``PYTHONPATH`` at another checkout, in the same session::

    python scripts/bench_simulation.py --realisations 4
    PYTHONPATH=/path/to/other/checkout python scripts/bench_simulation.py --realisations 4
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--realisations", type=int, default=4, help="timed realisations per cell and kind")
    a = p.parse_args(argv)
    from hoid.studies.spec import build_study, derive_seed
    from hoid.studies.work import simulate_realisation

    spec = build_study("paper2", realisations=a.realisations + 1, noise_ratios=[0.25, 0.5, 0.75])
    cpu, wall = [], []
    for cell in spec.cells:
        for kind in ("t", "td"):
            for r in range(1, a.realisations + 2):
                c0, w0 = time.process_time(), time.perf_counter()
                simulate_realisation(spec, cell, r, kind, derive_seed(spec.seed, cell.id, r, "data:" + kind))
                if r > 1:  # realisation 1 fills the caches of the noiseless part
                    cpu.append(time.process_time() - c0)
                    wall.append(time.perf_counter() - w0)
    print(f"{len(cpu)} realisations: median {statistics.median(cpu):.3f} s CPU, "
          f"{statistics.median(wall):.3f} s wall per realisation")
    return 0


if __name__ == "__main__":
    sys.exit(main())
