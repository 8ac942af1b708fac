"""Timing limits that no run fails, for tests of a session's flow (screens, keys, devices,
decisions) rather than of its timing.

Those tests run real real-time runs; whether a busy machine keeps every 10 ms slot is
not what they check, and a run filed as ``timing`` would be repeated and change the
flow under test.  The timing verdict has its own tests, with stalls injected so that a
run fails however idle or busy the machine is (test_realtime_timing.py,
test_timing_runs.py), and the benchmarks measure how well a machine keeps the slots.
"""

LAX_TIMING = {"max_missed_steps": 1_000_000, "max_lateness_p99_ms": 10_000.0}  # the protocol's upper bound: 10 s


def lax(spec):
    """``spec`` with :data:`LAX_TIMING` as its timing limits."""
    return spec.with_timing(**LAX_TIMING)
