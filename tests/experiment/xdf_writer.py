"""A small XDF writer and LSL recorder for the tests (LabRecorder is not installable here).

Written from the XDF 1.0 format specification: the file is the magic ``XDF:`` followed
by chunks, each ``[NumLengthBytes][Length][Tag][Content]`` -- Length counts the 2-byte
tag and the content, as a variable-length integer (one byte giving its width, 1, 4 or
8, then the value, little-endian).  Tags: 1 FileHeader (XML), 2 StreamHeader (stream id,
uint32, then the stream's XML info), 3 Samples (stream id, the sample count as a
variable-length integer, then per sample a time-stamp width byte, 8, the time stamp as
a float64 and the values: numbers in the stream's format, strings each as a
variable-length length and UTF-8 bytes), 4 ClockOffset (stream id, collection time and
offset, float64: the offset is what is added to the stream's time stamps to put them
on the recording computer's clock, measured at the collection time on the stream's
clock), 6 StreamFooter (stream id, XML: first and last time stamp, sample count, the
clock offsets).  All numbers are little-endian.

:class:`XdfRecorder` records LSL streams the way LabRecorder does: the inlet's full
stream info as the header, the time stamps as sent (no clock processing in the inlet),
a clock offset (``inlet.time_correction()``) once every inlet is open, about every second
and at the end, and a footer per stream.
"""

from __future__ import annotations

import struct
import threading
import time
from pathlib import Path

import numpy as np
import pylsl

_NUMERIC = {pylsl.cf_float32: "<f4", pylsl.cf_double64: "<f8", pylsl.cf_int32: "<i4",
            pylsl.cf_int16: "<i2", pylsl.cf_int8: "<i1", pylsl.cf_int64: "<i8"}


def _varlen(n: int) -> bytes:
    if n < 256:
        return b"\x01" + struct.pack("<B", n)
    if n < 2 ** 32:
        return b"\x04" + struct.pack("<I", n)
    return b"\x08" + struct.pack("<Q", n)


class XdfWriter:
    """Writes XDF chunks to ``path`` (magic and file header at once)."""

    def __init__(self, path: Path):
        self._f = open(path, "wb")
        self._lock = threading.Lock()
        self._f.write(b"XDF:")
        self._chunk(1, b'<?xml version="1.0"?><info><version>1.0</version></info>')

    def _chunk(self, tag: int, content: bytes) -> None:
        body = struct.pack("<H", tag) + content
        with self._lock:
            self._f.write(_varlen(len(body)) + body)

    def stream_header(self, sid: int, xml: str) -> None:
        self._chunk(2, struct.pack("<I", sid) + xml.encode())

    def samples(self, sid: int, fmt: int, stamps, values) -> None:
        parts = [struct.pack("<I", sid), _varlen(len(stamps))]
        for t, row in zip(stamps, values):
            parts.append(b"\x08" + struct.pack("<d", t))
            if fmt == pylsl.cf_string:
                for v in row:
                    b = v.encode()
                    parts.append(_varlen(len(b)) + b)
            else:
                parts.append(np.asarray(row, dtype=_NUMERIC[fmt]).tobytes())
        self._chunk(3, b"".join(parts))

    def clock_offset(self, sid: int, collected: float, offset: float) -> None:
        self._chunk(4, struct.pack("<Idd", sid, collected, offset))

    def stream_footer(self, sid: int, first: float, last: float, count: int,
                      offsets: list[tuple[float, float]]) -> None:
        offs = "".join(f"<offset><time>{t!r}</time><value>{v!r}</value></offset>"
                       for t, v in offsets)
        xml = (f'<?xml version="1.0"?><info><first_timestamp>{first!r}</first_timestamp>'
               f"<last_timestamp>{last!r}</last_timestamp><sample_count>{count}</sample_count>"
               f"<clock_offsets>{offs}</clock_offsets></info>")
        self._chunk(6, struct.pack("<I", sid) + xml.encode())

    def close(self) -> None:
        self._f.close()


class _Recorded:
    def __init__(self, sid: int, inlet: pylsl.StreamInlet):
        self.sid, self.inlet = sid, inlet
        info = inlet.info(timeout=10)
        self.fmt, self.name = info.channel_format(), info.name()
        self.header = info.as_xml()
        self.first = self.last = None
        self.count = 0
        self.offsets: list[tuple[float, float]] = []


class XdfRecorder(threading.Thread):
    """Records the named LSL streams into an XDF file until :meth:`finish`.

    The streams are looked up and their inlets opened in the thread, in the order given
    (a session that waits for a recorder on its markers goes on once they are open: name
    them last); :attr:`opened` is set when every inlet is open.
    """

    def __init__(self, path: Path, names: list[str]):
        super().__init__(daemon=True, name="test-xdf-recorder")
        self.path, self.names = Path(path), list(names)
        self.opened, self.halt = threading.Event(), threading.Event()
        self.received: dict[str, tuple[list, list]] = {n: ([], []) for n in names}
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            self._record()
        except BaseException as exc:  # reported by finish()
            self.error = exc
            self.opened.set()

    def _offset(self, w: XdfWriter, s: _Recorded) -> None:
        off = s.inlet.time_correction(timeout=5)
        collected = pylsl.local_clock() - off  # on the stream's clock
        w.clock_offset(s.sid, collected, off)
        s.offsets.append((collected, off))

    def _record(self) -> None:
        w = XdfWriter(self.path)
        rec = []
        for sid, name in enumerate(self.names, start=1):
            found = pylsl.resolve_byprop("name", name, timeout=30)
            if not found:
                raise RuntimeError(f"stream {name} not found over loopback")
            inlet = pylsl.StreamInlet(found[0], max_buflen=360)
            inlet.open_stream(timeout=10)
            s = _Recorded(sid, inlet)
            w.stream_header(sid, s.header)
            rec.append(s)
        self.opened.set()
        next_offset = time.monotonic()  # the first offsets once every inlet is open
        while True:
            stop = self.halt.is_set()  # read before the last pull: what came before is kept
            for s in rec:
                data, stamps = s.inlet.pull_chunk(timeout=0.0 if stop else 0.02)
                if stamps:
                    w.samples(s.sid, s.fmt, stamps, data)
                    s.first = stamps[0] if s.first is None else s.first
                    s.last, s.count = stamps[-1], s.count + len(stamps)
                    got = self.received[s.name]
                    got[0].extend(data)
                    got[1].extend(stamps)
            if stop:
                break
            if time.monotonic() >= next_offset:
                for s in rec:
                    self._offset(w, s)
                next_offset = time.monotonic() + 1.0
        for s in rec:
            self._offset(w, s)
            w.stream_footer(s.sid, s.first or 0.0, s.last or 0.0, s.count, s.offsets)
            s.inlet.close_stream()
        w.close()

    def finish(self) -> dict[str, tuple[list, np.ndarray]]:
        """Stop after what is in flight arrived; the samples and time stamps received
        per stream (what the file holds)."""
        time.sleep(0.5)  # what is in flight on loopback arrives
        self.halt.set()
        self.join(30)
        if self.error is not None:
            raise self.error
        return {n: (d, np.array(t)) for n, (d, t) in self.received.items()}

