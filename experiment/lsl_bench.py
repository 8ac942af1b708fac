"""``python -m experiment bench --lsl both``: step timing with the LSL signal outlet off and on.

The real-time run of :func:`experiment.bench.realtime_bench` is repeated ``--repeat``
times in alternating pairs (off, on, off, on, ...), so both see the same machine load;
with the outlet on, an inlet in the bench process pulls the signal stream as a recorder
would.  Reported per setting: each run's missed steps and step lateness p99, their
medians, and the ratio of the p99 medians (on / off).  liblsl's network settings come
from ``$LSLAPICFG`` (docs/experiment.md).
"""

from __future__ import annotations

import threading
from typing import Any, Callable

import numpy as np

__all__ = ["lsl_comparison"]


class _Consumer(threading.Thread):
    """An inlet that pulls the signal stream while the run lasts (a recorder's load)."""

    def __init__(self, name: str):
        super().__init__(daemon=True, name="manctl-bench-lsl-inlet")
        self.name_, self.halt, self.samples = name, threading.Event(), 0

    def run(self) -> None:
        import pylsl

        found: list = []
        while not found and not self.halt.is_set():
            found = pylsl.resolve_byprop("name", self.name_, timeout=1.0)
        if not found:
            return
        inlet = pylsl.StreamInlet(found[0])
        while not self.halt.is_set():
            _, ts = inlet.pull_chunk(timeout=0.1)
            self.samples += len(ts)
        inlet.close_stream()


def lsl_comparison(run: Callable[..., dict[str, Any]], modes: tuple[str, ...], repeat: int,
                   **kw: Any) -> dict[str, Any]:
    """Alternate ``run(**kw, lsl_signal=...)`` over ``modes`` (``off``/``on``) ``repeat`` times."""
    from experiment.lsl import require_pylsl, signal_spec

    require_pylsl()
    spec = signal_spec("manctl-bench", "B", 100.0)
    out: dict[str, Any] = {m: {"missed_steps": [], "doubled_steps": [], "lateness_p99_ms": [],
                               "timing_ok": []} for m in modes}
    for _ in range(repeat):
        for mode in modes:
            consumer = None
            if mode == "on":
                consumer = _Consumer(spec["name"])
                consumer.start()
            try:
                r = run(**kw, lsl_signal=spec if mode == "on" else None)
            finally:
                if consumer is not None:
                    consumer.halt.set()
                    consumer.join(5.0)
            for k in ("missed_steps", "doubled_steps", "lateness_p99_ms", "timing_ok"):
                out[mode][k].append(r.get(k))
            if consumer is not None:
                out[mode].setdefault("samples_received", []).append(consumer.samples)
    for mode in modes:
        o = out[mode]
        o["median_missed_steps"] = float(np.median(o["missed_steps"]))
        o["median_lateness_p99_ms"] = float(np.median(o["lateness_p99_ms"]))
    if "on" in out and "off" in out:
        out["p99_ratio_on_off"] = (out["on"]["median_lateness_p99_ms"]
                                   / out["off"]["median_lateness_p99_ms"])
    out["repeat"] = repeat
    return out
