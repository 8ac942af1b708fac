"""Worker processes of the suite's LocalCluster keep glibc's own allocation thresholds.

Dask fixes ``MALLOC_TRIM_THRESHOLD_`` for its workers, which makes every array above
128 KiB be mapped and faulted in anew on each allocation; :func:`hoid.parallel.worker_environ`
leaves it out. The check counts page faults (the kernel's count, not a timing) of the
same allocation loop in a worker and in a process that has Dask's setting.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from hoid.parallel import close, connect, worker_environ

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="glibc's malloc thresholds are Linux behaviour")

# 400 allocations of 1 MiB, each written and freed: with a fixed trim threshold each is a
# fresh mapping (256 pages faulted); with glibc's sliding threshold the heap is reused
_LOOP = """
import resource, numpy as np
def faults():
    r0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(400):
        a = np.empty(2**17); a[:] = 1.0; del a
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - r0
"""


def _faults_in_worker() -> tuple[int, dict]:
    ns: dict = {}
    exec(_LOOP, ns)
    return ns["faults"](), {k: os.environ.get(k) for k in ("MALLOC_TRIM_THRESHOLD_", "OMP_NUM_THREADS")}


def test_workers_keep_glibcs_thresholds_and_dasks_thread_limits():
    env = worker_environ()
    assert "MALLOC_TRIM_THRESHOLD_" not in env
    assert str(env.get("OMP_NUM_THREADS")) == "1"  # Dask's one BLAS thread per worker stays
    client, cluster = connect(n_workers=1)
    try:
        (worker_faults, worker_env), = client.run(_faults_in_worker).values()
    finally:
        close(client, cluster)
    assert worker_env == {"MALLOC_TRIM_THRESHOLD_": None, "OMP_NUM_THREADS": "1"}
    # baseline in the same test: the same loop under Dask's own setting
    out = subprocess.run([sys.executable, "-c", _LOOP + "print(faults())"], capture_output=True,
                         text=True, timeout=120, check=True,
                         env={**os.environ, "MALLOC_TRIM_THRESHOLD_": "65536"})
    trimmed = int(out.stdout)
    assert trimmed >= 400 * 200  # each 1 MiB (256 pages) allocation faulted in again
    assert worker_faults < trimmed / 20, (worker_faults, trimmed)
