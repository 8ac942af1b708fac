"""Exception hierarchy of the suite, and how a command line reports them.

Every user mistake ends in one of these, with a message that names the file, key or
parameter, the value received and what is allowed.  :func:`cli_main` is the one place
the three command lines turn an exception into one line on stderr and an exit status of
:class:`hoid.exitcodes.ExitCode`.
"""

from __future__ import annotations

import argparse
import errno
import os
import sys
from typing import Any, Callable, Iterable

from hoid.exitcodes import ExitCode

__all__ = ["HoidError", "ParameterError", "DataError", "ProtocolError", "OutputError",
           "check_option", "check_range", "in_range", "exit_status", "error_line", "cli_main",
           "output_error", "ArgumentParser"]


class HoidError(ValueError):
    """Base class of all errors raised for bad input."""


class ParameterError(HoidError):
    """A model parameter, option or argument is out of its allowed range."""


class DataError(HoidError):
    """Input data (a file or an array) is malformed or inconsistent."""


class ProtocolError(HoidError):
    """An experiment protocol file is invalid."""


class OutputError(HoidError):
    """An output could not be written (disk full, read-only folder, I/O error)."""


def check_option(name: str, value: Any, allowed: Iterable[Any]) -> Any:
    """Return ``value`` if it is one of ``allowed``, else raise :class:`ParameterError`.

    Parameters
    ----------
    name : str
        Name of the option, used in the message.
    value : Any
        Value received.
    allowed : iterable
        The allowed values.
    """
    allowed = tuple(allowed)
    if value not in allowed:
        raise ParameterError(
            f"{name}={value!r} is not allowed; choose one of {', '.join(map(repr, allowed))}"
        )
    return value


def check_range(name: str, value: Any, lo: float, hi: float, unit: str = "", *,
                integer: bool = False) -> Any:
    """Return ``value`` if it is a finite number (an integer with ``integer``) in
    ``[lo, hi]``, else raise :class:`ParameterError` naming the allowed range."""
    import math

    kind = "an integer" if integer else "a number"
    ok = (isinstance(value, int) if integer else isinstance(value, (int, float))) \
        and not isinstance(value, bool) and math.isfinite(value) and lo <= value <= hi
    if not ok:
        raise ParameterError(f"{name} {value!r} is not allowed; allowed: {kind} from {lo:g} "
                             f"to {hi:g} {unit}".rstrip())
    return value


def in_range(name: str, lo: float, hi: float, unit: str = "", *,
             integer: bool = False) -> Callable[[str], Any]:
    """An ``argparse`` ``type=`` that parses a number and applies :func:`check_range`
    (a value out of range is a usage error, exit status 2, in one line)."""
    def parse(text: str) -> Any:
        try:
            value = int(text) if integer else float(text)
            return check_range(name, value, lo, hi, unit, integer=integer)
        except (ValueError, ParameterError) as exc:
            if isinstance(exc, ParameterError):
                raise argparse.ArgumentTypeError(str(exc)) from None
            kind = "an integer" if integer else "a number"
            raise argparse.ArgumentTypeError(
                f"{name} {text!r} is not allowed; allowed: {kind} from {lo:g} to {hi:g} "
                f"{unit}".rstrip()) from None

    parse.__name__ = name  # argparse names the type in some messages
    parse.integer = integer  # type: ignore[attr-defined]  # a count, for the CLI vocabulary checks
    return parse


class ArgumentParser(argparse.ArgumentParser):
    """:class:`argparse.ArgumentParser` whose refusal of a command line is one line on
    stderr (``PROG: error: …``, no usage block) and exit status 2 (``USAGE``), like every
    other refused input of the command lines."""

    def error(self, message: str):
        self.exit(ExitCode.USAGE, f"{self.prog}: error: {message}\n")


#: errors of writing (the output folder), as opposed to reading an input
_IO_ERRNOS = {errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EPERM, errno.EIO,
              getattr(errno, "EDQUOT", errno.ENOSPC), errno.EFBIG}


