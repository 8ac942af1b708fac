"""Bad-input corpus, second part: nesting, upper bounds and run files that disagree with
themselves.  Each case, typed as a researcher types it, ends in one line on stderr naming
the file, key or value and what is allowed, with the documented exit status, and leaves
nothing behind (a session that cannot start writes no session.json)."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from hoid.exitcodes import ExitCode
from tests.test_hardening_badinput import FULL_RUN, ROOT, V1, _protocol, _rewrite, _run, _set

DATA, USAGE, IO = ExitCode.DATA, ExitCode.USAGE, ExitCode.IO
DEEP = 5000


def _deep_toml(path: Path, prefix: str = "") -> Path:
    path.write_text(prefix + "x = " + "[" * DEEP + "]" * DEEP + "\n")
    return path


def _cases(tmp: Path) -> list[tuple[str, list[str], int, list[str]]]:
    runs = tmp / "runs"
    runs.mkdir()

    def run_file(name, meta_fn=None, cols_fn=None):
        return str(_rewrite(FULL_RUN, runs / name, meta_fn, cols_fn))

    def cols(**changes):
        def f(c):
            for k, fn in changes.items():
                fn(c[k])
        return f

    def drop_rows(c):
        for k in list(c):
            c[k] = c[k][:0]

    def harmonics(m):
        m["forcing"]["target"]["harmonics"] = [k * 10**6 for k in m["forcing"]["target"]["harmonics"]]
        return m

    A, E, H = ["-m", "analysis"], ["-m", "experiment"], ["-m", "hoid"]
    d = str(tmp / "d")
    plan = E + ["plan", "--subject", "S01", "--protocol"]
    sess = E + ["session", "--subject", "S01", "--input", "virtual", "--fast", "--quiet",
                "--data-dir", d]
    a_file = tmp / "a-file"
    a_file.write_text("not a folder")
    return [
        # --- TOML nested 5,000 deep: one reader for every TOML file
        ("toml-deep-protocol", plan + [str(_deep_toml(tmp / "deep.toml"))], DATA,
         ["deep.toml", "nested deeper than 32 levels"]),
        ("toml-deep-config", sess + ["--protocol", "smoke", "--config",
                                     str(_deep_toml(tmp / "deepcfg.toml"))], DATA,
         ["config file", "deepcfg.toml", "nested deeper than 32"]),
        ("toml-deep-mapping", A + ["import", str(_deep_toml(tmp / "deepmap.toml")), "--out",
                                   str(tmp / "imp")], DATA,
         ["import mapping", "deepmap.toml", "nested deeper than 32"]),
        # --- upper bounds on protocol values (plan refuses before a session could start)
        ("plant-gain-1e308", plan + [str(_protocol(tmp, "g", "gain = 1.5", "gain = 1e308"))],
         DATA, ["g.toml", "conditions[0].plant", "at most 1e+06"]),
        ("fs-1e7", plan + [str(_protocol(tmp, "fs", "fs = 100.0", "fs = 1e7"))], DATA,
         ["fs.toml", "timing.fs", "at most 2000 Hz"]),
        ("preview-1e9", plan + [str(_protocol(tmp, "pv", "preview_time = 2.0",
                                              "preview_time = 1e9"))], DATA,
         ["pv.toml", "preview_time", "at most 10 s"]),
        ("familiarisation-1e9", plan + [str(_protocol(tmp, "fam", "familiarisation_runs = 1",
                                                      "familiarisation_runs = 1000000000"))],
         DATA, ["fam.toml", "session.familiarisation_runs", "at most 100 runs"]),
        ("instruction-width", plan + [str(_protocol(
            tmp, "ins", "[defaults]", '[instructions]\npreview = ["{where:>2000000000}"]\n\n[defaults]'))],
         DATA, ["ins.toml", "instructions.preview", "without format specifications"]),
        ("session-gain-1e308", sess + ["--protocol", str(tmp / "g.toml")], DATA,
         ["g.toml", "at most 1e+06"]),
        # --- upper bounds on command-line values: usage errors
        ("reconnect-nan", sess + ["--protocol", "smoke", "--reconnect-timeout", "nan"], USAGE,
         ["--reconnect-timeout nan", "0 to 86400 s"]),
        ("reconnect-negative", sess + ["--protocol", "smoke", "--reconnect-timeout", "-5"],
         USAGE, ["--reconnect-timeout -5", "0 to 86400 s"]),
        ("ssid-density-negative", A + ["subject", str(V1 / "S02"), "--ssid-density", "-1"], USAGE,
         ["--ssid-density -1", "1 to 50"]),
        ("ssid-density-1e9", A + ["subject", str(V1 / "S02"), "--ssid-density", "1000000000"], USAGE,
         ["--ssid-density 1000000000", "1 to 50"]),
        ("latin-square-100000", E + ["latin-square", "100000"], USAGE, ["100000", "1 to 64"]),
        # hoid's command lines refuse in one line too (no usage block); the value is
        # refused before the data file is opened
        ("ssid-density-100000", H + ["ssid", str(tmp / "fd.parquet"), "--density", "100000"],
         USAGE, ["--density 100000", "1 to 50"]),
        ("ssid-k-best-0", H + ["ssid", str(tmp / "fd.parquet"), "--k-best", "0"], USAGE,
         ["--k-best 0", "1 to 1000"]),
        ("study-ssid-density-0", H + ["study", "paper2", "--quick", "--out", str(tmp / "st"),
                                      "--ssid-density", "0"], USAGE,
         ["--ssid-density 0", "1 to 50"]),
        ("identify-unknown-option", H + ["identify", str(tmp / "fd.parquet"), "--no-such"],
         USAGE, ["unrecognized arguments: --no-such"]),
        ("batch-workers-0", A + ["batch", str(V1), "--out", str(tmp / "b0"), "--workers", "0"],
         USAGE, ["--workers 0", "1 to 1024"]),
        ("batch-threads-0", A + ["batch", str(V1), "--out", str(tmp / "b1"), "--threads", "0"],
         USAGE, ["--threads 0", "1 to 1024"]),
        ("batch-inproc", A + ["batch", str(V1), "--out", str(tmp / "b2"), "--scheduler",
                              "inproc://x"], USAGE, ["--scheduler 'inproc://x'"]),
        ("batch-not-an-address", A + ["batch", str(V1), "--out", str(tmp / "b3"), "--scheduler",
                                      "not-an-address"], USAGE, ["not an address"]),
        # a lab config file is an input file: exit status 3 (docs/experiment.md)
        ("config-width-1e5", sess + ["--protocol", "smoke", "--config", str(_cfg(tmp))], DATA,
         ["cfg.toml", "width_px=100000", "at most 16384 px"]),
        # --- replay
        ("replay-every-0", E + ["replay", str(FULL_RUN), "--render", str(tmp / "r.png"),
                                "--every", "0"], USAGE, ["--every 0", "0.001 to 3600 s"]),
        ("replay-every-negative", E + ["replay", str(FULL_RUN), "--render", str(tmp / "r.png"),
                                       "--every", "-1"], USAGE, ["--every -1"]),
        ("replay-render-proc", E + ["replay", str(FULL_RUN), "--render", "/proc/x.png"], IO,
         ["/proc/x.png", "cannot write"]),
        ("replay-no-fs", E + ["replay", run_file("nofs.parquet", _set(fs=None))], DATA,
         ["nofs.parquet", "fs is missing"]),
        ("replay-inf-x", E + ["replay", run_file("inf.parquet", cols_fn=cols(
            x=lambda x: x.__setitem__(7, np.inf)))], DATA,
         ["inf.parquet", "column 'x'", "NaN/inf", "row 7"]),
        ("replay-0-rows", E + ["replay", run_file("empty.parquet", lambda m: {**m, "n_samples": 0},
                                                  drop_rows)], DATA,
         ["empty.parquet", "no samples"]),
        ("replay-k-gap", E + ["replay", run_file("gap.parquet", cols_fn=cols(
            k=lambda k: k.__setitem__(slice(100, None), k[100:] + 1)))], DATA,
         ["gap.parquet", "column 'k'", "row 100"]),
        # --- analysis of a run that disagrees with itself
        ("analysis-harmonics-1e6", A + ["run", run_file("harm.parquet", harmonics)], DATA,
         ["harm.parquet", "harmonics", "Nyquist"]),
        ("analysis-verdict-string", A + ["run", run_file("verdict.parquet",
                                                         _set(timing_verdict="ok"))], DATA,
         ["verdict.parquet", "timing_verdict = 'ok'", "JSON object"]),
        ("analysis-phase-changed", A + ["run", run_file("phase.parquet", _phase)], DATA,
         ["phase.parquet", "f_t is not the target forcing"]),
        # --- a bad calibration file: refused before the session exists
        ("calibration-bad", E + ["session", "--subject", "S01", "--input", "virtual", "--fast",
                                 "--quiet", "--protocol", "smoke", "--data-dir",
                                 str(tmp / "dcal"), "--calibration", str(_bad_cal(tmp))], DATA,
         ["cal.json", "allowed: the JSON that `python -m experiment calibrate --out` writes"]),
        # --- a data folder that is a file is an output that cannot be written
        ("data-dir-is-a-file", E + ["session", "--subject", "S01", "--input", "virtual",
                                    "--fast", "--quiet", "--protocol", "smoke", "--data-dir",
                                    str(a_file)], IO, [str(a_file), "not a folder"]),
    ]


def _bad_cal(tmp: Path) -> Path:
    p = tmp / "cal.json"
    p.write_text('{"x": 1}')
    return p


def _cfg(tmp: Path) -> Path:
    p = tmp / "cfg.toml"
    p.write_text("[display]\nwidth_px = 100000\n")
    return p


def _phase(m):
    m["forcing"]["target"]["phase"] = [p + 0.5 for p in m["forcing"]["target"]["phase"]]
    return m


@pytest.mark.slow
def test_bad_input_corpus_bounds(tmp_path):
    cases = _cases(tmp_path)
    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(lambda c: _run(c[1]), cases))
    failures = []
    for (cid, argv, status, fragments), out in zip(cases, results):
        err = out.stderr.strip()
        problems = []
        if out.returncode != status:
            problems.append(f"exit status {out.returncode}, expected {int(status)}")
        if "Traceback" in out.stderr or len(err.splitlines()) != 1:
            problems.append("not exactly one line on stderr")
        problems += [f"{f!r} not in the message" for f in fragments if f not in err]
        if problems:
            failures.append(f"{cid}: {'; '.join(problems)}\n    stderr: {out.stderr[-600:]!r}")
    assert not failures, "\n".join(failures)
    # nothing was created by the refused sessions and renders
    assert not (tmp_path / "d").exists() and not (tmp_path / "r.png").exists()
    assert not (tmp_path / "imp").exists() and not (tmp_path / "st").exists()
    assert not (tmp_path / "dcal" / "S01").exists()  # no session.json, no subject folder
