"""Lab Streaming Layer over loopback: markers, the control signal, clock fields, sidecars.

Every test runs with the loopback-only liblsl config of ``conftest.lsl_loopback`` and
checks at its end that no socket of the test process (or its control process) talks to
anything but this machine.
"""

import ipaddress
import json
import os
import subprocess
import sys
import threading
import time

import numpy as np
import psutil
import pylsl
import pytest

from experiment import runfile as rf
from experiment.config import LslConfig, load_config
from experiment.lsl import SIGNAL_CHANNELS
from experiment.lsl_record import read_sidecar
from experiment.session import Session, SessionOptions

pytestmark = pytest.mark.usefixtures("lsl_loopback")


def _config(tmp_path, prefix, record=()):
    p = tmp_path / "lab.toml"
    rec = ", ".join(json.dumps(r) for r in record)
    p.write_text(f'[lsl]\nenabled = true\nprefix = "{prefix}"\nrecord = [{rec}]\n'
                 f"wait_s = 60.0\n")
    return load_config(p)


def _inlet(name):
    found = pylsl.resolve_byprop("name", name, timeout=30)
    assert found, f"stream {name} not found over loopback"
    inlet = pylsl.StreamInlet(found[0], max_buflen=360)
    inlet.open_stream(timeout=10)
    return inlet


class _Collector(threading.Thread):
    """Pulls an inlet until stopped (samples and their LSL timestamps)."""

    def __init__(self, inlet):
        super().__init__(daemon=True)
        self.inlet, self.data, self.ts, self.halt = inlet, [], [], threading.Event()

    def run(self):
        while not self.halt.is_set():
            d, t = self.inlet.pull_chunk(timeout=0.05)
            self.data += d
            self.ts += t

    def finish(self):
        time.sleep(0.5)  # what is in flight on loopback arrives
        self.halt.set()
        self.join()
        return self.data, np.array(self.ts)


def _connect_when_published(names):
    """Inlets on the named streams, opened from a thread while the session starts."""
    out = {}

    def go():
        for n in names:
            c = _Collector(_inlet(n))
            c.start()
            out[n] = c

    th = threading.Thread(target=go, daemon=True)
    th.start()
    return th, out


def _assert_loopback_only(pids):
    """Every socket of these processes is IPv4 on loopback, or a wildcard listener."""
    seen = 0
    for pid in pids:
        try:
            conns = psutil.Process(pid).net_connections(kind="inet")
        except psutil.NoSuchProcess:
            continue
        for c in conns:
            seen += 1
            assert ipaddress.ip_address(c.laddr.ip).version == 4, c
            assert c.laddr.ip in ("127.0.0.1", "0.0.0.0"), c
            if c.raddr:
                assert ipaddress.ip_address(c.raddr.ip).is_loopback, c
    return seen


def _markers(data):
    return [json.loads(d[0]) for d in data]


def _check_markers(marks, m, screens):
    """The markers are the manifest's records and the screens, in order."""
    events = [x["event"] for x in marks]
    assert events[0] == "session start" and events[-1] == "session stop"
    assert all(x["session"] == m["session"] and x["subject"] == m["subject"] for x in marks)
    assert [x["screen"] for x in marks if x["event"] == "screen"] == screens
    runs = [x for x in marks if x["event"] in ("run start", "run end")]
    want = []
    for r in m["runs"]:  # the name when the run ended (a re-filed run is renamed later)
        name = r["file"] if "recorded_phase" not in r else rf.run_filename(
            m["subject"], r["condition"], r["recorded_phase"], r["run_index"])
        want += [("run start", name, r["run_index"]), ("run end", name, r["run_index"])]
    assert [(x["event"], x["run_file"], x["run_index"]) for x in runs] == want
    for x in runs:
        r = next(r for r in m["runs"] if r["run_index"] == x["run_index"])
        if x["event"] == "run start":  # the phase it was run in
            assert (x["condition"], x["phase"]) == (r["condition"],
                                                    r.get("recorded_phase", r["phase"]))
        else:
            assert x["status"] == r["status"] and x["timing_ok"] is not None
    evs = [x for x in marks if x["event"] not in ("run start", "run end", "screen",
                                                  "session start", "session stop")]
    assert [x["event"] for x in evs] == [e["what"] for e in m["events"][1:]]


