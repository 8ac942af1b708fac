"""Lab Streaming Layer (LSL): a session's markers and control signal on the lab's clock.

With ``[lsl] enabled = true`` in the lab config (or ``session --lsl``) a session
publishes two streams that LabRecorder (or any LSL inlet) records next to EMG, EEG or eye
tracking on one time line:

* ``<prefix>-markers`` (irregular rate, one string channel): one JSON object per event,
  the same events the session manifest records -- session start and stop, every screen,
  run start (condition, phase, run index), run end (status, reason, timing verdict),
  breaks, joystick lost and reconnected, training decisions, and during a run Esc and
  its answer -- each with the run file's name (``run_file``) where a run is concerned
  (:meth:`LslSession.marker`); an event of a run is stamped with the LSL time the
  control process read when it handled it (:class:`experiment.control_step.RunEvents`);
* ``<prefix>-signal`` (the control rate, 100 Hz, float32 channels
  :data:`SIGNAL_CHANNELS`): one sample per control step, pushed by whichever process
  runs the steps right after the step's row is stored (:class:`SignalPusher`). In real
  time a sample is stamped with the LSL time of its step's sampling instant (the step's
  ``t_wall`` placed on ``local_clock()`` once per run, :func:`lsl_minus_perf`), so a
  push delayed by the scheduler does not move it; in fast mode with the push time.

Each run file records ``local_clock()`` at its first and last step and the offset from
its own clock (``lsl_clock``, docs/run-format.md).  Streams named in ``[lsl] record``
are recorded during each run into Parquet sidecars beside the run file
(:mod:`experiment.lsl_record`).

``pylsl`` is an optional dependency (``pip install "manctl[lsl]"``); liblsl reads its
network settings from the file named by ``$LSLAPICFG`` (docs/experiment.md).
"""

from __future__ import annotations

import json
import socket
import time
from typing import Any, Callable

import numpy as np

from hoid.errors import ParameterError

__all__ = ["INSTALL_HINT", "SIGNAL_CHANNELS", "require_pylsl", "LslSession", "SignalPusher",
           "signal_pusher", "signal_spec", "open_signal_outlet", "clock_meta", "lsl_minus_perf",
           "lsl_clock_result",
           "close_outlets", "open_for_session"]

INSTALL_HINT = 'LSL streams need pylsl; install it with: pip install "manctl[lsl]"'
#: channels of the signal stream (inch; ``k`` is the step index, exact in float32 up to 2^24)
SIGNAL_CHANNELS = ("f_t", "f_d", "x", "u", "e", "k")

# outlets of this process by stream name: they live as long as the process (a control
# process keeps its signal outlet over the session's runs, so a recorder stays connected)
_OUTLETS: dict[str, Any] = {}


def require_pylsl():
    """The ``pylsl`` module, or a one-line :class:`ParameterError` that says how to install it."""
    try:
        import pylsl
    except ImportError:
        raise ParameterError(INSTALL_HINT) from None
    return pylsl


def signal_spec(prefix: str, subject: str, fs: float) -> dict[str, Any]:
    """What a process needs to open the signal outlet (picklable into the control process)."""
    return {"name": f"{prefix}-signal", "source_id": f"{prefix}-signal-{subject}@"
            f"{socket.gethostname()}", "fs": float(fs)}


def open_signal_outlet(spec: dict[str, Any]):
    """The signal outlet of this process named by ``spec`` (opened at the first call)."""
    out = _OUTLETS.get(spec["name"])
    if out is None:
        pylsl = require_pylsl()
        info = pylsl.StreamInfo(spec["name"], "ManualControl", len(SIGNAL_CHANNELS), spec["fs"],
                                pylsl.cf_float32, spec["source_id"])
        chans = info.desc().append_child("channels")
        for c in SIGNAL_CHANNELS:
            ch = chans.append_child("channel")
            ch.append_child_value("label", c)
            ch.append_child_value("unit", "index" if c == "k" else "inch")
        out = _OUTLETS[spec["name"]] = pylsl.StreamOutlet(info)
    return out


def lsl_minus_perf(local_clock: Callable[[], float], tries: int = 5) -> float:
    """``local_clock() − time.perf_counter()`` (s), read so that a preemption cannot skew it.

    The perf counter is read between two LSL clock reads; of ``tries`` such triples the
    narrowest bracket is kept (on an idle machine the first is a microsecond wide; a
    scheduler pause between the reads widens that triple, not the others).
    """
    perf = time.perf_counter
    best_w, best = float("inf"), 0.0
    for _ in range(tries):
        a = local_clock()
        p = perf()
        b = local_clock()
        if b - a < best_w:
            best_w, best = b - a, 0.5 * (a + b) - p
        if best_w < 2e-5:
            break
    return best


