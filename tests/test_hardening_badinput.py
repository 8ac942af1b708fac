"""Bad-input corpus: each broken file or value, fed to the command lines as a researcher
types them, ends in one line on stderr that names the file, key or value and what is
allowed, with the documented exit status (hoid.exitcodes) -- never a traceback.
(Each metadata type rule is also tested in-process in tests/experiment/test_runfile.py;
here one case per kind of fault, through the real entry points.)"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from experiment import runfile as rf
from hoid.exitcodes import ExitCode

ROOT = Path(__file__).resolve().parents[1]
V1 = ROOT / "tests" / "data" / "runfile_v1"
FULL_RUN = V1 / "S02" / "S02_DI-t_meas_r002.parquet"  # analysable (one base period)
SHORT_SESSION = V1 / "S01"
ENV = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy",
       "PYGAME_HIDE_SUPPORT_PROMPT": "1", "PYTHONPATH": str(ROOT)}


def _rewrite(src: Path, dst: Path, meta_fn=None, cols_fn=None, *, stale: bool = False) -> Path:
    """Copy a run file as version 2 with changed metadata/columns, bypassing the writer.

    The checksum is that of the changed columns (so the case reaches the check it is
    about), or with ``stale`` that of the columns before ``cols_fn`` changed them.
    """
    table = pq.read_table(src)
    meta = json.loads(table.schema.metadata[rf.META_KEY])
    cols = {n: table.column(n).to_numpy().copy() for n in table.column_names}
    meta["format_version"] = 2
    meta["data_sha256"] = rf.data_checksum(cols)
    if cols_fn:
        cols_fn(cols)
    if not stale:
        meta["data_sha256"] = rf.data_checksum(cols)
    if meta_fn:
        meta = meta_fn(meta)
    new = pa.table(cols).replace_schema_metadata({rf.META_KEY: json.dumps(meta).encode()})
    pq.write_table(new, dst)
    return dst


def _set(**kw):
    def f(meta):
        meta.update(kw)
        return meta
    return f


def _protocol(tmp: Path, name: str, old: str, new: str) -> Path:
    text = (ROOT / "protocols" / "smoke.toml").read_text()
    assert old in text
    p = tmp / f"{name}.toml"
    p.write_text(text.replace(old, new, 1))
    return p


def _session_copy(tmp: Path, name: str, manifest: bytes | None) -> Path:
    """A copy of the stored short session (data dir), its manifest replaced."""
    d = tmp / name
    shutil.copytree(SHORT_SESSION, d / "S01")
    if manifest is not None:
        (d / "S01" / "session.json").write_bytes(manifest)
    return d


def _manifest(**changes) -> bytes:
    m = json.loads((SHORT_SESSION / "session.json").read_text())
    for key, value in changes.items():
        obj = m
        *path, last = key.split(".")
        for k in path:
            obj = obj[k]
        obj[last] = value
    return json.dumps(m).encode()


def _cases(tmp: Path) -> list[tuple[str, list[str], int, list[str]]]:
    """(case id, command line, exit status, fragments the error line must contain)."""
    runs = tmp / "runs"
    runs.mkdir()

    def run_file(name, meta_fn=None, cols_fn=None, stale=False):
        return str(_rewrite(FULL_RUN, runs / name, meta_fn, cols_fn, stale=stale))

    def bump(cols):
        cols["u"][100] += 1e-3

    A, E, H = ["-m", "analysis"], ["-m", "experiment"], ["-m", "hoid"]
    data = ExitCode.DATA
    sess = ["session", "--subject", "S01", "--input", "virtual", "--fast", "--quiet",
            "--data-dir", str(tmp / "d")]
    recover_dir = tmp / "rec"
    for subj in ("S01", "S02"):
        (recover_dir / subj).mkdir(parents=True)
    (recover_dir / "S01" / ".S01_SI-td_train_r001.parquet.journal.arrows").write_bytes(
        b"\x00garbage, not an Arrow stream")
    # S02: a good journal of a run killed mid-way (150 rows of 300)
    good = rf.read_run(SHORT_SESSION / "S01_SI-td_train_r002.parquet")
    j = rf.Journal(rf.journal_path(recover_dir / "S02" / "S02_SI-td_train_r002.parquet"),
                   {**good.meta, "subject": "S02"}, batch_rows=50)
    j.append_block({c: v[:150] for c, v in good.columns.items()})
    j.close()
    freq = tmp / "freq.parquet"
    pq.write_table(pa.table({"k": [1]}).replace_schema_metadata(
        {b"hoid.frequency_data": b"[1, 2, 3]"}), freq)

    imp = tmp / "imp"
    imp.mkdir()
    (imp / "c.csv").write_text("# exported by the lab's logger\nt,ft,x,u\n0,0,0,0\n")
    obj = np.empty(2, dtype=object)
    obj[0], obj[1] = np.zeros(3), np.zeros(4)
    np.savez(imp / "o.npz", ft=obj)
    head = ('subject = "P1"\nfs = 60.0\nmeasurement = 10.0\nplant = { kind = "SI", gain = 1.0 }\n'
            '[forcing.target]\nharmonics = [1]\namplitudes = [1.0]\n')
    cols = '[columns]\nf_t = "ft"\nx = "x"\nu = "u"\n'
    run = '[[runs]]\nfile = "{}"\ncondition = "A"\n'
    (imp / "sig.toml").write_text(head + cols + 'w = "u"\n' + run.format("c.csv"))
    (imp / "com.toml").write_text(head + cols + run.format("c.csv"))
    (imp / "pkl.toml").write_text(head + cols + run.format("o.npz"))

    return [
        # --- analysis import: mappings and recordings as other labs publish them
        ("import-unknown-signal", A + ["import", str(imp / "sig.toml"), "--out", str(tmp / "i1")], data,
         ["sig.toml", "columns.w = 'u'", "allowed signals: f_t, f_d, x, u, e"]),
        ("import-comment-lines", A + ["import", str(imp / "com.toml"), "--out", str(tmp / "i2")], data,
         ["c.csv", "cannot read as a table", 'format.comment = "#"']),
        ("import-npz-pickles", A + ["import", str(imp / "pkl.toml"), "--out", str(tmp / "i3")], data,
         ["o.npz", "object arrays", "allow_pickle = true"]),
        # --- analysis run: run metadata
        ("meta-not-object", A + ["run", run_file("m1.parquet", lambda m: [m])], data,
         ["m1.parquet", "run metadata is a JSON list, not an object"]),
        ("fs-as-string", A + ["run", run_file("m2.parquet", _set(fs="100.0"))], data,
         ["m2.parquet", "fs = '100.0'", "not a string"]),
        ("run-in-negative", A + ["run", run_file("m4.parquet", _set(run_in=-2.0))], data,
         ["m4.parquet", "run_in = -2.0", ">= 0"]),
        ("duration-negative", A + ["run", run_file("m5.parquet", _set(duration=-32.0))], data,
         ["m5.parquet", "duration = -32.0", ">= 0"]),
        ("format-wrong", A + ["run", run_file("m6.parquet", _set(format="manctl-rnu"))], data,
         ["m6.parquet", "format = 'manctl-rnu'", "'manctl-run'"]),
        ("checksum-mismatch", A + ["run", run_file("m9.parquet", cols_fn=bump, stale=True)], data,
         ["m9.parquet", "data checksum mismatch"]),
        ("name-over-255-bytes", A + ["run", str(runs / ("x" * 300 + ".parquet"))], data,
         ["xxxx", "file name too long", "255 bytes"]),
        # --- analysis subject / batch
        ("manifest-not-utf8", A + ["subject", str(_session_copy(tmp, "u8", b'{"format": "\xff"}')
                                              / "S01"), "--out", str(tmp / "o1")], data,
         ["session.json", "not UTF-8"]),
        ("manifest-structure", A + ["subject", str(_session_copy(tmp, "st", _manifest(runs={}))
                                               / "S01"), "--out", str(tmp / "o2")], data,
         ["session.json", "key runs = {}", "a list"]),
        ("scheduler-unreachable", A + ["batch", str(V1), "--out", str(tmp / "o3"),
                                       "--scheduler", "tcp://127.0.0.1:9"], data,
         ["--scheduler 'tcp://127.0.0.1:9'", "no Dask scheduler reachable"]),
        ("scheduler-not-address", A + ["batch", str(V1), "--out", str(tmp / "o4"),
                                       "--scheduler", "tcp://:x"], ExitCode.USAGE,
         ["--scheduler 'tcp://:x' is not an address", "tls://HOST:PORT"]),
        # --- experiment session: protocol values, ids, resume
        ("gain-abc", E + sess + ["--protocol", str(_protocol(
            tmp, "gain", "gain = 1.5", 'gain = "abc"'))], data,
         ["gain.toml", "conditions[0].plant", "gain = 'abc'", "finite number"]),
        ("duration-1e12", E + sess + ["--protocol", str(_protocol(
            tmp, "dur", "duration = 32.0", "duration = 1e12"))], data,
         ["dur.toml", "timing.duration", "3600"]),
        ("measurement-1e12", E + sess + ["--protocol", "smoke", "--measurement", "1e12"],
         ExitCode.USAGE, ["--measurement 1000000000000.0", "0.01 to 3600 s"]),
        ("condition-id-slash", E + sess + ["--protocol", str(_protocol(
            tmp, "cid", 'id = "SI-td"', 'id = "../SI"'))], data,
         ["cid.toml", "conditions[0].id", "'../SI'", "letters, digits"]),
        ("subject-dot", E + ["session", "--protocol", "smoke", "--subject", ".1", "--input",
                             "virtual", "--fast", "--data-dir", str(tmp / "d")], ExitCode.USAGE,
         ["--subject", "'.1' is not a valid subject id"]),
        ("resume-not-utf8", E + ["session", "--protocol", "smoke", "--subject", "S01", "--input",
                                 "virtual", "--fast", "--resume", "--data-dir",
                                 str(_session_copy(tmp, "r1", b"\xfe\xff{}"))], data,
         ["session.json", "not UTF-8"]),
        ("resume-structure", E + ["session", "--protocol", "smoke", "--subject", "S01",
                                  "--input", "virtual", "--fast", "--resume", "--data-dir",
                                  str(_session_copy(tmp, "r2", _manifest(**{"plan.order": "SI-td"})))],
         data, ["session.json", "plan.order = 'SI-td'", "list of condition ids"]),
        # --- experiment replay / recover
        ("replay-no-plant", E + ["replay", run_file("p1.parquet", _set(plant=None))], data,
         ["p1.parquet", "plant is missing"]),
        ("replay-checksum", E + ["replay", run_file("p2.parquet", cols_fn=bump, stale=True)], data,
         ["p2.parquet", "data checksum mismatch"]),
        ("recover-one-bad-journal", E + ["recover", str(recover_dir)], data,
         ["failed:", "S01_SI-td_train_r001", "no readable header"]),
        # --- hoid identify
        ("freqdata-meta-not-object", H + ["identify", str(freq)], data,
         ["freq.parquet", "JSON list", "one JSON object"]),
    ]


def _run(argv: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *argv], cwd=ROOT, env=ENV, capture_output=True,
                          text=True, timeout=180)


@pytest.mark.slow
def test_bad_input_corpus(tmp_path):
    cases = _cases(tmp_path)
    # the command lines are independent: run them side by side (each is ~1-2 s of imports)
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
    # recover went on past the unreadable journal: the other subject's run is back
    rec = tmp_path / "rec"
    run = rf.read_run(rec / "S02" / "S02_SI-td_train_r002.parquet")
    assert run.status == "partial" and len(run) == 150
    assert (rec / "S01" / ".S01_SI-td_train_r001.parquet.journal.arrows").exists()  # kept
    # nothing was created by the refused sessions
    assert not (tmp_path / "d").exists()


@pytest.mark.slow
def test_closed_output_pipe_ends_quietly(tmp_path):
    # `analysis run FILE | head`: the reader goes away before the output is written
    cmd = f"{sys.executable} -m analysis run {FULL_RUN} | true"
    out = subprocess.run(["bash", "-c", f"set -o pipefail; {cmd}"], cwd=ROOT, env=ENV,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == ExitCode.OK and out.stderr == "", out.stderr


def test_v1_corpus_reads_forever(tmp_path):
    """Run files of format version 1 (no checksum), written by the version-1 writer, are
    read by the reader, the analysis loader and replay."""
    from analysis.loading import load_run
    from experiment.replay import replay_run

    files = sorted(V1.glob("*/*.parquet"))
    assert len(files) == 9
    for p in files:
        run = rf.read_run(p)
        assert run.meta["format_version"] == 1 and run.checksum == "none"
        assert run.meta["n_samples"] == len(run) and run.status == "complete"
        assert replay_run(p).ok and replay_run(p).checksum == "none"
    m = load_run(FULL_RUN)
    assert m.measurement == 30.0 and m.signals["u"].size == 3200
    # re-filing or copying a v1 run writes version 2 with its checksum, same samples
    old = rf.read_run(FULL_RUN)
    new = rf.read_run(rf.write_run(tmp_path / FULL_RUN.name, old.columns, old.meta))
    assert new.meta["format_version"] == rf.FORMAT_VERSION == 2 and new.checksum == "ok"
    assert all(np.array_equal(old[c], new[c]) for c in rf.COLUMN_NAMES)