def _check_signal(data, ts, run_path):
    """The signal samples of one run equal its run file's rows, and its clock fields are
    the first and last samples' timestamps."""
    run = rf.read_run(run_path)
    c = run.meta["lsl_clock"]
    sel = (ts >= c["first_step"]) & (ts <= c["last_step"])
    got = np.array(data, dtype=np.float32)[sel]
    n = len(run.columns["k"])
    assert got.shape == (n, len(SIGNAL_CHANNELS))
    assert ts[sel][0] == c["first_step"] and ts[sel][-1] == c["last_step"]
    for j, name in enumerate(SIGNAL_CHANNELS):
        np.testing.assert_array_equal(got[:, j], run.columns[name].astype(np.float32))
    return run, c


def test_fast_session_markers_signal_and_break_over_loopback(tmp_path, smoke_spec):
    # the whole session (fast mode: seconds), with a break after the first condition
    prefix = f"fast{os.getpid()}"
    spec = smoke_spec.with_timing(run_in=0.5, measurement=2.0).with_plan(break_every=1)
    screens, sock_counts = [], []

    def on_screen(name):  # the sockets are checked while the session runs
        screens.append(name)
        sock_counts.append(_assert_loopback_only([os.getpid()]))

    opts = SessionOptions(tmp_path, "S01", input_kind="virtual", fast=True,
                          config=_config(tmp_path, prefix), log=lambda s: None,
                          on_screen=on_screen)
    th, got = _connect_when_published([f"{prefix}-markers", f"{prefix}-signal"])
    assert Session(spec, opts).run() == 0  # complete
    th.join(30)
    marks = _markers(got[f"{prefix}-markers"].finish()[0])
    data, ts = got[f"{prefix}-signal"].finish()
    m = json.loads((tmp_path / "S01" / "session.json").read_text())
    _check_markers(marks, m, screens)
    (brk,) = [x for x in marks if x["event"] == "break"]
    first = m["plan"]["order"][0]
    assert brk["after_condition"] == m["breaks"][0]["after_condition"] == first
    assert (brk["planned_s"], brk["ended"]) == (m["breaks"][0]["planned_s"],
                                               m["breaks"][0]["ended"])
    # the break lies between the last run of the first condition and the first of the next
    events = [(x["event"], x.get("run_index")) for x in marks]
    last_first = max(r["run_index"] for r in m["runs"] if r["condition"] == first)
    i = events.index(("break", None))
    assert events.index(("run end", last_first)) < i < events.index(("run start", last_first + 1))
    assert [(x["event"], x.get("screen")) for x in marks][-3:] == [
        ("complete", None), ("screen", "finished"), ("session stop", None)]
    # training runs became measurement runs (re-filed after their markers): a run's
    # marker still leads to its file
    from experiment.lsl_xdf import marked_run

    assert any("recorded_phase" in r for r in m["runs"])
    for x in marks:
        if x["event"] == "run end":
            r = next(r for r in m["runs"] if r["run_index"] == x["run_index"])
            assert marked_run(tmp_path / "S01", x).path.name == r["file"]
    for r in m["runs"]:
        run, c = _check_signal(data, ts, tmp_path / "S01" / r["file"])
        assert c["clock"] == "pylsl.local_clock"
    assert len(data) == sum(r["n_samples"] for r in m["runs"])  # nothing else was pushed
    assert max(sock_counts) > 0


def _emg_outlet(name, rate, halt):
    """A fake 2-channel EMG stream: channel 0 counts the samples, channel 1 is its
    timestamp's fractional millisecond (any value the recorder must keep)."""
    info = pylsl.StreamInfo(name, "EMG", 2, rate, pylsl.cf_float32, f"{name}-test")
    chans = info.desc().append_child("channels")
    for lab in ("count", "level"):
        chans.append_child("channel").append_child_value("label", lab)
    out = pylsl.StreamOutlet(info)

    def push():
        i = 0
        t_next = time.perf_counter()
        while not halt.is_set():
            t_next += 10 / rate
            chunk = [[float(i + j), float((i + j) % 97)] for j in range(10)]
            out.push_chunk(chunk, pylsl.local_clock())
            i += 10
            time.sleep(max(t_next - time.perf_counter(), 0))

    th = threading.Thread(target=push, daemon=True)
    th.start()
    return out, th


