"""The one place the suite starts a Dask cluster or connects to one.

A local cluster binds its scheduler, workers and (optional) dashboard to the loopback
interface only, so a batch or study on a shared lab machine never listens on the host's
external address. A remote scheduler address is checked before use, with a one-line error
when it cannot be reached.

Several machines talk to each other over TLS only: a Dask scheduler runs the code any
client sends it, so one that anybody on the network can reach is a way into every
machine of the cluster.  ``tls://HOST:PORT`` with a security file
(:func:`load_security`: one certificate authority shared by the lab, and this machine's
certificate and key signed by it) makes scheduler, workers and clients prove to each
other that they hold a certificate of that authority, and encrypts what they send.
Plain ``tcp://`` is accepted for loopback addresses only (a cluster of this machine).
"""

from __future__ import annotations

import ipaddress
import os
import socket
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

from hoid.errors import HoidError, ParameterError

__all__ = ["LOOPBACK", "local_cluster", "connect", "close", "check_address", "load_security",
           "check_counts", "add_scheduler_options", "worker_environ", "MAX_WORKERS", "MAX_THREADS",
           "SECURITY_KEYS"]

#: largest worker count of a LocalCluster (a machine's cores, many times over)
MAX_WORKERS = 1024
#: largest thread count per worker
MAX_THREADS = 1024
#: keys of a security file (TOML): file paths, relative ones from the file's folder
SECURITY_KEYS = ("ca_file", "cert", "key")

#: the interface local clusters bind to
LOOPBACK = "127.0.0.1"


def add_scheduler_options(parser: Any, *, default: str) -> None:
    """Add ``--scheduler ADDRESS`` and ``--security FILE`` to a command line's parser: the
    one wording of every command that can run on an existing Dask scheduler
    (:func:`connect`, :func:`load_security`). ``default``: what the command does without
    ``--scheduler``, e.g. ``"a LocalCluster"``."""
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="address of an existing Dask scheduler: tls://HOST:PORT with "
                             f"--security, or tcp://127.0.0.1:PORT (default: {default})")
    parser.add_argument("--security", metavar="FILE",
                        help="TOML file naming the lab's CA certificate and this machine's "
                             "certificate and key (ca_file, cert, key) for a tls:// scheduler")


def check_counts(n_workers: int, threads_per_worker: int = 1) -> None:
    """Refuse a worker or thread count outside 1..:data:`MAX_WORKERS` / :data:`MAX_THREADS`
    (:class:`~hoid.errors.ParameterError`, exit status 2)."""
    if isinstance(n_workers, bool) or not isinstance(n_workers, int) \
            or not 1 <= n_workers <= MAX_WORKERS:
        raise ParameterError(f"--workers {n_workers!r} is not allowed; allowed: an integer "
                             f"1..{MAX_WORKERS}")
    if isinstance(threads_per_worker, bool) or not isinstance(threads_per_worker, int) \
            or not 1 <= threads_per_worker <= MAX_THREADS:
        raise ParameterError(f"--threads {threads_per_worker!r} is not allowed; allowed: an "
                             f"integer 1..{MAX_THREADS}")


def local_cluster(n_workers: int, *, threads_per_worker: int = 1, processes: bool = True,
                  dashboard: bool = False) -> Any:
    """A :class:`distributed.LocalCluster` bound to the loopback interface.

    Parameters
    ----------
    n_workers : int
        Number of workers (>= 1).
    threads_per_worker : int
        Threads of each worker (>= 1).
    processes : bool
        Workers as processes (default) or as threads of this process.
    dashboard : bool
        Serve the diagnostic dashboard on a free loopback port (its URL is
        ``cluster.dashboard_link``); off by default.
    """
    import dask
    from distributed import LocalCluster

    check_counts(n_workers, threads_per_worker)
    # threads-only clusters talk over inproc:// and listen nowhere; process workers and
    # their scheduler listen on TCP, on loopback only
    # (the HTTP servers of scheduler and workers start even without a dashboard: they
    # serve /health and /metrics, so they are given a loopback address too)
    where = {"host": LOOPBACK} if processes else {}
    with dask.config.set({"distributed.nanny.pre-spawn-environ": worker_environ()}):
        return LocalCluster(n_workers=n_workers, threads_per_worker=threads_per_worker,
                            processes=processes, **where,
                            dashboard_address=f"{LOOPBACK}:0",
                            worker_dashboard_address=f"{LOOPBACK}:0",
                            scheduler_kwargs={"dashboard": bool(dashboard)})


