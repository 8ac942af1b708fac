"""One writer per subject, for imports: ``analysis import`` takes the subject folder's
lock (experiment.runfile.lock, the one sessions, ``--resume`` and ``recover`` take), is
refused in one line naming the holder (exit status 6) while another process holds it,
works once the holder has ended, and takes over the lock of a holder that died.  A dry
run takes no lock and writes nothing, but says that the folder is in use."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from experiment.runfile.lock import LOCK_NAME, lock_holder
from hoid.exitcodes import ExitCode

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "SDL_VIDEODRIVER": "dummy",
       "PYGAME_HIDE_SUPPORT_PROMPT": "1"}
# holds the lock until its stdin closes (then releases it), or until it is killed
HOLD = ("import sys\n"
        "from experiment.runfile.lock import SubjectLock\n"
        "lock = SubjectLock(sys.argv[1], command='experiment session').acquire()\n"
        "print('held', flush=True)\n"
        "sys.stdin.read()\n"
        "lock.release()\n")
FS, T = 50.0, 4.0       # Hz, s: 200 samples, a recording that imports in well under a second


def _mapping(d: Path, runs: int = 1) -> Path:
    """A one-subject mapping (subject P1, plant 1/s) of a two-sine recording."""
    d.mkdir(parents=True, exist_ok=True)
    t = np.arange(int(FS * T)) / FS
    ft = np.sin(2 * np.pi * t / T) + 0.5 * np.sin(2 * np.pi * 3 * t / T + 0.3)
    x = 0.8 * np.roll(ft, 3)
    u = np.gradient(x) * FS
    (d / "rec.csv").write_text("ft,x,u\n" + "".join(f"{a:.9g},{b:.9g},{c:.9g}\n"
                                                    for a, b, c in zip(ft, x, u)))
    m = d / "map.toml"
    m.write_text('subject = "P1"\nfs = 50.0\nmeasurement = 4.0\nplant = { kind = "SI", gain = 1.0 }\n'
                 '[columns]\nf_t = "ft"\nx = "x"\nu = "u"\n'
                 '[forcing.target]\nharmonics = [1, 3]\namplitudes = [1.0, 0.5]\nphases = [0.0, 0.3]\n'
                 + '[[runs]]\nfile = "rec.csv"\ncondition = "A"\n' * runs)
    return m


def _holder(folder: Path) -> subprocess.Popen:
    p = subprocess.Popen([sys.executable, "-c", HOLD, str(folder)], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=True, env=ENV)
    assert p.stdout.readline().strip() == "held"
    return p


def _end(p: subprocess.Popen, *, kill: bool = False) -> None:
    if kill:
        p.send_signal(signal.SIGKILL)
    p.stdin.close()
    p.wait(30)
    p.stdout.close()


def _import(mapping: Path, data: Path, *extra: str) -> subprocess.CompletedProcess:
    """The import as typed, in its own process."""
    return subprocess.run([sys.executable, "-m", "analysis", "import", str(mapping), "--out",
                           str(data), *extra], cwd=ROOT, env=ENV, capture_output=True, text=True,
                          timeout=120)


def _main(capsys, mapping: Path, data: Path, *extra: str) -> tuple[int, str, str]:
    """The import through the command line's entry point in this process (faster)."""
    from analysis.__main__ import main

    capsys.readouterr()
    rc = main(["import", str(mapping), "--out", str(data), *extra])
    out = capsys.readouterr()
    return rc, out.out, out.err


