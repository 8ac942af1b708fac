"""Scale-out that stays private: a Dask scheduler over TLS with the lab's certificate
authority, on loopback, with certificates made here by the openssl command line.

A plain-TCP scheduler on a network runs any code anybody who reaches it sends; the
command lines accept tcp:// for loopback only and tls:// with a security file."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from hoid.errors import HoidError, ParameterError
from hoid.exitcodes import ExitCode
from hoid.parallel import close, connect, load_security

ROOT = Path(__file__).resolve().parents[1]
RUN_V1 = ROOT / "tests" / "data" / "runfile_v1" / "S02"
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "SDL_VIDEODRIVER": "dummy"}


def _ca(folder: Path, name: str) -> Path:
    """A certificate authority and one machine certificate for 127.0.0.1 signed by it;
    returns the security file naming them."""
    folder.mkdir(parents=True)
    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
    run = lambda *a: subprocess.run(["openssl", *a], cwd=folder, check=True,  # noqa: E731
                                    capture_output=True, timeout=60)
    run("req", "-x509", *ec, "-keyout", "ca-key.pem", "-out", "ca.pem", "-days", "2",
        "-subj", f"/CN={name} CA")
    run("req", *ec, "-keyout", "node-key.pem", "-out", "node.csr", "-subj", "/CN=127.0.0.1")
    (folder / "ext.cnf").write_text("subjectAltName=IP:127.0.0.1,DNS:localhost\n")
    run("x509", "-req", "-in", "node.csr", "-CA", "ca.pem", "-CAkey", "ca-key.pem",
        "-CAcreateserial", "-out", "node.pem", "-days", "2", "-extfile", "ext.cnf")
    sec = folder / "dask.toml"
    sec.write_text('ca_file = "ca.pem"\ncert = "node.pem"\nkey = "node-key.pem"\n')
    return sec


@pytest.fixture(scope="module")
def tls(tmp_path_factory):
    """(scheduler address, security file of its CA, security file of another CA)."""
    from distributed import LocalCluster

    base = tmp_path_factory.mktemp("tls")
    lab, other = _ca(base / "lab", "lab"), _ca(base / "other", "other")
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tls://",
                      host="127.0.0.1", security=load_security(lab),
                      dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tls://127.0.0.1:")
        yield cluster.scheduler_address, lab, other


def _cli(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, env=ENV,
                          timeout=timeout, cwd=ROOT)


def _one_line(p: subprocess.CompletedProcess, code: int, *needles: str) -> None:
    lines = [x for x in p.stderr.splitlines() if x.strip()]
    assert p.returncode == code, (p.returncode, p.stderr[-2000:])
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    for n in needles:
        assert n in lines[0], lines[0]


def test_batch_over_tls_with_the_lab_certificate(tls, tmp_path):
    address, lab, _ = tls
    shutil.copytree(RUN_V1, tmp_path / "data" / "S02")
    p = _cli("-m", "analysis", "batch", str(tmp_path / "data"), "--out", str(tmp_path / "out"),
             "--scheduler", address, "--security", str(lab), "--quiet", "--no-report",
             "--methods", "CLDF_t")
    assert p.returncode == ExitCode.OK, p.stdout + p.stderr
    assert f"on scheduler {address}" in p.stdout
    assert (tmp_path / "out" / "S02" / "summary.parquet").is_file()


def _frequency_data(path: Path) -> Path:
    """A FrequencyData file of the Paper II DI preview model (``hoid ssid``'s input)."""
    from hoid.forcing import load_forcing
    from hoid.models.operator import PreviewModel
    from hoid.models.plants import double_integrator
    from hoid.simulate import simulate_frequency

    model = PreviewModel("DI", "preview")
    truth = dict(K_e=0.33, T_Le=1.27, tau_v=0.33, omega_nms=7.4, zeta_nms=0.13, K_f=0.95,
                 tau_f=1.05, T_lf=1.15)
    simulate_frequency(double_integrator(5.0), model, model.vector(truth),
                       load_forcing("bentinck2020").targets[0],
                       meta={"preview_time": 2.0}).to_parquet(path)
    return path


def test_ssid_over_tls_with_the_lab_certificate(tls, tmp_path, capsys):
    """``hoid ssid`` searches its pool on the TLS scheduler, as typed, with the same
    answer as in this process; without the lab's certificate it is refused."""
    import json

    from hoid.ssid.cli import main

    address, lab, other = tls
    fd = _frequency_data(tmp_path / "fd.parquet")
    p = _cli("-m", "hoid", "ssid", str(fd), "--density", "1", "--json", "--scheduler", address,
             "--security", str(lab))
    assert p.returncode == ExitCode.OK, p.stderr[-2000:]
    remote = json.loads(p.stdout)
    assert remote["extra"]["dask_partitions"] >= 1  # the search ran on the cluster's workers
    capsys.readouterr()
    assert main([str(fd), "--density", "1", "--json"]) == ExitCode.OK
    here = json.loads(capsys.readouterr().out)
    assert "dask_partitions" not in here["extra"]
    assert remote["params"] == here["params"] and remote["cost"] == here["cost"]
    rc, line = _main(capsys, "hoid", "ssid", str(fd), "--scheduler", address)
    assert rc == ExitCode.USAGE and "needs --security" in line
    rc, line = _main(capsys, "hoid", "ssid", str(fd), "--scheduler", address,
                     "--security", str(other))
    assert rc == ExitCode.DATA and "TLS handshake failed" in line
    rc, line = _main(capsys, "hoid", "ssid", str(fd), "--security", str(lab))
    assert rc == ExitCode.USAGE and "--security needs --scheduler" in line


def _main(capsys, module: str, *argv: str) -> tuple[int, str]:
    """The command line in this process (as typed, without the interpreter start-up)."""
    import importlib

    capsys.readouterr()
    try:
        rc = importlib.import_module(f"{module}.__main__").main(list(argv))
    except SystemExit as exc:  # argparse refuses a value: one line, exit status 2
        rc = exc.code
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return rc, lines[0]


def test_tls_scheduler_refuses_what_is_not_of_its_ca(tls, tmp_path, capsys):
    address, lab, other = tls
    (tmp_path / "data" / "S02").mkdir(parents=True)
    shutil.copy(RUN_V1 / "S02_DI-t_meas_r002.parquet", tmp_path / "data" / "S02")
    base = ["batch", str(tmp_path / "data"), "--out", str(tmp_path / "o"), "--quiet",
            "--scheduler"]
    # no certificate: refused before connecting (a usage mistake)
    rc, line = _main(capsys, "analysis", *base, address)
    assert rc == ExitCode.USAGE and "needs --security" in line
    # a certificate of another authority: the handshake fails, one line
    rc, line = _main(capsys, "analysis", *base, address, "--security", str(other))
    assert rc == ExitCode.DATA and "TLS handshake failed" in line
    # the certificates are for TLS: with tcp:// they are refused
    rc, line = _main(capsys, "analysis", *base, address.replace("tls://", "tcp://"),
                     "--security", str(lab))
    assert rc == ExitCode.USAGE and "allowed: tls://127.0.0.1" in line
    assert not (tmp_path / "o" / "S02").exists()


def test_plain_tcp_is_for_loopback_only_and_bad_values_are_usage_errors(tmp_path, capsys):
    (tmp_path / "d" / "S02").mkdir(parents=True)
    shutil.copy(RUN_V1 / "S02_DI-t_meas_r002.parquet", tmp_path / "d" / "S02")
    base = ["batch", str(tmp_path / "d"), "--out", str(tmp_path / "o"), "--quiet"]
    cases = [  # (extra options, words of the one line)
        # refused before any connection is tried: 10.0.0.5 is never reached
        (["--scheduler", "tcp://10.0.0.5:8786"],
         ["plain TCP is allowed to loopback only", "tls://10.0.0.5:8786"]),
        (["--scheduler", "not-an-address"], ["not an address"]),
        (["--scheduler", "inproc://x"], ["inproc://x"]),
        (["--workers", "0"], ["--workers 0", "from 1 to 1024"]),
        (["--workers", "100000"], ["--workers 100000", "from 1 to 1024"]),
        (["--threads", "0"], ["--threads 0", "from 1 to 1024"]),
        (["--security", str(tmp_path / "none.toml")], ["--security needs --scheduler"]),
    ]
    for extra, words in cases:
        rc, line = _main(capsys, "analysis", *base, *extra)
        assert rc == ExitCode.USAGE, (extra, line)
        assert all(w in line for w in words), (extra, line)
    assert not (tmp_path / "o" / "S02").exists()
    # a study's client goes through the same door
    rc, line = _main(capsys, "hoid", "study", "paper2", "--quick", "--out", str(tmp_path / "st"),
                     "--scheduler", "tls://127.0.0.1:9")
    assert rc == ExitCode.USAGE and "needs --security" in line


def test_study_client_runs_tasks_over_tls(tls):
    from hoid.studies.runner import make_client

    address, lab, other = tls
    client = make_client(scheduler=address, security=lab)
    try:
        assert client.submit(pow, 3, 4, pure=False).result(timeout=60) == 81
    finally:
        close(client, None)
    with pytest.raises(HoidError, match="TLS handshake failed"):
        connect(address, security=other)


def test_security_file_is_checked(tmp_path):
    bad = tmp_path / "s.toml"
    bad.write_text('ca_file = "ca.pem"\ncert = "c.pem"\nkee = "k.pem"\n')
    with pytest.raises(ParameterError, match="unknown key.*kee.*missing key"):
        load_security(bad)
    bad.write_text('ca_file = "ca.pem"\ncert = "c.pem"\nkey = "k.pem"\n')
    with pytest.raises(ParameterError, match="ca_file = 'ca.pem': no such file"):
        load_security(bad)
