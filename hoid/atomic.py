"""Crash-safe file writes, and files that are never opened through a link.

One implementation for every output of the suite (frequency data, run files, session
manifests, study checkpoints): a reader sees either the old complete file or the new
complete file, never a torn one, even after a crash or power loss.

Every file the suite creates is created new (``O_CREAT | O_EXCL | O_NOFOLLOW``) under a
random name that nobody can guess beforehand (:func:`temp_file`), so a symbolic link
planted in a shared data folder can never redirect a write to another file: the
creation fails instead of following the link.  Files of a data folder are opened for
reading with :func:`open_regular`, which refuses links, FIFOs and devices, and a file
about to be replaced is first checked not to be a link (:func:`check_not_link`).
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
import stat
from pathlib import Path
from typing import IO, Iterator

from hoid.errors import DataError, OutputError

__all__ = ["fsync_dir", "atomic_file", "atomic_write_bytes", "atomic_write_text",
           "open_new", "temp_file", "check_not_link", "open_regular", "link_no_clobber",
           "TEMP_SUFFIX"]

#: every temporary file is ``.<final name>.<random hex>.tmp`` next to its final name
TEMP_SUFFIX = ".tmp"

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_CLOEXEC = getattr(os, "O_CLOEXEC", 0)
_NONBLOCK = getattr(os, "O_NONBLOCK", 0)


def fsync_dir(path: str | os.PathLike) -> None:
    """fsync a directory so that a rename or new link in it survives a crash."""
    try:
        fd = os.open(path, os.O_RDONLY | _NOFOLLOW)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:  # some file systems refuse fsync on directories
        pass
    finally:
        os.close(fd)


def open_new(path: str | os.PathLike, *, mode: int = 0o666, read: bool = False) -> int:
    """Create ``path`` and open it for writing; a file descriptor.

    ``O_CREAT | O_EXCL | O_NOFOLLOW``: fails with :class:`FileExistsError` when anything
    (a file, a link, a FIFO) already has the name, so an existing file is never opened
    and a link is never followed.  ``mode`` is reduced by the umask (``0o666`` gives the
    usual ``rw-r--r--``).
    """
    flags = (os.O_RDWR if read else os.O_WRONLY) | os.O_CREAT | os.O_EXCL | _NOFOLLOW | _CLOEXEC
    return os.open(path, flags, mode)


def temp_file(final: str | os.PathLike, *, mode: int = 0o666) -> tuple[int, Path]:
    """A new temporary file next to ``final``, under a random name; ``(fd, path)``.

    The name is ``.<final name>.<32 random hex digits>.tmp`` (see :data:`TEMP_SUFFIX`):
    unpredictable, so nobody can plant a link under it beforehand, and created with
    :func:`open_new`, so even a lucky guess only makes the creation fail and retry.
    """
    final = Path(final)
    for _ in range(100):
        tmp = final.with_name(f".{final.name}.{secrets.token_hex(16)}{TEMP_SUFFIX}")
        try:
            return open_new(tmp, mode=mode), tmp
        except FileExistsError:
            continue
        except OSError as exc:  # name the file being written, not its temporary name
            raise OSError(exc.errno, exc.strerror, str(final)) from None
    raise OutputError(f"{final.parent}: cannot create a temporary file for {final.name} "
                      "(every random name taken); allowed: a folder nobody else writes in")


def check_not_link(path: str | os.PathLike, what: str = "file", *,
                   error: type[Exception] = DataError) -> Path:
    """Return ``path`` if it is not a symbolic link (it may not exist), else raise
    ``error`` (:class:`~hoid.errors.DataError`) naming it."""
    path = Path(path)
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return path
    if stat.S_ISLNK(st.st_mode):
        raise error(f"{path}: the {what} is a symbolic link; files of a data folder "
                        "are never read or replaced through a link; allowed: a regular file")
    return path


def open_regular(path: str | os.PathLike, what: str = "file", *,
                 error: type[Exception] = DataError) -> IO[bytes]:
    """Open an existing regular file for binary reading, never through a link.

    Links are refused (``O_NOFOLLOW``), and so are FIFOs, sockets and devices (opened
    non-blocking, checked with ``fstat``, so a FIFO named like a data file cannot hang
    the reader).

    Raises
    ------
    DataError
        ``path`` is a link or not a regular file (or ``error``).
    OSError
        ``path`` does not exist or cannot be read.
    """
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | _NOFOLLOW | _NONBLOCK | _CLOEXEC)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            check_not_link(path, what, error=error)
        raise
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise error(f"{path}: the {what} is not a regular file (a FIFO, socket or "
                            "device); allowed: a regular file")
        if _NONBLOCK:
            os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def link_no_clobber(tmp: str | os.PathLike, final: str | os.PathLike) -> None:
    """Give the file ``tmp`` the name ``final`` atomically, refusing if ``final`` exists
    (a file or a link: nothing is ever replaced); ``tmp`` is removed in every case.

    A hard link fails with :class:`FileExistsError` when the name is taken, which makes
    the check and the move one atomic step (a link planted at ``final`` is not followed:
    ``link`` never follows its target name).  Where hard links are not supported the
    check ``lexists`` is followed by ``os.replace``.

    Raises
    ------
    FileExistsError
        ``final`` exists.
    """
    tmp, final = Path(tmp), Path(final)
    try:
        os.link(tmp, final, follow_symlinks=False)
    except FileExistsError:
        os.unlink(tmp)
        raise FileExistsError(errno.EEXIST, "exists; never overwritten", str(final)) from None
    except OSError:
        if os.path.lexists(final):
            os.unlink(tmp)
            raise FileExistsError(errno.EEXIST, "exists; never overwritten",
                                  str(final)) from None
        os.replace(tmp, final)
    else:
        os.unlink(tmp)
    fsync_dir(final.parent)


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike, *, overwrite: bool = True) -> Iterator[IO[bytes]]:
    """Open a temporary file next to ``path`` for binary writing; on success fsync it and
    move it to ``path`` atomically.  On an exception the temporary file is removed and
    ``path`` is untouched.  ``overwrite=False`` refuses an existing ``path`` (atomically:
    the move is then :func:`link_no_clobber`).

    The temporary file comes from :func:`temp_file`; a ``path`` that is a symbolic link
    is refused (:class:`~hoid.errors.DataError`), never written through.
    """
    path = Path(path)
    check_not_link(path)
    if not overwrite and os.path.lexists(path):
        raise FileExistsError(f"{path} exists; it is never overwritten")
    fd, tmp = temp_file(path)
    try:
        with os.fdopen(fd, "wb") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        check_not_link(path)  # planted while the new file was written
        if overwrite:
            os.replace(tmp, path)  # rename() replaces a name, never follows it
        else:
            try:
                link_no_clobber(tmp, path)
            except FileExistsError:
                raise FileExistsError(f"{path} exists; it is never overwritten") from None
    except BaseException as exc:
        if os.path.lexists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError) and exc.filename is None and exc.errno is not None:
            # a failed write or flush names no file: name the one being written
            raise OSError(exc.errno, exc.strerror, str(path)) from exc
        raise
    fsync_dir(path.parent)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_file(path) as fh:
        fh.write(data)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))