def test_realtime_session_markers_signal_clock_and_emg_sidecar(tmp_path, smoke_spec):
    prefix = f"rt{os.getpid()}"
    emg = f"EMGtest{os.getpid()}"
    halt = threading.Event()
    _emg, emg_th = _emg_outlet(emg, 500.0, halt)
    spec = smoke_spec.with_timing(run_in=0.5, measurement=2.0)
    screens = []
    opts = SessionOptions(tmp_path, "S01", input_kind="virtual", headless=True,
                          stop_after_runs=2, config=_config(tmp_path, prefix, ["EMGtest*"]),
                          log=lambda s: None, on_screen=screens.append)
    th, got = _connect_when_published([f"{prefix}-signal", f"{prefix}-markers"])
    sess = Session(spec, opts)
    pids = []
    orig = sess._ensure_worker

    def ensure():  # note the control process to check its sockets too
        orig()
        if sess._worker is not None:
            pids.append(sess._worker._proc.pid)
            pids.append(os.getpid())
            pids[:] = pids[-2:]
            sock_counts.append(_assert_loopback_only(pids))

    sock_counts = []
    sess._ensure_worker = ensure
    try:
        assert sess.run() == 4
    finally:
        halt.set()
        emg_th.join()
    th.join(30)
    marks = _markers(got[f"{prefix}-markers"].finish()[0])
    data, ts = got[f"{prefix}-signal"].finish()
    m = json.loads((tmp_path / "S01" / "session.json").read_text())
    _check_markers(marks, m, screens)
    assert len(m["runs"]) == 2 and max(sock_counts) > 0
    for r in m["runs"]:
        run, c = _check_signal(data, ts, tmp_path / "S01" / r["file"])
        # the run's own clock: LSL time of step k = t_wall[k] + offset. Each sample is
        # stamped at its step's sampling instant, so this holds to the rounding of the
        # doubles (1 µs), however late a push ran on a loaded machine; the clocks' drift
        # over the run is within a step (microseconds on one PC)
        assert abs(c["drift"]) < 1 / run.meta["fs"]
        t_lsl = run.columns["t_wall"] + c["offset"]
        sel = (ts >= c["first_step"]) & (ts <= c["last_step"])
        np.testing.assert_allclose(ts[sel], t_lsl, rtol=0, atol=1e-6)
        # the EMG sidecar: listed in the manifest, samples inside the run's window, none lost
        assert r["lsl_sidecars"] == [f"{r['file'][:-len('.parquet')]}.lsl-{emg}.parquet"]
        df, meta = read_sidecar(tmp_path / "S01" / r["lsl_sidecars"][0])
        assert meta["stream"] == emg and meta["run_file"] == r["file"]
        assert list(df.columns) == ["lsl_time", "count", "level"]
        t = df["lsl_time"].to_numpy()
        assert t.size > 0
        # the run's span (experiment.lsl_record.run_window): half a step before the first step
        # to one step after the last
        assert t.min() >= c["first_step"] - 0.5 / run.meta["fs"]
        assert t.max() <= c["last_step"] + 1 / run.meta["fs"]
        count = df["count"].to_numpy()
        np.testing.assert_array_equal(np.diff(count), 1.0)  # contiguous: nothing dropped
        np.testing.assert_array_equal(df["level"].to_numpy(), count % 97)


