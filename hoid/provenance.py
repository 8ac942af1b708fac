"""Where a result came from: the software that made it and when.

One home for the UTC timestamps written into run files, session manifests and reports,
and for the software description (package version, git revision of the source tree,
versions of the libraries that shape the numbers) recorded with every run and report.
"""

from __future__ import annotations

import datetime as _dt
import platform
import subprocess
from pathlib import Path
from typing import Any

__all__ = ["utc_now", "software"]


def utc_now(timespec: str = "milliseconds") -> str:
    """The current time in UTC, ISO 8601 with offset (e.g. ``2026-01-02T03:04:05.678+00:00``).

    Parameters
    ----------
    timespec : str
        Precision, as :meth:`datetime.datetime.isoformat` takes it.
    """
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec=timespec)


def git_revision() -> str | None:
    """The git commit of the source tree this package runs from; None outside a checkout."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).resolve().parent,
                             capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def software(**extra: Any) -> dict[str, Any]:
    """The software description recorded with runs and reports.

    Keys: ``package`` (``"manctl"``), ``version``, ``python``, ``numpy``, ``pyarrow``,
    ``git_revision`` (full hash, None outside a checkout), then ``extra`` (versions of
    other stacks a caller uses, e.g. the experiment's pygame and SDL).
    """
    import numpy as np
    import pyarrow

    from hoid import __version__

    return {"package": "manctl", "version": __version__, "python": platform.python_version(),
            "numpy": np.__version__, "pyarrow": pyarrow.__version__,
            "git_revision": git_revision(), **extra}
