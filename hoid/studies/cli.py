"""``python -m hoid study paper2|paper1|umethods [options]``: run, resume and report a study.

Examples::

    python -m hoid study paper2 --quick --out /tmp/p2q
    python -m hoid study paper2 --workers 2 --out studies/paper2
    python -m hoid study paper1 --densities 1,2,3,4,5 --out studies/paper1
    python -m hoid study umethods --scheduler tls://10.0.0.5:8786 --security dask.toml --out studies/umethods

By default a study runs at the settings of the experiment protocol bentinck2020
(forcing set, output-equivalent disturbance, timing, plant gains, remnant lag).
Re-running the same command resumes (finished tasks are skipped).  ``--report-only``
rebuilds tables and figures from the task files without computing.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hoid.errors import ArgumentParser, HoidError, ParameterError, cli_main, in_range
from hoid.exitcodes import epilog, ExitCode
from hoid.identify.bounds import MAX_POOL_DENSITY
from hoid.parallel import MAX_WORKERS, add_scheduler_options
from hoid.studies.spec import DEFAULT_PROTOCOL, FOLD_FITS, INTERPOLATIONS, U_WEIGHTS

__all__ = ["main", "build_parser"]


def _floats(text: str) -> list[float]:
    return [float(v) for v in text.split(",") if v.strip()]


def _ints(text: str) -> list[int]:
    return [int(v) for v in text.split(",") if v.strip()]


def _names(text: str) -> list[str]:
    return [v.strip() for v in text.split(",") if v.strip()]


def build_parser() -> argparse.ArgumentParser:
    ap = ArgumentParser(prog="python -m hoid study", description=__doc__.split("\n")[0],
                        formatter_class=argparse.RawDescriptionHelpFormatter,
                        epilog=epilog("python -m hoid study paper2 --out studies/paper2",
                                      "python -m hoid study paper1 --realisations 10 --workers 2",
                                      "python -m hoid study paper2 --disturbance-scaling plant_input --quick",
                                      "python -m hoid study paper2 --interpolation polar --quick",
                                      "python -m hoid study umethods --reuse runs/paper2 --out runs/umethods "
                                      "--page docs/reproduction.md"))
    ap.add_argument("study", choices=("paper2", "paper1", "umethods", "forcing"),
                    help="forcing: the key paper2 cells for every forcing set x disturbance scaling")
    ap.add_argument("--quick", action="store_true", help="small version for tests and CI")
    add_scheduler_options(ap, default="a LocalCluster")
    ap.add_argument("--workers", type=in_range("--workers", 1, MAX_WORKERS, integer=True), default=2,
                    help="LocalCluster workers, 1 thread each (default 2)")
    ap.add_argument("--dashboard", action="store_true",
                    help="serve the Dask dashboard on loopback and print its URL")
    ap.add_argument("--no-processes", action="store_true",
                    help="LocalCluster workers as threads of this process, not processes")
    ap.add_argument("--out", metavar="DIR", help="output folder (default: study-<name>[-quick])")
    ap.add_argument("--seed", type=int, default=2020, help="study seed (default 2020)")
    ap.add_argument("--realisations", type=int, help="realisations per noisy cell (default 40, quick 2)")
    ap.add_argument("--plants", type=_names, help="comma list of SI, DI (default both)")
    ap.add_argument("--noise-ratios", type=_floats, help="comma list (default 0,0.25,0.5,0.75)")
    ap.add_argument("--methods", type=_names, help="comma list of registered methods (paper2, umethods)")
    ap.add_argument("--densities", type=_ints, help="paper1: comma list of d_CP (default 1,2,3,4,5,7,10,12 as the thesis)")
    ap.add_argument("--ssid-density", type=in_range("--ssid-density", 1, MAX_POOL_DENSITY, integer=True),
                    default=12,
                    help="paper2: SSID pool density d_CP (default 12: the Paper II Table III pool)")
    ap.add_argument("--polish", action="store_true",
                    help="also run every Nelder-Mead method with the polish step (<method>_polish)")
    ap.add_argument("--starts", type=int, help="Nelder-Mead random starts (default: the method's, quick 20)")
    ap.add_argument("--di-gain", type=float, default=None,
                    help="DI plant gain K of K/s^2 (default: the protocol's, else 5; papers print 1.5); given, it overrides the protocol")
    ap.add_argument("--protocol", metavar="NAME|PATH|none", default=DEFAULT_PROTOCOL,
                    help="take plants, preview, operator parameters, remnant lag, forcing set, disturbance "
                         "scaling and timing from this experiment protocol (default %(default)s: the "
                         "experiment's settings, output-equivalent disturbance; paper1 keeps the Paper I "
                         "Table III parameters); 'none': the reference tables, disturbance at the plant input")
    ap.add_argument("--forcing", metavar="SET", help="forcing set (shipped name; default the protocol's)")
    ap.add_argument("--disturbance-scaling", choices=("plant_input", "output_equivalent"),
                    help="what the disturbance multisine means (default the protocol's: output_equivalent "
                         "in bentinck2020; plant_input is the sensitivity case)")
    ap.add_argument("--interpolation", choices=INTERPOLATIONS, default="linear",
                    help="OLDF and DF-spread interpolation of the other forcing set's coefficients in the "
                         "multi-loop FC method (default %(default)s)")
    ap.add_argument("--raw-interpolation", action="store_true",
                    help="interpolate the raw Fourier coefficients, as Prelim. Eqs. 2.1-2.4 print them, "
                         "instead of the coefficients divided by their own forcing coefficient (the default)")
    ap.add_argument("--u-weights", choices=U_WEIGHTS, default="uniform",
                    help="the U methods' row weights: uniform = Paper II Eq. 8 as printed (default), "
                         "sml = each residual divided by its run-to-run standard deviation, which removes "
                         "the bias of the remnant in X (needs >= 3 runs per condition)")
    ap.add_argument("--di-limits", choices=("narrowed", "full"), default="narrowed",
                    help="paper1: narrow the DI K_e and tau_f limits above d_CP = 5 as Paper I Sec. V-B "
                         "does (default %(default)s; window: App. Table 1.1 DI ranges) or keep the full limits")
    ap.add_argument("--remnant", choices=("noise_ratio", "fixed_gain", "shared_gain"), default="noise_ratio",
                    help="remnant level: K_r tuned per run to the noise ratio (default), one expected K_r "
                         "per cell and data kind, or one K_r for target-only and target+disturbance data")
    ap.add_argument("--fold-fits", choices=FOLD_FITS, default="local",
                    help="fits that get leave-one-run-out refits for their verdict, jackknife interval and "
                         "validation VAF: local = the Nelder-Mead methods (5 starts per fold from the "
                         "estimate), all = SSID too (each fold repeats the pool search: 5x its time), "
                         "none: no fold fits (default: %(default)s)")
    ap.add_argument("--fold-starts", type=int, default=None,
                    help="Nelder-Mead starts of each fold fit (default 5, as the subject analysis)")
    ap.add_argument("--n-targets", type=int, help="runs (target realisations) per realisation (default 5, quick 2)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    ap.add_argument("--no-warmup", action="store_true", help="do not pre-compile methods on the workers")
    ap.add_argument("--reuse", metavar="DIR", action="append", default=[],
                    help="another study folder: its finished tasks with the same inputs (cell, method, "
                         "options, seeds, data set-up) are copied instead of computed; repeatable")
    ap.add_argument("--report-only", action="store_true", help="only rebuild tables and figures from OUT")
    ap.add_argument("--page", metavar="FILE",
                    help="also replace this study's generated block of FILE (docs/reproduction.md: the text "
                         "between <!-- BEGIN generated: NAME --> and <!-- END generated: NAME -->)")
    ap.add_argument("--page-block", metavar="NAME",
                    help="name of that block (default: the study's name; e.g. paper2-plant_input for the "
                         "sensitivity run)")
    return ap


#: options that change how a study runs or is shown, never its results: left out of the
#: command printed with the results (a page block regenerated with --report-only shows
#: the command that computes it)
_NOT_SHOWN = {"--report-only": 0, "--quiet": 0, "--no-warmup": 0, "--dashboard": 0,
              "--no-processes": 0, "--page": 1, "--page-block": 1, "--reuse": 1, "--scheduler": 1,
              "--security": 1, "--workers": 1}


def _shown_command(argv: list[str] | None) -> str:
    """The command line that computes a study's results, as printed beside them."""
    words, out = list(argv if argv is not None else sys.argv[2:]), []
    i = 0
    while i < len(words):
        w = words[i]
        name = w.split("=", 1)[0]
        if name in _NOT_SHOWN:
            i += 1 + (_NOT_SHOWN[name] if "=" not in w else 0)
            continue
        out.append(w)
        i += 1
    return " ".join(["python -m hoid study", *out])


