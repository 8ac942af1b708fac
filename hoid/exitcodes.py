"""Exit statuses shared by the three command lines (``hoid``, ``experiment``, ``analysis``).

One vocabulary, documented in the README and each CLI's ``--help`` epilog, so a script
that drives a session or a batch can tell a usage mistake from bad data, a resumable stop
from a lost device.
"""

from __future__ import annotations

from enum import IntEnum

__all__ = ["ExitCode", "MEANINGS", "EPILOG", "epilog"]


class ExitCode(IntEnum):
    """Process exit statuses of the suite's command lines."""

    OK = 0
    #: an unexpected internal error (a bug: please report the traceback)
    INTERNAL = 1
    #: the command line itself is wrong (unknown option, missing argument)
    USAGE = 2
    #: an input file, key or value is invalid (protocol, config, run file, manifest)
    DATA = 3
    #: the session was stopped and can be resumed (researcher quit, window closed, SIGTERM)
    RESUMABLE = 4
    #: the input device was lost and not reconnected (the session can be resumed)
    DEVICE_LOST = 5
    #: an output could not be written (disk full, read-only folder, I/O error), or the
    #: subject folder is in use by another session, resume, recover or import (its lock)
    IO = 6
    #: some items of a batch failed (the others were processed; each failure is reported)
    PARTIAL = 7
    #: the timing target was not met (``experiment bench``: NOT READY)
    TIMING = 8
    #: interrupted with Ctrl-C (SIGINT)
    INTERRUPTED = 130


#: what each status means, as every command line's ``--help`` epilog lists it
MEANINGS: dict[ExitCode, str] = {
    ExitCode.OK: "ok",
    ExitCode.INTERNAL: "internal error",
    ExitCode.USAGE: "usage error",
    ExitCode.DATA: "invalid input (file, key or value)",
    ExitCode.RESUMABLE: "stopped, resumable",
    ExitCode.DEVICE_LOST: "input device lost",
    ExitCode.IO: "output not writable (disk full, read-only, or the subject folder in use by "
                 "another session, resume, recover or import)",
    ExitCode.PARTIAL: "some items of a batch failed",
    ExitCode.TIMING: "timing target not met (bench: NOT READY)",
    ExitCode.INTERRUPTED: "interrupted",
}

EPILOG = "exit status: " + ", ".join(f"{int(c)} {m}" for c, m in MEANINGS.items())


def epilog(*examples: str) -> str:
    """A command's help epilog: its example command lines, then the exit statuses
    (for ``argparse.RawDescriptionHelpFormatter``)."""
    lines = ["examples:", *(f"  {e}" for e in examples), ""] if examples else []
    return "\n".join(lines + [EPILOG])
