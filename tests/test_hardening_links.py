"""No file of a data folder is opened through a link: a symbolic link planted under the
name of a run file, a journal, a session manifest or any of their temporary files never
redirects a write (the file it points to stays byte for byte as it was), and a reader
refuses links and FIFOs instead of following or waiting on them."""

from __future__ import annotations

import os
import stat
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from experiment import runfile as rf
from hoid.atomic import atomic_write_text, open_new, temp_file
from hoid.errors import DataError
from tests.experiment.test_runfile import _cols, _meta

VICTIM_BYTES = b"a file of somebody else; never to be written by a session\n"


@pytest.fixture()
def victim(tmp_path):
    v = tmp_path / "elsewhere" / "victim.txt"
    v.parent.mkdir()
    v.write_bytes(VICTIM_BYTES)
    return v


def _intact(victim: Path) -> None:
    assert victim.read_bytes() == VICTIM_BYTES and not victim.is_symlink()


def _plant_old_names(final: Path, victim: Path) -> list[Path]:
    """Links at every name a writer used to take for its temporary file (the pid-named
    ``.<name>.tmp-<pid>``, also the header's ``<name>.tmp-<pid>``)."""
    names = [final.with_name(f".{final.name}.tmp-{os.getpid()}"),
             final.with_name(f"{final.name}.tmp-{os.getpid()}")]
    for n in names:
        n.symlink_to(victim)
    return names


def test_run_file_writer_never_writes_through_a_link(tmp_path, victim):
    d = tmp_path / "S01"
    d.mkdir()
    final = d / rf.run_filename("S01", "SI-ft", "training", 1)
    _plant_old_names(final, victim)
    rf.write_run(final, _cols(200), _meta())
    _intact(victim)
    assert final.is_file() and not final.is_symlink()
    assert rf.read_run(final).meta["subject"] == "S01"
    # a link under the final name: refused, the victim is not touched
    final2 = d / rf.run_filename("S01", "SI-ft", "training", 2)
    final2.symlink_to(victim)
    with pytest.raises(rf.RunFileError, match="the run file is a symbolic link"):
        rf.write_run(final2, _cols(200), _meta(run_index=2))
    _intact(victim)
    # a dangling link (its target does not exist yet) is not followed either
    final3 = d / rf.run_filename("S01", "SI-ft", "training", 3)
    final3.symlink_to(tmp_path / "elsewhere" / "new.txt")
    with pytest.raises(rf.RunFileError, match="symbolic link"):
        rf.write_run(final3, _cols(200), _meta(run_index=3))
    assert not (tmp_path / "elsewhere" / "new.txt").exists()
    # a reader refuses a run file that is a link (it may point anywhere)
    with pytest.raises(rf.RunFileError, match="symbolic link"):
        rf.read_run(final2)
    leftovers = [p.name for p in d.iterdir() if p.name.endswith(".tmp") and not p.is_symlink()]
    assert leftovers == []


def test_journal_never_writes_through_a_link(tmp_path, victim):
    d = tmp_path / "S01"
    d.mkdir()
    final = d / rf.run_filename("S01", "SI-ft", "training", 1)
    jpath = rf.journal_path(final)
    _plant_old_names(jpath, victim)
    j = rf.Journal(jpath, _meta(), batch_rows=50)
    cols = _cols(120)
    for i in range(120):
        j.append([cols[c][i] for c in rf.COLUMN_NAMES])
    j.close()
    _intact(victim)
    assert jpath.is_file() and not jpath.is_symlink()
    got, _ = rf.read_journal(jpath)
    assert np.array_equal(got["k"], np.arange(120))
    # a link under the journal's name: refused
    j2 = rf.journal_path(d / rf.run_filename("S01", "SI-ft", "training", 2))
    j2.symlink_to(victim)
    with pytest.raises(rf.RunFileError, match="the journal is a symbolic link"):
        rf.Journal(j2, _meta(run_index=2), batch_rows=50)
    with pytest.raises(rf.RunFileError, match="symbolic link"):
        rf.read_journal(j2)
    _intact(victim)


def test_a_fifo_named_like_a_journal_is_refused_not_waited_on(tmp_path):
    d = tmp_path / "S01"
    d.mkdir()
    fifo = rf.journal_path(d / rf.run_filename("S01", "SI-ft", "training", 1))
    os.mkfifo(fifo)
    done = []
    t = threading.Thread(target=lambda: done.append(pytest.raises(
        rf.RunFileError, rf.read_journal, fifo)), daemon=True)
    t0 = time.monotonic()
    t.start()
    t.join(30)  # a blocking open of a FIFO would wait here for ever
    assert done and "not a regular file" in str(done[0].value)
    assert time.monotonic() - t0 < 30


def test_session_manifest_is_never_read_or_replaced_through_a_link(tmp_path, victim):
    d = tmp_path / "S01"
    d.mkdir()
    man = d / rf.MANIFEST_NAME
    man.symlink_to(victim)
    with pytest.raises(DataError, match="symbolic link"):
        atomic_write_text(man, "{}")
    with pytest.raises(rf.ManifestError, match="symbolic link"):
        rf.read_manifest(man)
    _intact(victim)
    assert man.is_symlink()  # left as found, for the researcher to look at


def test_new_files_are_created_exclusively_and_readable_like_run_files(tmp_path, victim):
    link = tmp_path / "x"
    link.symlink_to(victim)
    with pytest.raises(FileExistsError):
        open_new(link)
    names = set()
    for _ in range(20):
        fd, p = temp_file(tmp_path / "session.json")
        os.close(fd)
        names.add(p.name)
        assert p.name.startswith(".session.json.") and p.name.endswith(".tmp")
    assert len(names) == 20  # random, not derived from the pid
    # the manifest gets the permissions of run files (umask applied), not 0600
    old = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "session.json", "{}")
        rf.write_run(tmp_path / rf.run_filename("S01", "SI-ft", "training", 1), _cols(50), _meta())
    finally:
        os.umask(old)
    modes = {stat.S_IMODE(p.stat().st_mode) for p in tmp_path.iterdir()
             if p.name in ("session.json", rf.run_filename("S01", "SI-ft", "training", 1))}
    assert modes == {0o644}
    _intact(victim)