def exit_status(exc: BaseException) -> ExitCode:
    """Exit status of a command line that stopped with ``exc``.

    :class:`OutputError` and write failures (disk full, read-only, permission, I/O
    error) -> ``IO``; :class:`ParameterError` (a command-line value) -> ``USAGE``; other
    :class:`HoidError`, missing or unreadable inputs, over-long names and inputs too
    large for memory -> ``DATA``; Ctrl-C -> ``INTERRUPTED``; anything else ``INTERNAL``.
    """
    if isinstance(exc, KeyboardInterrupt):
        return ExitCode.INTERRUPTED
    if isinstance(exc, OutputError):
        return ExitCode.IO
    if isinstance(exc, ParameterError):
        return ExitCode.USAGE
    if isinstance(exc, (HoidError, MemoryError)):
        return ExitCode.DATA
    if isinstance(exc, OSError):
        return ExitCode.IO if exc.errno in _IO_ERRNOS else ExitCode.DATA
    return ExitCode.INTERNAL


def error_line(exc: BaseException) -> str:
    """One line that says what went wrong, naming the file where there is one."""
    if isinstance(exc, MemoryError):
        return ("not enough memory for the input as given (a duration or size far too "
                "large?); allowed: inputs that fit in memory")
    if isinstance(exc, OSError) and not isinstance(exc, HoidError):
        where = exc.filename if exc.filename is not None else ""
        what = exc.strerror or str(exc)
        if exc.errno == errno.ENAMETOOLONG:
            return f"{where}: file name too long; allowed: at most 255 bytes per name"
        if exc.errno in _IO_ERRNOS:
            return (f"{where}: cannot write ({what}); allowed: a writable folder with free "
                    "space")
        return f"{where}: {what}" if where else what
    text = str(exc).strip() or type(exc).__name__
    return " ".join(text.split("\n")[0].split()) if "\n" in text else text


def output_error(where: Any, exc: OSError) -> OutputError:
    """An :class:`OutputError` naming ``where`` (an output folder) for a failed write whose
    ``OSError`` names no file (writers such as pyarrow's leave it out)."""
    what = exc.strerror or str(exc)
    return OutputError(f"{exc.filename or where}: cannot write ({what}); allowed: a writable "
                       "folder with free space")


def _quiet_stdout() -> None:
    # the reader of our output went away (``... | head``): further writes, including the
    # interpreter's final flush, go nowhere instead of raising again
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def cli_main(prog: str, body: Callable[[], int | None], *,
             catch: tuple[type[BaseException], ...] = ()) -> int:
    """Run a command's ``body``; report a failure in one line on stderr.

    Returns the body's exit status, or :func:`exit_status` of the exception it raised:
    :class:`HoidError`, ``OSError``, ``MemoryError``, ``KeyboardInterrupt`` and the
    extra ``catch`` types are reported as ``"<prog>: error: <one line>"``; a closed
    output pipe (``| head``) ends the command quietly with status 0; other exceptions
    (bugs) propagate with their traceback.
    """
    try:
        return int(body() or 0)
    except BrokenPipeError:
        _quiet_stdout()
        return ExitCode.OK
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return ExitCode.INTERRUPTED
    except (HoidError, OSError, MemoryError, *catch) as exc:
        try:
            print(f"{prog}: error: {error_line(exc)}", file=sys.stderr)
        except BrokenPipeError:
            pass
        if isinstance(exc, (HoidError, OSError, MemoryError)):
            return exit_status(exc)
        return ExitCode.DATA  # one of ``catch``: a value refused by a library


def exit_with(rc: int) -> None:
    """Leave a ``python -m`` command line with exit status ``rc``.

    A non-zero status follows a refusal already reported in its one line: the process
    then leaves without the interpreter's teardown, where a C++ worker thread of a loaded
    library can still abort it (SIGABRT) and hide the documented exit status."""
    import os

    if rc:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(rc)
    sys.exit(rc)
