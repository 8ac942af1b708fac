"""A full or read-only disk, on a real 1 MiB tmpfs: the first failed journal write raises
an error naming the journal, what was fsynced stays recoverable, no temporary file is
left, and the command lines end in one line with exit status 6 (output not writable)."""

from __future__ import annotations

import errno
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from experiment import runfile as rf
from hoid.exitcodes import ExitCode

ROOT = Path(__file__).resolve().parents[1]
V1 = ROOT / "tests" / "data" / "runfile_v1"
ENV = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy",
       "PYGAME_HIDE_SUPPORT_PROMPT": "1", "PYTHONPATH": str(ROOT)}


@pytest.fixture
def small_fs(tmp_path):
    """A 1 MiB tmpfs mounted for the test (needs root and mount rights)."""
    mnt = tmp_path / "fs"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mnt)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({(r.stderr or r.stdout).strip()}); the "
                    "full-disk tests need root and mount rights")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def _fill(fs: Path, leave: int) -> Path:
    """Fill ``fs`` until only about ``leave`` bytes are free; returns the filler file."""
    filler = fs / "filler"
    st = os.statvfs(fs)
    with open(filler, "wb") as f:
        f.write(b"\0" * max(0, st.f_bavail * st.f_frsize - leave))
    return filler


def _temp_files(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if ".tmp" in p.name]


def _columns(n: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(1)
    cols = {c: rng.standard_normal(n) for c in rf.COLUMN_NAMES}
    cols["k"] = np.arange(n)
    cols["t"] = cols["k"] / 100.0
    cols["lateness"] = np.zeros(n)
    cols["t_wall"] = cols["t"].copy()
    return cols


_META = {"subject": "S01", "session": "s", "run_index": 1, "phase": "training",
         "status": "complete", "fs": 100.0, "run_in": 2.0, "measurement": 30.0,
         "duration": 32.0, "condition": {"name": "SI-td", "index": 0}}


def test_journal_write_failure_is_immediate_and_recoverable(small_fs):
    folder = small_fs / "S01"
    folder.mkdir()
    run_path = folder / "S01_SI-td_train_r001.parquet"
    jp = rf.journal_path(run_path)
    j = rf.Journal(jp, _META, batch_rows=100)
    filler = _fill(small_fs, 40_000)  # room for a few 100-row batches (~8 kB each)
    cols = _columns(3200)
    appended = 0
    with pytest.raises(rf.JournalWriteError) as err:
        for i in range(0, 3200, 100):
            j.append_block({c: v[i:i + 100] for c, v in cols.items()})
            appended += 100
    exc = err.value
    # the first failed batch raised: everything before it is on disk, fsynced
    assert exc.path == jp and exc.rows_saved == appended == j.rows_written > 0
    assert str(jp) in str(exc) and "No space left" in str(exc) and "recover" in str(exc)
    assert exc.rows_saved < 3200
    # nothing more is written to a failed journal; closing reports the failure again
    with pytest.raises(rf.JournalWriteError):
        j.append_block({c: v[:100] for c, v in cols.items()})
    with pytest.raises(rf.JournalWriteError):
        j.close()
    filler.unlink()  # the researcher frees space
    path, what = rf.recover_journal(jp)
    run = rf.read_run(path)
    assert what == "recovered" and run.status == "partial" and len(run) == exc.rows_saved
    for c in rf.COLUMN_NAMES:
        assert np.array_equal(run[c], cols[c][:exc.rows_saved])
    assert not _temp_files(folder) and not jp.exists()


def test_journal_that_cannot_be_created_names_the_file(small_fs):
    folder = small_fs / "S01"
    folder.mkdir()
    _fill(small_fs, 0)
    jp = rf.journal_path(folder / "S01_SI-td_train_r001.parquet")
    with pytest.raises(rf.JournalWriteError, match="cannot create the run's journal"):
        rf.Journal(jp, _META, batch_rows=100)
    assert not jp.exists() and not _temp_files(folder)


def test_write_run_on_full_disk_leaves_no_temporary_file(small_fs):
    _fill(small_fs, 4096)
    p = small_fs / "S01_SI-td_train_r001.parquet"
    with pytest.raises(OSError) as err:
        rf.write_run(p, _columns(3200), _META)
    assert err.value.errno == errno.ENOSPC
    assert not p.exists() and not _temp_files(small_fs)


def test_temporary_files_of_dead_processes_are_cleaned(tmp_path):
    subj = tmp_path / "S01"
    subj.mkdir()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    stale = [subj / f".S01_SI-td_train_r001.parquet.tmp-{dead}",
             subj / f".S01_SI-td_train_r002.parquet.journal.arrows.tmp-{dead}"]
    old_manifest_tmp = subj / ".session.json.k2j3h4.tmp"
    live = subj / f".S01_SI-td_train_r003.parquet.tmp-{os.getppid()}"  # a running process
    for p in [*stale, old_manifest_tmp, live]:
        p.write_bytes(b"")
    os.utime(old_manifest_tmp, (1e9, 1e9))  # long ago
    keep = subj / "S01_SI-td_train_r004.parquet"
    keep.write_bytes(b"x")
    assert sorted(rf.clean_temp_files(tmp_path)) == sorted([*stale, old_manifest_tmp])
    assert live.exists() and keep.exists() and not any(p.exists() for p in stale)


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], cwd=ROOT, env=ENV, capture_output=True,
                          text=True, timeout=180)


def _one_line(out: subprocess.CompletedProcess) -> str:
    # progress lines ("condition 1/2 ...") may precede it; the error is one line, the last
    lines = out.stderr.strip().splitlines()
    errors = [ln for ln in lines if ": error: " in ln]
    assert "Traceback" not in out.stderr and len(errors) == 1 and lines[-1] == errors[0], out.stderr
    return errors[0]


@pytest.mark.slow
def test_session_on_full_disk_stops_with_one_line_and_recovers(small_fs):
    data = small_fs / "data"
    _fill(small_fs, 120_000)  # the manifest fits, a 20 s journal batch (~160 kB) does not
    out = _cli("-m", "experiment", "session", "--protocol", "smoke", "--subject", "S01",
               "--input", "virtual", "--fast", "--quiet", "--data-dir", str(data))
    err = _one_line(out)
    assert out.returncode == ExitCode.IO, out.stderr
    assert ".journal.arrows" in err and "No space left" in err
    assert err.count(".journal.arrows") == 1, err  # the journal named once
    assert not _temp_files(data)
    (small_fs / "filler").unlink()
    out = _cli("-m", "experiment", "recover", str(data))
    assert out.returncode == ExitCode.OK, out.stdout + out.stderr
    assert not rf.find_journals(data) and not _temp_files(data)


@pytest.mark.slow
def test_analysis_out_full_or_read_only_is_status_6(small_fs):
    subject = V1 / "S02"
    _fill(small_fs, 0)
    out = _cli("-m", "analysis", "subject", str(subject), "--out", str(small_fs / "o"),
               "--methods", "none", "--no-report")
    err = _one_line(out)
    assert out.returncode == ExitCode.IO and str(small_fs) in err and "No space left" in err
    assert not _temp_files(small_fs)
    (small_fs / "filler").unlink()
    subprocess.run(["mount", "-o", "remount,ro", str(small_fs)], check=True)
    out = _cli("-m", "analysis", "subject", str(subject), "--out", str(small_fs / "o"),
               "--methods", "none", "--no-report")
    err = _one_line(out)
    assert out.returncode == ExitCode.IO and "Read-only file system" in err
    shutil.rmtree(small_fs / "o", ignore_errors=True)