def worker_environ() -> dict[str, Any]:
    """Environment the nanny gives each worker process of a :func:`local_cluster`: Dask's
    (one BLAS/OpenMP thread per worker) without its ``MALLOC_TRIM_THRESHOLD_``.

    Dask fixes glibc's trim threshold at 64 KiB so that long-lived workers hand freed
    memory back to the OS. Fixing it also turns off glibc's sliding mmap threshold, so
    every array above 128 KiB is mapped anew and its pages faulted in and zeroed on each
    allocation: the fits of a study made ≈ 23 000 page faults per task that way, ≈ 12 %
    of a worker's CPU spent in the kernel (docs/benchmarks.md, "Worker memory
    allocation"). A study's or batch's workers hold bounded working sets (a few hundred
    MB), so glibc's default suits them. A ``MALLOC_TRIM_THRESHOLD_`` set in this
    process's environment still reaches the workers (they inherit it).
    """
    import dask
    import distributed  # noqa: F401 - registers the distributed configuration

    env = dict(dask.config.get("distributed.nanny.pre-spawn-environ", default={}) or {})
    env.pop("MALLOC_TRIM_THRESHOLD_", None)  # one set in this environment is inherited
    return env


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_address(address: str, *, timeout: float = 5.0, tls: bool = False,
                  ssl_context: Any = None) -> str:
    """Return ``address`` as ``tcp://host:port`` or ``tls://host:port`` if a TCP
    connection to it opens within ``timeout`` s (with ``ssl_context``, and a TLS
    handshake on it succeeds: the scheduler's certificate is checked).

    Raises
    ------
    ParameterError
        Not an address of the form ``tcp://HOST:PORT`` or ``tls://HOST:PORT``; plain
        ``tcp://`` to an address that is not loopback; ``tls://`` without a security file
        (``tls=False``) or a security file with ``tcp://``.
    HoidError
        Nothing listens there.
    """
    text = address.strip() if "://" in address else f"tcp://{address.strip()}"
    scheme = text.split("://", 1)[0]
    if scheme == "inproc" and not tls:
        return text  # a cluster of this process (the API, tests): nothing listens, no probe
    if scheme not in ("tcp", "tls"):
        raise ParameterError(f"--scheduler {address!r}: allowed: tls://HOST:PORT (with "
                             "--security FILE) or tcp://127.0.0.1:PORT (this machine)")
    try:
        url = urlparse(text)
        host, port = url.hostname, url.port
    except ValueError:
        host = port = None
    if not host or port is None:
        raise ParameterError(f"--scheduler {address!r} is not an address; allowed: "
                             "tls://HOST:PORT or tcp://127.0.0.1:PORT")
    if scheme == "tcp" and tls:
        raise ParameterError(f"--scheduler {address!r} with --security: allowed: "
                             f"tls://{host}:{port} (the certificates are for TLS)")
    if scheme == "tls" and not tls:
        raise ParameterError(f"--scheduler {address!r} needs --security FILE (the lab's CA "
                             "certificate and this machine's certificate and key)")
    if scheme == "tcp" and not _is_loopback(host):
        raise ParameterError(f"--scheduler {address!r}: plain TCP is allowed to loopback "
                             "only (an unauthenticated scheduler runs any code it is sent); "
                             f"allowed: tls://{host}:{port} with --security FILE "
                             "(docs/analysis.md, several machines)")
    try:
        with socket.create_connection((host, port), timeout=timeout) as sock:
            if ssl_context is not None:  # a whole handshake: certificates checked both ways
                import ssl

                try:
                    with ssl_context.wrap_socket(sock, server_hostname=host):
                        pass  # wrap_socket completes the handshake
                except ssl.SSLError as exc:
                    raise HoidError(f"--scheduler {address!r}: the TLS handshake failed "
                                    f"({exc.reason or exc}); allowed: a scheduler whose "
                                    "certificate is signed by the security file's CA, for "
                                    f"the name {host}") from None
    except OSError as exc:
        raise HoidError(f"--scheduler {address!r}: no Dask scheduler reachable at "
                        f"{host}:{port} ({exc.strerror or exc})") from None
    return text