def main(argv: list[str] | None = None) -> int:
    return cli_main("hoid study", lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    from hoid.identify.registry import available_methods
    from hoid.studies.figures import make_figures
    from hoid.studies.report import write_findings
    from hoid.studies.runner import load_results, run_study
    from hoid.studies.spec import build_study
    from hoid.studies.tables import write_tables

    args = build_parser().parse_args(argv)
    if args.study == "forcing":
        return _forcing_main(args, argv)
    spec = build_study(args.study, quick=args.quick, seed=args.seed, realisations=args.realisations,
                       plants=args.plants, noise_ratios=args.noise_ratios, methods=args.methods,
                       densities=args.densities, ssid_density=args.ssid_density,
                       nm_options={"starts": args.starts} if args.starts else None, di_gain=args.di_gain,
                       n_targets=args.n_targets, polish=args.polish, protocol=args.protocol,
                       forcing=args.forcing, disturbance_scaling=args.disturbance_scaling,
                       remnant=args.remnant, interpolation=args.interpolation,
                       normalise=not args.raw_interpolation, di_limits=args.di_limits,
                       fold_fits=args.fold_fits, fold_starts=args.fold_starts, u_weights=args.u_weights)
    have = set(available_methods())
    missing = sorted({v.method for v in spec.variants} - have)
    if missing and not args.report_only:
        raise ParameterError(f"methods {', '.join(missing)} are not available in this build "
                        f"(registered: {', '.join(sorted(have)) or 'none'}); pass --methods without them")
    out = Path(args.out or f"study-{args.study}{'-quick' if args.quick else ''}")
    if args.report_only:
        results = load_results(out)
        if results.empty:
            raise HoidError(f"{out}: no finished tasks to report")
    else:
        rep = run_study(spec, out, workers=args.workers, scheduler=args.scheduler, processes=not args.no_processes,
                        progress=not args.quiet, warmup=not args.no_warmup,
                        dashboard=args.dashboard, security=args.security, reuse=args.reuse)
        results = rep.results
        print(f"study {spec.name}: {rep.n_tasks} tasks, {rep.n_skipped} already done, {rep.n_reused} reused, "
              f"{rep.n_run} run ({rep.n_simulations} simulated realisations), {rep.n_errors} errors, "
              f"{rep.wall_time:.1f} s")
    tabs = write_tables(results, out)
    figs = make_figures(spec.name, results, out)
    cmd = _shown_command(argv)
    write_findings(spec.name, tabs, out, command=cmd, results=results)
    from hoid.studies.page import page_block, reproduction_markdown, update_page

    (out / "reproduction.md").write_text(reproduction_markdown(spec.name, results, cmd, tabs), encoding="utf-8")
    if args.page:
        block = args.page_block or spec.name
        update_page(args.page, block, page_block(spec.name, results, cmd, tabs))
        print(f"page: block {block!r} of {args.page} replaced")
    print(f"results: {out / 'results.parquet'}; tables: {out / 'summary.md'}; findings: {out / 'findings.md'}; "
          f"page tables: {out / 'reproduction.md'}; figures: {len(figs)} in {out / 'figures'}")
    ms = tabs["methods"]
    if not ms.empty:
        cols = ["plant", "noise_ratio", "method", "n", "mae_median", "mae_p97.5", "vaf_mean", "time_median"]
        print(ms[cols].to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    errs = results[results["status"] != "ok"] if "status" in results else results.iloc[0:0]
    if len(errs):
        print(f"{len(errs)} tasks failed, e.g. {errs['key'].iloc[0]}: {errs['message'].iloc[0]}", file=sys.stderr)
        return ExitCode.PARTIAL
    return 0


def _forcing_main(args, argv) -> int:
    """``study forcing``: one paper2 study per forcing set × scaling, then the table."""
    from hoid.studies.forcing import forcing_specs, side_by_side, write_side_by_side
    from hoid.studies.runner import load_results, make_client, run_study

    kw = dict(quick=args.quick, seed=args.seed, realisations=args.realisations, plants=args.plants,
              methods=args.methods, ssid_density=args.ssid_density,
              nm_options={"starts": args.starts} if args.starts else None, di_gain=args.di_gain,
              n_targets=args.n_targets, remnant=args.remnant, protocol=args.protocol,
              interpolation=args.interpolation, normalise=not args.raw_interpolation,
              fold_fits=args.fold_fits, fold_starts=args.fold_starts,
              u_weights=getattr(args, "u_weights", "uniform"))
    if args.noise_ratios is not None:
        kw["noise_ratios"] = args.noise_ratios
    specs = forcing_specs(forcing_sets=[args.forcing] if args.forcing else None or
                          ("bentinck2020", "vanderel2016"),
                          scalings=[args.disturbance_scaling] if args.disturbance_scaling else
                          ("plant_input", "output_equivalent"), **kw)
    out = Path(args.out or f"study-forcing{'-quick' if args.quick else ''}")
    results = {}
    client = None
    reuse = list(args.reuse)
    try:
        for (f, sc), spec in specs.items():
            sub = out / f"{f}__{sc}"
            if not args.report_only:
                if client is None:  # one cluster for every combination
                    client = make_client(scheduler=args.scheduler, workers=args.workers,
                                         processes=not args.no_processes, security=args.security)
                # the target-only tasks of one forcing set are the same for both scalings
                rep = run_study(spec, sub, client=client, progress=not args.quiet,
                                warmup=not args.no_warmup, reuse=reuse)
                reuse.append(str(sub))
                print(f"forcing {f}, {sc}: {rep.n_tasks} tasks, {rep.n_reused} reused, {rep.n_run} run, "
                      f"{rep.n_errors} errors, {rep.wall_time:.1f} s")
            results[(f, sc)] = load_results(sub)
    finally:
        if client is not None:
            from hoid.parallel import close

            close(client, getattr(client, "cluster", None))
    table = side_by_side(results)
    cmd = _shown_command(argv)
    path = write_side_by_side(table, out, command=cmd)
    if args.page:
        from hoid.studies.forcing import forcing_block
        from hoid.studies.page import update_page

        block = args.page_block or "forcing"
        update_page(args.page, block, forcing_block(results, cmd))
        print(f"page: block {block!r} of {args.page} replaced")
    print(table.to_string(float_format=lambda v: f"{v:.1f}"))
    print(f"table: {path}")
    return 0