def test_missing_pylsl_is_one_line_with_the_install_hint(tmp_path):
    code = ("import sys; sys.modules['pylsl'] = None\n"
            "from experiment.__main__ import main\n"
            f"sys.exit(main(['session', '--protocol', 'smoke', '--subject', 'S01', "
            f"'--data-dir', {str(tmp_path)!r}, '--input', 'virtual', '--fast', '--lsl']))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 2, p.stderr
    lines = [x for x in p.stderr.splitlines() if x.strip() and "warning:" not in x]
    assert len(lines) == 1 and 'pip install "manctl[lsl]"' in lines[0], p.stderr
    assert not (tmp_path / "S01").exists()  # refused before anything was recorded


def test_lsl_config_keys_are_checked(tmp_path):
    p = tmp_path / "lab.toml"
    p.write_text('[lsl]\nrecord = "EMG*"\n')
    with pytest.raises(Exception, match=r"\[lsl\].*record"):
        load_config(p)
    p.write_text('[lsl]\nprefix = "a b"\n')
    with pytest.raises(Exception, match=r"prefix='a b' is invalid"):
        load_config(p)
    p.write_text('[lsl]\nenabled = true\nrecord = ["EMG*"]\n')
    assert load_config(p).lsl == LslConfig(enabled=True, record=("EMG*",))


# ---------------------------------------------------------------- XDF and run events
def test_xdf_writer_is_read_back_by_pyxdf_exactly(tmp_path):
    # the tests' XDF writer against the reader the docs use: numbers, strings, time
    # stamps and clock offsets come back as written (offsets: pyxdf adds their fit)
    import pyxdf

    from tests.experiment.xdf_writer import XdfWriter

    sig = pylsl.StreamInfo("sig", "ManualControl", 2, 100.0, pylsl.cf_float32, "s")
    mrk = pylsl.StreamInfo("mrk", "Markers", 1, pylsl.IRREGULAR_RATE, pylsl.cf_string, "m")
    w = XdfWriter(tmp_path / "t.xdf")
    w.stream_header(1, sig.as_xml())
    w.stream_header(7, mrk.as_xml())
    t = 1000.0 + np.arange(300) / 100.0
    vals = np.stack([np.sin(t), t - 1000.0], axis=1).astype(np.float32)
    w.samples(1, pylsl.cf_float32, t[:200], vals[:200])
    w.samples(7, pylsl.cf_string, [1000.5, 1001.25], [['{"event": "ä"}'], ["x" * 300]])
    w.samples(1, pylsl.cf_float32, t[200:], vals[200:])
    for sid in (1, 7):
        w.clock_offset(sid, 1000.0, 0.25)
        w.clock_offset(sid, 1003.0, 0.25)
    w.stream_footer(1, t[0], t[-1], 300, [(1000.0, 0.25), (1003.0, 0.25)])
    w.stream_footer(7, 1000.5, 1001.25, 2, [(1000.0, 0.25), (1003.0, 0.25)])
    w.close()
    raw, header = pyxdf.load_xdf(str(tmp_path / "t.xdf"), synchronize_clocks=False,
                                 dejitter_timestamps=False)
    assert header["info"]["version"] == ["1.0"]
    by = {s["info"]["name"][0]: s for s in raw}
    np.testing.assert_array_equal(by["sig"]["time_stamps"], t)
    np.testing.assert_array_equal(by["sig"]["time_series"], vals)
    assert by["mrk"]["time_series"] == [['{"event": "ä"}'], ["x" * 300]]
    assert by["sig"]["footer"]["info"]["sample_count"] == ["300"]
    synced, _ = pyxdf.load_xdf(str(tmp_path / "t.xdf"), dejitter_timestamps=False)
    by = {s["info"]["name"][0]: s for s in synced}
    # a constant offset of 0.25 s is added exactly (a float64 sum: within 1e-9 s)
    np.testing.assert_allclose(by["sig"]["time_stamps"], t + 0.25, rtol=0, atol=1e-9)
    np.testing.assert_allclose(by["mrk"]["time_stamps"], [1000.75, 1001.5], rtol=0, atol=1e-9)


def _docs_xdf_snippet():
    """The Python block of docs/experiment.md, "Reading the XDF next to the run files"."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "experiment.md").read_text()
    part = text[text.index("### Reading the XDF next to the run files"):]
    start = part.index("```python\n") + len("```python\n")
    return part[start:part.index("```\n", start)]


def test_esc_and_joystick_lost_are_markers_and_the_xdf_reads_as_the_docs_show(
        tmp_path, smoke_spec, sdl):
    # One real-time run with a joystick: Esc after step 40 and N (continue) after step
    # 70, the stick pulled out after step 100 (the run ends invalid with 101 rows) and
    # plugged in again on the reconnect screen; then the session stops (stop_after_runs).
    # A recorder takes the session's marker and signal streams and a fake EMG stream into
    # an XDF file (tests/experiment/xdf_writer.py), and the docs' snippet reads it.
    from dataclasses import replace

    import pygame

    from experiment.config import JoystickConfig
    from hoid.exitcodes import ExitCode

    from tests.experiment.xdf_writer import XdfRecorder

    pid = os.getpid()
    prefix, emg = f"xdf{pid}", f"EMG-forearm{pid}"
    halt = threading.Event()
    _emg, emg_th = _emg_outlet(emg, 500.0, halt)
    spec = smoke_spec.with_timing(run_in=0.5, measurement=1.5)
    fs = spec.timing.fs
    vj = sdl()

    def on_step(k):  # in the control process
        vj.set_axis(1, 0.5 * np.sin(k / 10.0))
        if k in (40, 70):
            key = pygame.K_ESCAPE if k == 40 else pygame.K_n
            pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=key, mod=0, unicode=""))
        elif k == 100:
            vj.detach()

    cfg = replace(_config(tmp_path, prefix), joystick=JoystickConfig(axis=1, sign=-1, gain=2.0))
    screens = []

    def on_screen(name):
        screens.append(name)
        if name == "reconnect":
            sdl()

    opts = SessionOptions(tmp_path, "S03", input_kind="joystick", headless=True, config=cfg,
                          on_step=on_step, log=lambda s: None, on_screen=on_screen,
                          stop_after_runs=1, reconnect_timeout=30.0)
    subj = tmp_path / "S03"
    subj.mkdir()
    rec = XdfRecorder(subj / "S03.xdf", [f"{prefix}-signal", emg, f"{prefix}-markers"])
    rec.start()
    try:
        assert Session(spec, opts).run() == ExitCode.RESUMABLE
    finally:
        halt.set()
        emg_th.join()
    got = rec.finish()
    m = json.loads((subj / "session.json").read_text())
    (r,) = m["runs"]
    assert (r["status"], r["n_samples"]) == ("invalid", 101)
    run = rf.read_run(subj / r["file"])
    c = run.meta["lsl_clock"]

    # what the recorder's inlets received: every marker in order, as the manifest has them
    marks = _markers(got[f"{prefix}-markers"][0])
    mark_t = got[f"{prefix}-markers"][1]
    _check_markers(marks, m, screens)
    ev = [(x["event"], x.get("k"), x.get("answer")) for x in marks
          if x["event"] in ("run start", "esc pressed", "esc answered", "joystick lost",
                            "joystick reconnected", "run end", "stopped")]
    assert ev == [("run start", None, None), ("esc pressed", 41, None),
                  ("esc answered", 71, "continue"), ("joystick lost", 101, None),
                  ("run end", None, None), ("joystick reconnected", None, None),
                  ("stopped", None, None)]  # "joystick lost" once, at its step
    assert marks[-2]["reason"] == "stop_after_runs"
    sig_data, sig_t = got[f"{prefix}-signal"]
    _check_signal(sig_data, sig_t, run.path)
    for x, t in zip(marks, mark_t):
        if x["event"] in ("esc pressed", "esc answered", "joystick lost"):
            assert x["run_file"] == r["file"] and x["run_index"] == r["run_index"]
            assert t == x["lsl_time"]  # stamped when the control process handled it
            k = x["k"]  # handled in step k's slot: after its sampling instant (the
            if k < len(run):  # stamp of its sample), before step k + 1's
                assert sig_t[k] < t < sig_t[k + 1]
            else:  # it ended the run: handled at the slot of step k, one step later (plus
                # that slot's lateness; 0.1 s is a tripwire, not a timing claim)
                assert k == len(run) and sig_t[k - 1] < t < sig_t[k - 1] + 1 / fs + 0.1
    # the manifest's events: the same three, same fields
    runev = [e for e in m["events"] if e.get("run_index") == r["run_index"]]
    assert [(e["what"], e["k"], e["lsl_time"]) for e in runev] == [
        (x["event"], x["k"], x["lsl_time"]) for x in marks if "lsl_time" in x]

    # the docs' snippet on the XDF file, as printed (only the folder and names changed)
    code = _docs_xdf_snippet()
    for old, new in (('Path("data/S03")', f"Path({str(subj)!r})"),
                     ('"manctl-', f'"{prefix}-'), ('"EMG-forearm"', f'"{emg}"')):
        assert old in code, old
        code = code.replace(old, new)
    ns = {}
    exec(compile(code, "docs/experiment.md", "exec"), ns)
    (one,) = ns["runs"].values()
    t_sig, rows = one["signal"]
    # the run file's rows placed on the XDF time line are the XDF signal stream's samples
    assert rows.shape == (101, len(SIGNAL_CHANNELS))
    np.testing.assert_array_equal(rows[:, 5], run["k"].astype(np.float32))
    for j, name in enumerate(SIGNAL_CHANNELS[:5]):
        np.testing.assert_array_equal(rows[:, j], run[name].astype(np.float32))
    assert np.max(np.abs(t_sig - one["t_step"])) < 1 / fs
    # the XDF time line is the session PC's clock plus the recorder's measured offsets
    # (microseconds on one PC; 1 ms: a tripwire for an offset applied wrongly)
    np.testing.assert_allclose(t_sig, sig_t, rtol=0, atol=1e-3)
    # the Esc and its answer from the XDF: in order, at their steps, inside the run
    assert [e[1:] for e in ns["esc"]] == [(r["file"], 41, "esc pressed", None),
                                          (r["file"], 71, "esc answered", "continue")]
    for t, *_ in ns["esc"]:
        assert one["t_step"][0] < t < one["t_step"][-1]
    # the EMG during the run: contiguous, inside its span, interpolated at each step
    t_emg, x_emg = one["emg"]
    assert t_emg.size > 0.8 * 500.0 * len(run) / fs
    assert t_emg.min() >= c["first_step"] - 0.5 / fs - 1e-3
    assert t_emg.max() <= c["last_step"] + 1 / fs + 1e-3
    np.testing.assert_array_equal(np.diff(x_emg[:, 0]), 1.0)
    assert one["emg_at_steps"].shape == (101,)