class SignalPusher:
    """Pushes one signal sample per control step and keeps the LSL time of the run's
    first and last step in the run's shared state (indices ``LSL_FIRST``/``LSL_LAST`` of
    :mod:`experiment.control_step`), where the window side reads them for the run file.

    ``sampled=True`` (real time): a sample's LSL time is its step's ``t_wall`` (s since
    the run's ``t0`` on ``time.perf_counter``, ``state[T0]``) plus the run's anchor
    ``state[T0] + lsl_minus_perf()``, read once at the first step; ``sampled=False``
    (fast mode, nominal ``t_wall``): the time of the push.
    """

    def __init__(self, outlet: Any, local_clock: Callable[[], float], state: np.ndarray,
                 first: int, last: int, t0: int, *, sampled: bool = True):
        self._push, self._clock, self._state = outlet.push_sample, local_clock, state
        #: the LSL clock, also read for the run events (:class:`experiment.control_step.RunEvents`)
        self.clock = local_clock
        self._first, self._last, self._t0 = first, last, t0
        self._sampled = sampled
        self._anchor: float | None = None
        self._buf = [0.0] * len(SIGNAL_CHANNELS)

    def __call__(self, k: int, t_wall: float, ft: float, fd: float, x: float, u: float,
                 e: float) -> None:
        st = self._state
        if self._sampled:
            if st[self._first] == 0.0:  # a new run: place its clock on the LSL time line
                self._anchor = float(st[self._t0]) + lsl_minus_perf(self._clock)
            ts = self._anchor + t_wall
        else:
            ts = self._clock()
        b = self._buf
        b[0], b[1], b[2], b[3], b[4], b[5] = ft, fd, x, u, e, k
        self._push(b, ts)
        if st[self._first] == 0.0:
            st[self._first] = ts
        st[self._last] = ts


def signal_pusher(spec: dict[str, Any] | None, state: np.ndarray, *,
                  sampled: bool = True) -> SignalPusher | None:
    """The pusher for a run's steps in this process (None without LSL); ``sampled``:
    real-time steps, stamped at their sampling instant (:class:`SignalPusher`)."""
    if spec is None:
        return None
    from experiment.control_step import LSL_FIRST, LSL_LAST, T0

    pylsl = require_pylsl()
    return SignalPusher(open_signal_outlet(spec), pylsl.local_clock, state, LSL_FIRST, LSL_LAST,
                        T0, sampled=sampled)


def clock_meta(first: float, last: float, t_wall: np.ndarray,
               anchor_end: float | None = None) -> dict[str, Any]:
    """The run file's ``lsl_clock``: the LSL time of the first and last step (s),
    ``offset`` (s) with ``LSL time = t_wall + offset``, and ``drift`` (s): how far the two
    clocks moved apart over the run. ``anchor_end``: ``T0 + lsl_minus_perf()`` read after
    the run (real time; then ``drift = anchor_end − offset``); without it (fast mode) the
    difference at the last step minus ``offset``."""
    n = int(np.asarray(t_wall).size)
    if n == 0:
        return {"first_step": None, "last_step": None, "offset": None, "drift": None}
    offset = float(first - t_wall[0])
    drift = (anchor_end - offset) if anchor_end is not None else (last - t_wall[n - 1] - offset)
    return {"first_step": float(first), "last_step": float(last), "offset": offset,
            "drift": float(drift), "clock": "pylsl.local_clock"}


def lsl_clock_result(state: np.ndarray, realtime: bool) -> tuple[float, float, float | None]:
    """After a run with the signal outlet: the LSL time of its first and last step and, in
    real time, the anchor read again now (``T0 + lsl_minus_perf()``), from which
    :func:`clock_meta` takes the clocks' drift over the run. Read by the process that ran
    the window side; ``perf_counter`` is one system-wide clock for both processes."""
    from experiment.control_step import LSL_FIRST, LSL_LAST, T0

    first, last = float(state[LSL_FIRST]), float(state[LSL_LAST])
    if not realtime:
        return first, last, None
    return first, last, float(state[T0]) + lsl_minus_perf(require_pylsl().local_clock)


#: s an outlet stays open after its last sample when a recorder is connected: liblsl sends
#: from its own thread, and an outlet closed at once can lose what is still in flight
LINGER_S = 1.0


def close_outlets(*extra: Any) -> None:
    """Close this process's outlets (and ``extra`` ones), after :data:`LINGER_S` when any
    has a consumer, so the last samples (``session stop``, a run's last steps) arrive."""
    outlets = [*_OUTLETS.values(), *extra]
    try:
        if any(o.have_consumers() for o in outlets):
            time.sleep(LINGER_S)
    finally:
        _OUTLETS.clear()


