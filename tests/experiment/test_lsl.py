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
    for r in m["runs"]:
        want += [("run start", r["file"], r["run_index"]), ("run end", r["file"], r["run_index"])]
    assert [(x["event"], x["run_file"], x["run_index"]) for x in runs] == want
    for x in runs:
        r = next(r for r in m["runs"] if r["run_index"] == x["run_index"])
        if x["event"] == "run start":
            assert (x["condition"], x["phase"]) == (r["condition"], r["phase"])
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


def test_fast_session_markers_and_signal_over_loopback(tmp_path, smoke_spec):
    prefix = f"fast{os.getpid()}"
    spec = smoke_spec.with_timing(run_in=0.5, measurement=2.0)
    screens = []
    opts = SessionOptions(tmp_path, "S01", input_kind="virtual", fast=True, stop_after_runs=2,
                          config=_config(tmp_path, prefix), log=lambda s: None,
                          on_screen=screens.append)
    th, got = _connect_when_published([f"{prefix}-markers", f"{prefix}-signal"])
    assert Session(spec, opts).run() == 4  # stopped after 2 runs, resumable
    th.join(30)
    marks = _markers(got[f"{prefix}-markers"].finish()[0])
    data, ts = got[f"{prefix}-signal"].finish()
    m = json.loads((tmp_path / "S01" / "session.json").read_text())
    _check_markers(marks, m, screens)
    assert len(m["runs"]) == 2
    for r in m["runs"]:
        run, c = _check_signal(data, ts, tmp_path / "S01" / r["file"])
        assert c["clock"] == "pylsl.local_clock"
    assert len(data) == sum(r["n_samples"] for r in m["runs"])  # nothing else was pushed
    assert _assert_loopback_only([os.getpid()]) > 0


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
        # the run's own clock: LSL time of step k = t_wall[k] + offset, to within a step
        assert abs(c["drift"]) < 1 / run.meta["fs"]
        t_lsl = run.columns["t_wall"] + c["offset"]
        sel = (ts >= c["first_step"]) & (ts <= c["last_step"])
        assert np.max(np.abs(ts[sel] - t_lsl)) < 1 / run.meta["fs"]
        # the EMG sidecar: listed in the manifest, samples inside the run's window, none lost
        assert r["lsl_sidecars"] == [f"{r['file'][:-len('.parquet')]}.lsl-{emg}.parquet"]
        df, meta = read_sidecar(tmp_path / "S01" / r["lsl_sidecars"][0])
        assert meta["stream"] == emg and meta["run_file"] == r["file"]
        assert list(df.columns) == ["lsl_time", "count", "level"]
        t = df["lsl_time"].to_numpy()
        assert t.size > 0
        assert t.min() >= c["first_step"] and t.max() <= c["last_step"] + 1 / run.meta["fs"]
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
