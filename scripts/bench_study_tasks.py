"""CPU seconds of each kind of study task, for estimating the time of a whole study.

For one noisy cell per plant (NR 0.5) of STUDY at its defaults, realisation 1 is
simulated to fill the per-loop caches (as a worker does within a study); realisation 2
is then simulated per data kind and every task (fit, its fold fits and verdict, scores)
is run on it, each timed by ``time.process_time`` (one thread: the CPU a worker spends,
independent of what else the machine runs).  Printed: seconds per task and their sum per
(plant, realisation) cell.  A study's time on W idle workers is then about
``Σ_cells sum / W`` plus a few seconds of cluster start and report::

    python scripts/bench_study_tasks.py umethods
    python scripts/bench_study_tasks.py paper1 --fold-fits none
"""

from __future__ import annotations

import argparse
import sys
import time


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("study", choices=("paper2", "paper1", "umethods"))
    p.add_argument("--fold-fits", default=None, help="as hoid study --fold-fits (default: the study's)")
    p.add_argument("--noise-ratio", type=float, default=0.5)
    a = p.parse_args(argv)
    from hoid.studies.spec import build_study
    from hoid.studies.work import run_task, simulate_realisation, warm_up

    kw = {"fold_fits": a.fold_fits} if a.fold_fits else {}
    try:
        spec = build_study(a.study, realisations=2, noise_ratios=[a.noise_ratio], **kw)
    except TypeError:  # a checkout whose studies have no fold fits
        spec = build_study(a.study, realisations=2, noise_ratios=[a.noise_ratio])
    warm_up(spec)
    for cell in spec.cells:
        tasks = [t for t in spec.tasks() if t.cell.id == cell.id]
        for t in tasks:  # realisation 1: the caches
            if t.realisation == 1:
                simulate_realisation(spec, cell, 1, t.variant.data_kind, t.data_seed)
        data, cost = {}, {}
        for t in (t for t in tasks if t.realisation == 2):
            k = t.data_key
            if k not in data:
                c0 = time.process_time()
                data[k] = simulate_realisation(spec, cell, 2, k[2], t.data_seed)
                cost[f"simulation {k[2]}"] = time.process_time() - c0
            c0 = time.process_time()
            run_task(spec, t, data[k])
            cost[t.variant.label] = time.process_time() - c0
        print(f"{cell.id}: " + ", ".join(f"{k} {v:.3f}" for k, v in cost.items()) +
              f"; sum {sum(cost.values()):.2f} s CPU")
    return 0


if __name__ == "__main__":
    sys.exit(main())