class LslSession:
    """The LSL side of one session: the marker outlet, the signal spec handed to the
    control loops, and the recorder of other streams.

    Parameters
    ----------
    cfg : experiment.config.LslConfig
    subject, session : str
        The subject id and the session id (in every marker).
    fs : float
        The control rate, Hz.
    signal_here : bool
        The steps run in this process (fast mode): open the signal outlet here now.
    log : callable
    """

    def __init__(self, cfg: Any, *, subject: str, session: str | None, fs: float,
                 signal_here: bool = False, log: Callable[[str], None] = print):
        pylsl = require_pylsl()
        self.cfg, self.subject, self.session, self.log = cfg, subject, session, log
        name = f"{cfg.prefix}-markers"
        info = pylsl.StreamInfo(name, "Markers", 1, pylsl.IRREGULAR_RATE, pylsl.cf_string,
                                f"{name}-{subject}@{socket.gethostname()}")
        self._markers = pylsl.StreamOutlet(info)
        self.signal = signal_spec(cfg.prefix, subject, fs)
        self.recorder = None
        if cfg.record:
            from experiment.lsl_record import InletRecorder

            own = (name, self.signal["name"])
            self.recorder = InletRecorder(cfg.record, exclude=own, log=log)
        waits = [(name, self._markers)]
        if signal_here:
            waits.append((self.signal["name"], open_signal_outlet(self.signal)))
        if cfg.wait_s > 0:
            t_end = time.monotonic() + cfg.wait_s
            for what, outlet in waits:
                if not outlet.wait_for_consumers(max(t_end - time.monotonic(), 0.001)):
                    log(f"LSL: no recorder took {what} within {cfg.wait_s:g} s; going on")

    # ------------------------------------------------------------------ markers
    def marker(self, event: str, *, timestamp: float | None = None, **fields: Any) -> None:
        """Push one marker: ``{"event", "subject", "session", ...fields}`` as JSON,
        stamped ``timestamp`` (s, LSL clock: when it happened) or now."""
        rec = {"event": event, "subject": self.subject, "session": self.session, **fields}
        self._markers.push_sample([json.dumps(rec, default=str)],
                                  0.0 if timestamp is None else timestamp)

    def screen(self, name: str) -> None:
        """A screen is shown (the session's ``on_screen``)."""
        self.marker("screen", screen=name)

    def on_manifest(self, kind: str, rec: dict[str, Any], manifest: Any) -> None:
        """Called by :class:`experiment.manifest_writer.Manifest` for every record it adds
        (before it is saved, so what is added here is saved with it)."""
        if kind == "event":  # a run event carries the LSL time it was handled at
            self.marker(rec["what"], timestamp=rec.get("lsl_time"),
                        **{k: v for k, v in rec.items() if k != "what"})
        elif kind == "break":
            self.marker("break", **rec)
        elif kind == "run start":
            if self.recorder is not None:
                self.recorder.start()
            self.marker("run start", run_file=rec.get("file"), run_index=rec["run_index"],
                        condition=rec.get("condition"), phase=rec.get("phase"),
                        condition_run_index=rec.get("condition_run_index"),
                        realisation=rec.get("realisation"), utc=rec.get("started_utc"))
        elif kind == "run end":
            if self.recorder is not None:
                try:
                    rec["lsl_sidecars"] = self.recorder.stop(manifest.path.parent,
                                                             rec.get("file"))
                except OSError as exc:  # disk full: the run itself is safe in its file
                    rec["lsl_sidecars"] = []
                    rec["lsl_sidecars_error"] = str(exc)
                    self.log(f"LSL: sidecars of {rec.get('file')} not written: {exc}")
            verdict = rec.get("timing_verdict")
            self.marker("run end", run_file=rec.get("file"), run_index=rec["run_index"],
                        status=rec.get("status"), reason=rec.get("reason"),
                        timing_ok=None if verdict is None else bool(verdict.get("ok")),
                        timing_reasons=None if verdict is None else verdict.get("reasons"),
                        missed_steps=rec.get("missed_steps"),
                        lateness_p99_ms=rec.get("lateness_p99_ms"),
                        rms_e=rec.get("rms_e"), utc=rec.get("ended_utc"))

    def close(self, state: str | None = None) -> None:
        """Push ``session stop`` (with the manifest's ``state``: ``complete`` or
        ``in_progress``) and close the outlets and inlets of this process."""
        try:
            self.marker("session stop", state=state)
        finally:
            if self.recorder is not None:
                self.recorder.close()
            markers, self._markers = self._markers, _Closed()
            close_outlets(markers)


class _Closed:
    def push_sample(self, *a: Any) -> None:
        pass


def open_for_session(session: Any, m: Any) -> LslSession:
    """Open the LSL streams of a :class:`experiment.session.Session` whose manifest ``m``
    is created or resumed: markers follow the manifest's records and every screen, and
    ``session start`` is the first marker."""
    opt = session.opt
    lsl = LslSession(opt.config.lsl, subject=opt.subject, session=m.data["session"],
                     fs=session.spec.timing.fs, signal_here=bool(opt.fast), log=opt.log)
    m.listener = lsl.on_manifest
    screens = session.screens
    before = screens.on_screen

    def on_screen(name: str) -> None:
        lsl.screen(name)
        if before is not None:
            before(name)

    screens.on_screen = on_screen
    lsl.marker("session start", resumed=bool(opt.resume), input=m.data.get("input"),
               protocol=(m.data.get("protocol") or {}).get("name"), order=list(m.order),
               fast=bool(opt.fast), signal=lsl.signal["name"],
               markers=f"{opt.config.lsl.prefix}-markers")
    return lsl
