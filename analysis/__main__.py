"""Command line: ``python -m analysis {run,subject,batch,demo,import,export,bench}``.

* ``run FILE`` — a quick look at one run file (validation, variances, noise ratio,
  closed-loop DF, crossover).
* ``subject DIR --out OUT`` — one subject folder → ``OUT/<subject>/`` (tables, report).
* ``batch ROOT --out OUT`` — every subject under ROOT on Dask (LocalCluster, or
  ``--scheduler``/``DASK_SCHEDULER_ADDRESS``); exit status 7 when anything failed.
* ``demo [--out DIR]`` — the main job: a fast headless virtual-operator session of the
  ``bentinck2020`` protocol into a fresh folder, its analysis with every registered
  method, and the report; prints where the report is.

* ``import MAPPING.toml --out DATA_DIR [--dry-run]`` — other labs' recordings (CSV,
  NPZ, .mat v5/v7.3) to run files, added to the subject (:mod:`analysis.importing`).
* ``export DIR --out OUT`` — a subject's runs, frequency data, DFs and fits to MATLAB
  ``.mat`` and tidy CSV/Parquet (:mod:`analysis.export`).

Exit status (:mod:`hoid.exitcodes`): 0 success, 2 usage error (unknown option or method),
3 invalid input data (one line on stderr naming the file and fault, no traceback),
6 output not writable, 7 some subject, condition or file failed (batch; subject with
refused files), 130 interrupted.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from hoid.errors import ArgumentParser, in_range
from hoid.exitcodes import EPILOG, ExitCode, epilog
from hoid.identify.bounds import MAX_POOL_DENSITY
from hoid.identify.rows import U_WEIGHTS
from hoid.parallel import add_scheduler_options

__all__ = ["main"]


def _add_analysis_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--methods", default="all",
                   help="identification methods: 'all' (every registered one), 'none', or a "
                        "comma-separated list, e.g. U2_td,OLDF (default: %(default)s)")
    p.add_argument("--interpolation", default="linear", choices=["linear", "polar"],
                   help="multi-loop FC interpolation (default: %(default)s)")
    p.add_argument("--raw-interpolation", action="store_true",
                   help="interpolate raw coefficients instead of forcing-normalised ones")
    p.add_argument("--u-weights", default="uniform", choices=list(U_WEIGHTS),
                   help="row weights of the U methods: uniform = Paper II Eq. 8 as printed, sml = each "
                        "residual divided by its run-to-run standard deviation, which removes the bias "
                        "of the remnant in X (>= 3 runs per condition; default: %(default)s)")
    p.add_argument("--include-incomplete", action="store_true",
                   help="also use runs whose status is partial/aborted/invalid")
    p.add_argument("--ssid-density", type=in_range("--ssid-density", 1, MAX_POOL_DENSITY, integer=True), default=None,
                   help="SSID candidate-pool density (default: the coarse analysis default)")
    p.add_argument("--operator-model", metavar="KIND", default=None,
                   help="operator equalisation to fit when the plant is not a gain, 1/s or 1/s^2: "
                        "a standard plant kind, gain, SI or DI (hoid.models.plants.OPERATOR_PLANT_KINDS; "
                        "default: the runs' metadata extra.operator_model)")
    from analysis.fitcheck import add_options

    add_options(p)  # interval estimator, fold fits, verdict thresholds


def _parser() -> argparse.ArgumentParser:
    from hoid import __version__

    p = ArgumentParser(prog="python -m analysis", description="Analysis of preview-tracking run files.",
                epilog="examples:\n  python -m analysis subject data/S01 --out results\n"
                       "  python -m analysis batch data --out results --workers 2\n"
                       "  python -m analysis import mapping.toml --out data\n\n" + EPILOG,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"manctl {__version__}")
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=ArgumentParser)
    r = sub.add_parser("run", help="quick look at one run file", formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog=epilog("python -m analysis run data/S01/S01_SI-ft_meas_01.parquet --json"))
    r.add_argument("file", help="run file (.parquet)")
    r.add_argument("--json", action="store_true", help="machine-readable output")
    s = sub.add_parser("subject", help="analyse one subject folder", formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog=epilog("python -m analysis subject data/S01 --out results",
                                     "python -m analysis subject data/S01 --out results --methods U2_td,OLDF"))
    s.add_argument("dir", help="subject folder of run files (DATA_DIR/<subject>)")
    s.add_argument("--out", required=True, help="output folder (OUT/<subject>/ is written)")
    s.add_argument("--no-report", action="store_true", help="tables only, no HTML report")
    _add_analysis_options(s)
    b = sub.add_parser("batch", help="analyse every subject under ROOT on Dask", formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog=epilog("python -m analysis batch data --out results --workers 2",
                                     "python -m analysis batch data --out results --scheduler tls://lab1:8786 --security /etc/manctl/dask.toml"))
    b.add_argument("root", help="data folder with one sub-folder of run files per subject")
    b.add_argument("--out", required=True, help="output folder (OUT/<subject>/ per subject, OUT/_cohort/)")
    add_scheduler_options(b, default="$DASK_SCHEDULER_ADDRESS, else a LocalCluster")
    b.add_argument("--workers", type=in_range("--workers", 1, 1024, integer=True), default=2,
                   help="LocalCluster workers (default: %(default)s)")
    b.add_argument("--threads", type=in_range("--threads", 1, 1024, integer=True), default=1,
                   help="threads per worker (default: %(default)s)")
    b.add_argument("--no-processes", action="store_true", help="LocalCluster with threads, not processes")
    b.add_argument("--dashboard", action="store_true",
                   help="serve the Dask dashboard on loopback and print its URL")
    b.add_argument("--force", action="store_true", help="re-analyse subjects whose inputs are unchanged")
    b.add_argument("--quiet", action="store_true", help="no progress bar")
    b.add_argument("--no-report", action="store_true", help="tables only, no HTML reports")
    _add_analysis_options(b)
    d = sub.add_parser("demo", help="main job: fast virtual session + analysis + report", formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog=epilog("python -m analysis demo", "python -m analysis demo --out /tmp/demo --protocol smoke"))
    d.add_argument("--out", help="fresh output folder (default: demo-output/<UTC time>)")
    d.add_argument("--protocol", default="bentinck2020",
                   help="protocol name or TOML path (default: %(default)s)")
    d.add_argument("--subject", default="S01", help="subject id of the virtual operator (default: %(default)s)")
    d.add_argument("--seed", type=in_range("--seed", 0, 2**32 - 1, integer=True), default=2020, help="remnant seed of the virtual operator (default: %(default)s)")
    _add_analysis_options(d)
    im = sub.add_parser("import", help="recordings (CSV, NPZ, .mat) to run files from a TOML mapping", formatter_class=argparse.RawDescriptionHelpFormatter,
                        epilog=epilog("python -m analysis import mapping.toml --out data --dry-run",
                                      "python -m analysis import mapping.toml --out data"))
    im.add_argument("mapping", help="TOML mapping (see docs/analysis.md, 'Bring your own data')")
    im.add_argument("--out", required=True,
                    help="data folder; DATA_DIR/<subject>/ is written or added to under the subject's lock "
                         "(refused, exit status 6, while a session, resume, recover or import uses it)")
    im.add_argument("--dry-run", action="store_true",
                    help="print per trial what would be written (subject, condition, duration, rate, "
                         "run-in, forcing check, signs) and whether the folder is in use; write nothing")
    im.add_argument("--on-duplicate", choices=["skip", "refuse"], default=None,
                    help="a trial imported before (same source checksum and trial, or run_id): skip it "
                         "with one line, or refuse the import (default: the mapping's on_duplicate, else skip)")
    ex = sub.add_parser("export", help="a subject's runs, frequency data, DFs and fits to .mat and tidy tables",
                        formatter_class=argparse.RawDescriptionHelpFormatter,
                        epilog=epilog("python -m analysis export data/P07 --out results",
                                      "python -m analysis export data/P07 --out results --format mat --methods CLDF_t"))
    ex.add_argument("dir", help="subject folder of run files (DATA_DIR/<subject>)")
    ex.add_argument("--out", required=True, help="output folder (OUT/<subject>/export/ is written)")
    ex.add_argument("--format", default="mat,csv,parquet",
                    help="comma-separated: mat (MATLAB v5), csv, parquet (default: %(default)s)")
    _add_analysis_options(ex)
    be = sub.add_parser("bench", help="cohort batch benchmark (8 subjects × 4 conditions × 5 runs)", formatter_class=argparse.RawDescriptionHelpFormatter,
                        epilog=epilog("python -m analysis bench --repeats 1"))
    be.add_argument("--root", default="bench-output/cohort", help="cohort folder (simulated once; default: %(default)s)")
    be.add_argument("--out", default="bench-output/batch", help="batch output folder (default: %(default)s)")
    be.add_argument("--repeats", type=in_range("--repeats", 1, 1000, integer=True), default=3, help="timed pairs (default: %(default)s; medians reported)")
    be.add_argument("--no-report", action="store_true", help="time the batch without HTML reports")
    return p


def _options(a) -> dict:
    opts = {"methods": a.methods, "interpolation": a.interpolation,
            "normalise": not a.raw_interpolation, "include_incomplete": a.include_incomplete}
    if a.u_weights != "uniform":
        opts["u_weights"] = a.u_weights
    if a.ssid_density is not None:
        opts["method_options"] = {"SSID": {"density": a.ssid_density}}
    if a.operator_model:
        from hoid.errors import check_option
        from hoid.models.plants import OPERATOR_PLANT_KINDS

        opts["operator_model"] = check_option("--operator-model", a.operator_model, OPERATOR_PLANT_KINDS)
    from analysis.fitcheck import from_args

    opts["fit_check"] = from_args(a)
    return opts


def _cmd_run(a) -> int:
    from analysis.loading import load_run
    from analysis.subject import analyse_condition

    run = load_run(a.file)
    # the subject pipeline on this one run, without fits
    c = analyse_condition(run.frequency_data(), condition=run.condition, methods="none")
    fd, vu, ve = c.data, c.var_u, c.var_e
    m_t, m_d = c.margins_t, (c.margins_d if fd.has_disturbance else None)
    H_cl_t = c.dfs.response("H_cl_t")
    info = {"file": str(run.path), "subject": run.subject, "condition": run.condition,
            "phase": run.meta["phase"], "status": run.status, "plant": run.plant.describe(),
            "disturbance": bool(fd.has_disturbance), "preview_time_s": run.preview_time,
            "fs_hz": run.fs, "run_in_s": run.run_in, "measurement_s": run.measurement,
            "n_samples": len(run.signals["t"]),
            "var_e": ve.mean(), "var_u": vu.mean(), "noise_ratio": float(vu.remnant_ratio[0]),
            "target_crossover": m_t.as_dict(), "disturbance_crossover": m_d.as_dict() if m_d else None,
            "H_cl_t": [{"omega": float(w), "magnitude": float(m), "phase_deg": float(p)}
                       for w, m, p in zip(H_cl_t.omega, H_cl_t.magnitude, H_cl_t.phase_deg)]}
    if a.json:
        print(json.dumps(info, indent=1))
        return 0
    print(f"{run.path}\n  subject {run.subject}, condition {run.condition}, {run.meta['phase']}, "
          f"status {run.status}")
    print(f"  plant {run.plant.describe()}, preview {run.preview_time:g} s, disturbance "
          f"{'on' if fd.has_disturbance else 'off'}; fs {run.fs:g} Hz, run-in {run.run_in:g} s, "
          f"measurement {run.measurement:g} s ({len(run.signals['t'])} samples)")
    for name, vp in (("e", ve), ("u", vu)):
        m = vp.mean()
        print(f"  var {name}: {m['total']:.4g} inch² = target {m['target']:.4g} + disturbance "
              f"{m['disturbance']:.4g} + remnant {m['remnant']:.4g}")
    print(f"  noise ratio σ²_un/σ²_u = {vu.remnant_ratio[0]:.3f}")
    print(f"  target open loop X/E: ω_c = {m_t.omega_c:.3g} rad/s, φ_m = {m_t.phase_margin:.1f} deg")
    if m_d:
        print(f"  disturbance open loop: ω_c = {m_d.omega_c:.3g} rad/s, φ_m = {m_d.phase_margin:.1f} deg")
    print("  H_cl,t = X/F_t:   ω [rad/s]   |H|      ∠H [deg]")
    for row in info["H_cl_t"]:
        print(f"                 {row['omega']:8.3f} {row['magnitude']:8.4f} {row['phase_deg']:9.1f}")
    return 0


def _progress(line: str) -> None:
    """One line per analysis step on stderr (condition, method)."""
    print(f"  {line}", file=sys.stderr, flush=True)


def _cmd_subject(a) -> int:
    import warnings

    from analysis.subject import analyse_subject
    from analysis.output import write_outputs
    from hoid.errors import output_error

    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        res = analyse_subject(a.dir, progress=_progress, **_options(a))
    t1 = time.perf_counter()
    what = "tables" if a.no_report else "tables and report"
    _progress(f"{what} -> {a.out} ...")
    try:
        folder = write_outputs(res, a.out, report=not a.no_report)
    except OSError as exc:  # disk full, read-only: name the output folder
        raise output_error(a.out, exc) from None
    t2 = time.perf_counter()
    for f, msg in res.errors:
        print(f"refused: {msg.splitlines()[0]}", file=sys.stderr)
    # every step's own wall time, and the total the user waited (loading included)
    print(f"{res.subject}: {len(res.conditions)} conditions analysed in {t1 - t0:.1f} s, {what} "
          f"written in {t2 - t1:.1f} s (total {t2 - t0:.1f} s) -> {folder}")
    if not a.no_report:
        print(f"report: {folder / 'report.html'}")
    return ExitCode.PARTIAL if res.errors else ExitCode.OK


def _cmd_import(a) -> int:
    from analysis.import_cli import run_import

    return run_import(a)


def _cmd_export(a) -> int:
    from analysis.export import export_subject
    from hoid.errors import output_error

    formats = [f.strip() for f in a.format.split(",") if f.strip()]
    try:
        dest, files = export_subject(a.dir, a.out, formats=formats, progress=_progress, **_options(a))
    except OSError as exc:
        raise output_error(a.out, exc) from None
    print(f"{Path(a.dir).name}: {len(files)} files -> {dest}")
    for f in files:
        print(f"  {f.name}")
    return ExitCode.OK


def _cmd_batch(a) -> int:
    from analysis.batch import run_batch
    from hoid.errors import output_error

    try:
        summary = run_batch(a.root, a.out, scheduler=a.scheduler, n_workers=a.workers,
                            threads_per_worker=a.threads, processes=not a.no_processes,
                            force=a.force, progress=not a.quiet, report=not a.no_report,
                            dashboard=a.dashboard, security=a.security, **_options(a))
    except OSError as exc:  # disk full, read-only: name the output folder
        raise output_error(a.out, exc) from None
    print(summary.text())
    return ExitCode.OK if summary.ok else ExitCode.PARTIAL


def _cmd_demo(a) -> int:
    from analysis.subject import analyse_subject, resolve_methods
    from analysis.output import write_outputs

    t0 = time.perf_counter()
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    out = Path(a.out) if a.out else Path("demo-output") / stamp
    if out.exists() and any(out.iterdir()):
        print(f"python -m analysis demo: error: {out} exists and is not empty; give a fresh --out",
              file=sys.stderr)
        return 2
    data_dir = out / "data"
    cmd = [sys.executable, "-m", "experiment", "session", "--protocol", a.protocol, "--subject", a.subject,
           "--input", "virtual", "--headless", "--fast", "--data-dir", str(data_dir), "--seed", str(a.seed),
           "--quiet"]
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy",
           "PYGAME_HIDE_SUPPORT_PROMPT": "1"}
    print(f"[1/3] virtual-operator session ({a.protocol}, {a.subject}) -> {data_dir}", flush=True)
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-5:]
        print("python -m analysis demo: error: the experiment session failed:\n  " + "\n  ".join(tail),
              file=sys.stderr)
        return ExitCode.INTERNAL
    t1 = time.perf_counter()
    opts = _options(a)
    methods = resolve_methods(opts["methods"])
    print(f"      done in {t1 - t0:.0f} s", flush=True)
    print(f"[2/3] analysis with {len(methods)} methods: {', '.join(methods) or '(none registered yet)'}",
          flush=True)
    res = analyse_subject(data_dir / a.subject, progress=_progress, **opts)
    t2 = time.perf_counter()
    print(f"      done in {t2 - t1:.0f} s", flush=True)
    print("[3/3] tables and report", flush=True)
    folder = write_outputs(res, out / "analysis", extra_meta={"demo": {"protocol": a.protocol,
                                                                         "seed": a.seed}})
    print(f"      done in {time.perf_counter() - t2:.0f} s (total {time.perf_counter() - t0:.0f} s)")
    for _, msg in res.errors:
        print(f"refused: {msg.splitlines()[0]}", file=sys.stderr)
    print(f"report: {(folder / 'report.html').resolve()}")
    return ExitCode.PARTIAL if res.errors else ExitCode.OK


def main(argv: list[str] | None = None) -> int:
    from hoid.errors import cli_main

    a = _parser().parse_args(argv)

    def body() -> int:
        if a.cmd == "bench":
            from analysis.bench import main as bench_main

            return bench_main(a.root, a.out, a.repeats, not a.no_report)
        return int({"run": _cmd_run, "subject": _cmd_subject, "batch": _cmd_batch, "demo": _cmd_demo,
                    "import": _cmd_import, "export": _cmd_export}[a.cmd](a))

    return cli_main(f"python -m analysis {a.cmd}", body)


if __name__ == "__main__":
    from hoid.errors import exit_with

    exit_with(main())