def _tree(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_import_into_a_folder_in_use_is_refused_and_works_after(tmp_path, capsys):
    mapping, data = _mapping(tmp_path / "lab"), tmp_path / "data"
    folder = data / "P1"
    p = _holder(folder)
    try:
        before = _tree(folder)
        assert list(before) == [LOCK_NAME]
        out = _import(mapping, data)
        err = out.stderr.strip()
        assert out.returncode == ExitCode.IO, out.stderr
        assert len(err.splitlines()) == 1 and "Traceback" not in out.stderr, out.stderr
        for frag in (str(folder), f"in use by pid {p.pid} on host", "experiment session, since",
                     "one session, resume, recover or import per subject at a time"):
            assert frag in err, (frag, err)
        assert out.stdout == ""
        assert _tree(folder) == before                  # nothing written, the record kept
        # a dry run needs no lock and writes nothing, but does not pass the folder in use
        # off as free: its last line names the holder
        rc, stdout, _ = _main(capsys, mapping, data, "--dry-run")
        assert rc == ExitCode.OK
        last = stdout.strip().splitlines()[-1]
        assert "1 run files would be written" in last and "(dry run: nothing written)" in last
        assert f"is in use by pid {p.pid} on host" in last, last
        assert "importing now would be refused (exit status 6)" in last, last
        assert _tree(folder) == before
    finally:
        _end(p)
    # the holder released the lock as it ended: the import goes through, silently
    rc, stdout, stderr = _main(capsys, mapping, data)
    assert rc == ExitCode.OK, stderr
    assert stderr == "" and stdout.startswith("P1: 1 run files added")
    assert sorted(_tree(folder)) == [LOCK_NAME, "P1_A_meas_r001.parquet", "session.json"]
    assert (folder / LOCK_NAME).read_bytes() == b"" and lock_holder(folder) is None
    rc, stdout, _ = _main(capsys, mapping, data, "--dry-run")
    assert rc == ExitCode.OK and "in use" not in stdout, stdout


def test_import_takes_over_the_lock_of_a_dead_holder(tmp_path, capsys):
    mapping, data = _mapping(tmp_path / "lab"), tmp_path / "data"
    folder = data / "P1"
    p = _holder(folder)
    _end(p, kill=True)                  # died holding the lock: its record stays behind
    rec = json.loads((folder / LOCK_NAME).read_text())
    assert rec["pid"] == p.pid and rec["command"] == "experiment session"
    assert lock_holder(folder) is None  # ... but the operating system released the lock
    rc, _, stderr = _main(capsys, mapping, data)
    assert rc == ExitCode.OK, stderr
    assert stderr.strip() == (f"{folder}: took over the session lock left by pid {p.pid} "
                              f"on host {rec['host']} (experiment session, since "
                              f"{rec['started_utc']}), which ended without releasing it")
    assert (folder / "P1_A_meas_r001.parquet").is_file()
    assert (folder / LOCK_NAME).read_bytes() == b""


def test_import_holds_the_lock_while_it_writes(tmp_path):
    """While the import writes (here: as it reports a skipped duplicate, between numbering
    and the first run file), the folder's lock is the import's, and ``recover`` of that
    folder is refused."""
    from analysis.importing import import_recordings

    data = tmp_path / "data"
    seen = []

    def report(line):
        holder = lock_holder(data / "P1")
        rec = subprocess.run([sys.executable, "-m", "experiment", "recover", str(data / "P1")],
                             cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=120)
        seen.append((line, holder, rec))

    res = import_recordings(_mapping(tmp_path / "lab", runs=2), data, report=report)
    assert [p.name for p in res.written] == ["P1_A_meas_r001.parquet"] and len(res.skipped) == 1
    (line, holder, rec), = seen
    assert line.startswith("skipped: ") and "already imported as P1_A_meas_r001.parquet" in line
    assert holder["pid"] == os.getpid() and holder["command"] == "analysis import"
    assert rec.returncode == ExitCode.IO, rec.stderr
    assert f"in use by pid {os.getpid()}" in rec.stderr and "analysis import" in rec.stderr
    assert lock_holder(data / "P1") is None             # released when the import returned


def test_refused_import_into_a_new_folder_leaves_nothing(tmp_path, capsys):
    # a duplicate within the mapping under on_duplicate = "refuse": the refusal happens
    # under the lock of a folder the import created; the folders go again
    rc, _, stderr = _main(capsys, _mapping(tmp_path / "lab", runs=2), tmp_path / "data",
                          "--on-duplicate", "refuse")
    assert rc == ExitCode.DATA and "nothing written" in stderr, stderr
    assert not (tmp_path / "data").exists()


@pytest.mark.slow
def test_import_beside_a_running_session_is_refused(tmp_path):
    """A real session recording into the subject folder: the import is refused and the
    folder is left as the session has it; once the session has stopped, the import adds
    its run after the session's runs."""
    from experiment import runfile as rf
    from tests.test_hardening_lock_session import _journal, _start, _stop

    mapping = _mapping(tmp_path / "lab")
    mapping.write_text(mapping.read_text().replace('subject = "P1"', 'subject = "S11"'))
    data = tmp_path / "data"
    subj = data / "S11"
    proc = _start(data, "S11")
    try:
        j = _journal(subj, proc)
        manifest = (subj / "session.json").read_bytes()
        names = sorted(p.name for p in subj.iterdir())
        out = _import(mapping, data)
        err = out.stderr.strip()
        assert out.returncode == ExitCode.IO and len(err.splitlines()) == 1, out.stderr
        assert f"in use by pid {proc.pid} on host" in err and "experiment session" in err, err
        assert (subj / "session.json").read_bytes() == manifest
        assert sorted(p.name for p in subj.iterdir()) == names       # no run file added
        assert j.exists() and not rf.run_path_of_journal(j).exists()  # the live run untouched
    finally:
        rc, err = _stop(proc)
    assert rc == ExitCode.RESUMABLE, err
    runs = json.loads((subj / "session.json").read_text())["runs"]
    out = _import(mapping, data)
    assert out.returncode == ExitCode.OK, out.stderr
    after = json.loads((subj / "session.json").read_text())["runs"]
    assert after[:len(runs)] == runs                                   # the session's runs stay
    new, = after[len(runs):]
    assert new["run_index"] == max(r["run_index"] for r in runs) + 1
    assert (subj / new["file"]).is_file()
