"""Recording other LSL streams (EMG, eye tracking, ...) into Parquet sidecars of each run.

``[lsl] record = ["EMG*"]`` names streams (glob patterns on the stream name).  They are
looked up once when the session starts; during each run a thread pulls their samples
(timestamps corrected to this machine's ``local_clock()`` by liblsl's clock
synchronisation), and at the run's end the samples of the run's span on the LSL clock
(half a step before its first control step to one step after its last, from the run
file's ``lsl_clock``: :func:`run_window`) are written to
``<run file stem>.lsl-<stream>.parquet`` beside the run file: column ``lsl_time`` (s, LSL
clock) and one float64 column per channel (labels from the stream's description, else
``ch0``, ``ch1``, ...).  The file's metadata (key ``manctl_lsl``) gives the stream's
name, type, source id, nominal rate, the run file and the window.  Files are written
crash-safely (:func:`hoid.atomic.atomic_file`: temporary file, fsync, rename; a link at
the name is replaced, never written through) and listed in the manifest's run record
(``lsl_sidecars``).
"""

from __future__ import annotations

import fnmatch
import io
import json
import threading
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from hoid.atomic import atomic_write_bytes

__all__ = ["InletRecorder", "sidecar_name", "read_sidecar", "run_window"]

_RESOLVE_S = 2.0  # s to look for the named streams at the session's start
_PULL_EVERY_S = 0.05


def sidecar_name(run_file: str, stream: str) -> str:
    """``<run stem>.lsl-<stream>.parquet`` (characters other than letters, digits, ``-_.``
    in the stream name become ``_``)."""
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in stream)
    return f"{Path(run_file).stem}.lsl-{safe}.parquet"


def read_sidecar(path: str | Path) -> tuple[Any, dict[str, Any]]:
    """A sidecar as a pandas DataFrame and its ``manctl_lsl`` metadata."""
    import pyarrow.parquet as pq

    t = pq.read_table(path)
    meta = json.loads((t.schema.metadata or {}).get(b"manctl_lsl", b"{}"))
    return t.to_pandas(), meta


class _Stream:
    def __init__(self, pylsl, info):
        self.inlet = pylsl.StreamInlet(info, max_buflen=360,
                                       processing_flags=pylsl.proc_clocksync)
        self.inlet.open_stream(timeout=5.0)
        full = self.inlet.info(timeout=5.0)
        self.name, self.type = full.name(), full.type()
        self.source_id, self.rate = full.source_id(), full.nominal_srate()
        n = full.channel_count()
        labels, ch = [], full.desc().child("channels").child("channel")
        while len(labels) < n and not ch.empty():
            labels.append(ch.child_value("label") or f"ch{len(labels)}")
            ch = ch.next_sibling()
        labels += [f"ch{i}" for i in range(len(labels), n)]
        if len(set(labels)) < n or "lsl_time" in labels:
            labels = [f"ch{i}" for i in range(n)]
        self.labels = labels
        self.numeric = full.channel_format() != pylsl.cf_string
        self.chunks: list[tuple[list, list]] = []

    def pull(self) -> None:
        data, ts = self.inlet.pull_chunk(timeout=0.0)
        if ts:
            self.chunks.append((data, ts))


