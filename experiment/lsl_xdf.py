"""Reading a LabRecorder XDF file next to the session's run files.

LabRecorder records the session's ``<prefix>-markers`` and ``<prefix>-signal`` streams
(:mod:`experiment.lsl`) together with the lab's other streams (EMG, EEG, eye tracking)
into one XDF file, every time stamp on one LSL time line.  The run files stay the
reference for analysis; this module puts them on that time line:

* :func:`load_xdf` -- the file's streams by name (``pyxdf``, clock offsets applied);
* :func:`markers` -- a marker stream's JSON events with their time stamps;
* :func:`marked_run` -- the run file a run's marker names, under its present name;
* :func:`step_times` -- the LSL time of each step of a run file (``t_wall`` plus its
  ``lsl_clock.offset``, docs/run-format.md);
* :func:`during_run` -- a stream's samples within a run's span
  (:func:`experiment.lsl_record.run_window`).

``pyxdf`` comes with the optional dependency (``pip install "manctl[lsl]"``).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from hoid.errors import DataError, ParameterError

from experiment.lsl_record import run_window

__all__ = ["load_xdf", "markers", "marked_run", "step_times", "during_run"]

XDF_HINT = 'reading XDF files needs pyxdf; install it with: pip install "manctl[lsl]"'


def load_xdf(path: str | os.PathLike, **options: Any) -> dict[str, dict[str, Any]]:
    """The streams of an XDF file by stream name.

    Parameters
    ----------
    path : path-like
        The XDF file (LabRecorder's ``.xdf``; ``.xdfz`` gzip-compressed).
    **options
        Passed to ``pyxdf.load_xdf``.  Its clock synchronisation stays on (each stream's
        clock offsets, measured by the recorder, are applied); its jitter removal is
        off unless asked for (``dejitter_timestamps=True``), so the signal stream keeps
        the time stamps the run files' ``lsl_clock`` fields are read from.

    Returns
    -------
    dict
        ``name -> stream`` as pyxdf gives it (``info``, ``time_stamps`` in s,
        ``time_series``: an array of shape ``(n, channels)``, or a list of lists of
        strings for string streams).  Streams that share a name (an outlet opened again,
        e.g. a session resumed while LabRecorder kept recording) are joined into one,
        in time order.
    """
    try:
        import pyxdf
    except ImportError:
        raise ParameterError(XDF_HINT) from None
    options.setdefault("dejitter_timestamps", False)
    try:
        streams, _ = pyxdf.load_xdf(os.fspath(path), **options)
    except FileNotFoundError:
        raise DataError(f"{path}: no such XDF file") from None
    except (OSError, ValueError) as exc:
        raise DataError(f"{path}: not a readable XDF file ({exc})") from None
    out: dict[str, dict[str, Any]] = {}
    for s in streams:
        name = s["info"]["name"][0]
        if name in out:
            out[name] = _join(out[name], s)
        else:
            out[name] = s
    return out


def _join(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    t = np.concatenate([a["time_stamps"], b["time_stamps"]])
    order = np.argsort(t, kind="stable")
    if isinstance(a["time_series"], list) or isinstance(b["time_series"], list):
        joined = list(a["time_series"]) + list(b["time_series"])
        series: Any = [joined[i] for i in order]
    else:
        series = np.concatenate([a["time_series"], b["time_series"]])[order]
    return {**a, "time_stamps": t[order], "time_series": series}


def markers(stream: dict[str, Any]) -> list[tuple[float, dict[str, Any]]]:
    """``(time stamp in s, event)`` for each marker of a marker stream, in order.

    The suite's markers are JSON objects (``event``, ``subject``, ``session``,
    ``run_file``, ...; docs/experiment.md); a marker that is not one (another program's
    marker in the same stream type) is given as ``{"text": marker}``.
    """
    out = []
    for t, value in zip(stream["time_stamps"], stream["time_series"]):
        text = value[0]
        try:
            ev = json.loads(text)
        except ValueError:
            ev = None
        out.append((float(t), ev if isinstance(ev, dict) else {"text": text}))
    return out


def marked_run(folder: str | os.PathLike, marker: dict[str, Any]) -> Any:
    """The run a marker is about (``run start``, ``run end``, ``esc pressed``, ...), read
    from the subject folder.

    The run is looked up by the marker's ``run_index`` in the folder's session manifest
    (``session.json``), so a run re-filed after the marker was sent -- a training run
    that became a measurement run (``_train_`` to ``_meas_`` in its name) -- is found
    under its present name; the marker's ``run_file`` is the name it had then.

    Returns
    -------
    experiment.runfile.Run
    """
    from experiment import runfile as rf

    folder = Path(folder)
    m = rf.read_manifest(folder / rf.MANIFEST_NAME)
    if marker.get("run_index") is None:
        raise DataError(f"marker {marker.get('event')!r} names no run (no run_index)")
    if marker.get("session") is not None and marker["session"] != m.get("session"):
        raise DataError(f"{folder / rf.MANIFEST_NAME}: session {m.get('session')!r}, but the "
                        f"marker is of session {marker['session']!r}; give the folder of "
                        f"subject {marker.get('subject')!r}")
    for r in m["runs"]:
        if r["run_index"] == marker["run_index"] and r.get("file"):
            return rf.read_run(folder / r["file"])
    raise DataError(f"{folder / rf.MANIFEST_NAME}: no run file for run_index "
                    f"{marker['run_index']} (marker {marker.get('event')!r}, "
                    f"run_file {marker.get('run_file')!r})")


def step_times(run: Any) -> np.ndarray:
    """The LSL time (s) of each step of a run file: ``t_wall + lsl_clock.offset``.

    Within one step of the signal stream's time stamps (docs/run-format.md).  A run
    recorded without LSL, recovered from a journal, or run in fast mode (``t_wall`` is
    then nominal, not a clock reading) has none: :class:`hoid.errors.DataError`.
    """
    c = run.meta.get("lsl_clock") or {}
    if c.get("offset") is None:
        raise DataError(f"{run.path}: no lsl_clock in the run file (recorded without LSL, "
                        "or recovered from a journal); it cannot be placed on the XDF "
                        "time line")
    if (run.meta.get("timing") or {}).get("mode") == "fast":
        raise DataError(f"{run.path}: a fast-mode run: its t_wall is nominal (k/fs), not "
                        "the time of its steps; use the signal stream's time stamps")
    return np.asarray(run["t_wall"], dtype=np.float64) + float(c["offset"])


def during_run(stream: dict[str, Any], run: Any) -> tuple[np.ndarray, Any]:
    """A stream's time stamps (s) and samples within a run's span on the LSL clock.

    The span is :func:`experiment.lsl_record.run_window` of the run file: from half a step
    before its first step to one step after its last, the same span the sidecars of
    ``[lsl] record`` keep.  For the run's own ``<prefix>-signal`` stream these are
    exactly its rows (``f_t``, ``f_d``, ``x``, ``u``, ``e``, ``k`` in float32).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray or list)
        The time stamps and the samples (rows of ``time_series``).
    """
    window = run_window(run.meta)
    if window is None:
        raise DataError(f"{run.path}: no lsl_clock in the run file (recorded without LSL, "
                        "or recovered from a journal); its span on the XDF time line is "
                        "not known")
    t = np.asarray(stream["time_stamps"], dtype=np.float64)
    keep = (t >= window[0]) & (t <= window[1])
    series = stream["time_series"]
    if isinstance(series, list):
        return t[keep], [row for row, k in zip(series, keep) if k]
    return t[keep], np.asarray(series)[keep]