def load_security(path: str | os.PathLike) -> Any:
    """The :class:`distributed.security.Security` of a security file (TOML)::

        ca_file = "ca.pem"        # the lab's certificate authority (PEM)
        cert = "node.pem"         # this machine's certificate, signed by it (PEM)
        key = "node-key.pem"      # its private key (PEM; readable by its owner only)

    Relative paths are taken from the file's folder.  The same three files serve the
    scheduler, the workers (``dask scheduler|worker --tls-ca-file … --tls-cert …
    --tls-key …``) and the client; encryption is required.

    Raises
    ------
    ParameterError
        The file is missing or invalid, a key is unknown or missing, or a named file does
        not exist.
    """
    from distributed.security import Security

    from hoid.tomlfile import read_toml

    p = Path(path)
    data, _ = read_toml(p, what="security file", error=ParameterError)
    unknown = sorted(set(data) - set(SECURITY_KEYS))
    missing = [k for k in SECURITY_KEYS if k not in data]
    if unknown or missing:
        raise ParameterError(f"security file {p}: "
                             + (f"unknown key(s) {', '.join(unknown)}; " if unknown else "")
                             + (f"missing {', '.join(missing)}; " if missing else "")
                             + f"allowed: {', '.join(SECURITY_KEYS)} (paths of PEM files)")
    files = {}
    for k in SECURITY_KEYS:
        v = data[k]
        if not isinstance(v, str) or not v:
            raise ParameterError(f"security file {p}: {k} = {v!r}; allowed: a path (string)")
        f = Path(v) if Path(v).is_absolute() else p.parent / v
        if not f.is_file():
            raise ParameterError(f"security file {p}: {k} = {v!r}: no such file ({f})")
        files[k] = str(f.resolve())
    # one certificate per machine serves each role it may take
    roles = {f"tls_{r}_{part}": files[part] for r in ("client", "scheduler", "worker")
             for part in ("cert", "key")}
    return Security(tls_ca_file=files["ca_file"], require_encryption=True, **roles)


def connect(scheduler: str | None = None, *, n_workers: int = 2, threads_per_worker: int = 1,
            processes: bool = True, dashboard: bool = False,
            security: str | os.PathLike | None = None, timeout: float = 20.0
            ) -> tuple[Any, Any]:
    """A Dask client and the cluster this call started (``None`` for a remote scheduler).

    ``scheduler`` ``tls://HOST:PORT`` needs ``security`` (a security file, see
    :func:`load_security`); ``tcp://`` is for loopback addresses only.  Close both with
    :func:`close`.
    """
    from distributed import Client

    if security is not None and not scheduler:
        raise ParameterError("--security needs --scheduler tls://HOST:PORT (a local cluster "
                             "listens on loopback only and needs no certificates)")
    if scheduler:
        sec = load_security(security) if security is not None else None
        ctx = sec.get_connection_args("client")["ssl_context"] if sec is not None else None
        address = check_address(scheduler, tls=sec is not None, ssl_context=ctx)
        try:
            return Client(address, security=sec, timeout=timeout), None
        except ValueError as exc:  # an inproc:// address of no cluster of this process
            raise ParameterError(f"--scheduler {scheduler!r}: no cluster of this process has "
                                 "that address; allowed: tls://HOST:PORT or "
                                 "tcp://127.0.0.1:PORT") from None
        except (OSError, TimeoutError) as exc:
            why = " ".join(str(exc).split()) or type(exc).__name__
            raise HoidError(f"--scheduler {scheduler!r}: the scheduler did not accept this "
                            f"client within {timeout:g} s ({why[:200]}); allowed: a "
                            "scheduler of the same certificate authority") from None
    cluster = local_cluster(n_workers, threads_per_worker=threads_per_worker,
                            processes=processes, dashboard=dashboard)
    return Client(cluster), cluster


def close(client: Any, cluster: Any, *, worker_timeout: float = 60.0) -> None:
    """Close a client and the local cluster it was given (in that order: workers are
    retired before the scheduler, so a clean shutdown prints nothing).

    Worker processes that hold large heaps can take longer to exit than the nanny's
    default 4 s (it then logs "still alive ... killing"); they are given
    ``worker_timeout`` seconds first.
    """
    if client is not None:
        client.close()
    if cluster is not None:
        workers = list(getattr(cluster, "workers", {}).values())
        if workers and hasattr(cluster, "sync"):
            import asyncio

            async def _stop() -> None:
                await asyncio.gather(*(w.close(timeout=worker_timeout, reason="cluster-close")
                                       for w in workers if hasattr(w, "close")))

            try:
                cluster.sync(_stop)
            except Exception:  # already closing or closed: cluster.close() finishes the job
                pass
        cluster.close()