class InletRecorder:
    """The inlets of the streams named by ``[lsl] record`` (module docstring).

    Parameters
    ----------
    patterns : sequence of str
        Glob patterns on stream names.
    exclude : sequence of str
        Stream names never recorded (the session's own outlets).
    log : callable
    """

    def __init__(self, patterns: Sequence[str], *, exclude: Sequence[str] = (),
                 log: Callable[[str], None] = print):
        import pylsl  # present: experiment.lsl.LslSession checked it

        found = [i for i in pylsl.resolve_streams(wait_time=_RESOLVE_S)
                 if i.name() not in exclude
                 and any(fnmatch.fnmatchcase(i.name(), p) for p in patterns)]
        self.streams = []
        for info in found:
            try:
                self.streams.append(_Stream(pylsl, info))
            except Exception as exc:  # gone between lookup and opening: not recorded
                log(f"LSL: cannot open stream {info.name()!r} ({exc}); not recorded")
        for p in patterns:
            if not any(fnmatch.fnmatchcase(s.name, p) for s in self.streams):
                log(f"LSL: no stream matches [lsl] record {p!r}; nothing is recorded for it")
        for s in self.streams:
            log(f"LSL: recording {s.name!r} ({s.type}, {len(s.labels)} channels, "
                f"{s.rate:g} Hz) into a sidecar of each run")
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    def start(self) -> None:
        """A run starts: drop what came before, then pull in the background."""
        self.stop_thread()
        for s in self.streams:
            s.pull()
            s.chunks.clear()
        if not self.streams:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name="manctl-lsl-record",
                                        daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop.wait(_PULL_EVERY_S):
            for s in self.streams:
                s.pull()

    def stop_thread(self) -> None:
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            self._thread = None

    def stop(self, folder: Path, run_file: str | None) -> list[str]:
        """The run ended: write one sidecar per stream; return their file names."""
        self.stop_thread()
        if not self.streams or not run_file:
            return []
        for s in self.streams:
            s.pull()
        window = _run_window(Path(folder) / run_file)
        names = []
        for s in self.streams:
            names.append(self._write(s, Path(folder), run_file, window))
            s.chunks.clear()
        return names

    def _write(self, s: _Stream, folder: Path, run_file: str,
               window: tuple[float, float] | None) -> str:
        import pyarrow as pa
        import pyarrow.parquet as pq

        ts = np.array([t for _, tt in s.chunks for t in tt], dtype=np.float64)
        rows = [r for d, _ in s.chunks for r in d]
        keep = np.ones(ts.size, dtype=bool)
        if window is not None:
            keep = (ts >= window[0]) & (ts <= window[1])
        cols = {"lsl_time": pa.array(ts[keep])}
        for j, label in enumerate(s.labels):
            vals = [r[j] for r, kp in zip(rows, keep) if kp]
            cols[label] = pa.array(np.asarray(vals, dtype=np.float64) if s.numeric else vals)
        meta = {"stream": s.name, "type": s.type, "source_id": s.source_id,
                "nominal_rate_hz": s.rate, "run_file": run_file,
                "window": list(window) if window is not None else None,
                "clock": "pylsl.local_clock (remote timestamps corrected by time_correction)"}
        table = pa.table(cols).replace_schema_metadata(
            {"manctl_lsl": json.dumps(meta)})
        buf = io.BytesIO()
        pq.write_table(table, buf)
        name = sidecar_name(run_file, s.name)
        atomic_write_bytes(folder / name, buf.getvalue())
        return name

    def close(self) -> None:
        self.stop_thread()
        for s in self.streams:
            s.inlet.close_stream()
        self.streams = []


def run_window(meta: dict[str, Any]) -> tuple[float, float] | None:
    """The span of a run on the LSL clock (s), from its metadata's ``lsl_clock``: from
    half a step before the first step's sample to one step after the last one's (the
    last step's input is held that long), or None for a run without the clock fields.

    The half step before keeps the first row of the signal stream when a recorder's
    clock synchronisation moved its time stamp by the offset's jitter (microseconds on
    one PC); runs are seconds apart, so no sample of another run is inside.
    """
    c = meta.get("lsl_clock") or {}
    if c.get("first_step") is None or not meta.get("fs"):
        return None
    step = 1.0 / float(meta["fs"])
    return float(c["first_step"]) - 0.5 * step, float(c["last_step"]) + step


def _run_window(path: Path) -> tuple[float, float] | None:
    """:func:`run_window` of a run file, or None."""
    from experiment import runfile as rf

    try:
        meta = rf.read_meta(path)
    except Exception:  # the run file was not written: keep everything the run saw
        return None
    return run_window(meta)
