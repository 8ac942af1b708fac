"""Scale-out of the SSID pool over Dask workers with a min-reduce.

The rational-combo range ``[0, n_combos)`` is cut into ``n_partitions`` contiguous
ranges; each task scans its range with the serial kernels (one core per task; numba's
parallel pools are not re-entrant from several worker threads) and returns its top-K
and counts, a few kilobytes.  The client merges the top-K lists (a min-reduce with the
canonical-index tie-break) and refines in float64 exactly as the local search does, so
the answer is identical to the serial one.
"""

from __future__ import annotations

import numpy as np

from hoid.errors import ParameterError
from hoid.ssid.kernel import merge_topk
from hoid.ssid.search import SearchOutcome, Tables, scan_range, search_pool

__all__ = ["search_pool_dask", "partition_ranges"]


def partition_ranges(n: int, parts: int) -> list[tuple[int, int]]:
    """``parts`` contiguous, nearly equal ranges covering ``[0, n)`` (empty ones dropped)."""
    if parts < 1:
        raise ParameterError(f"n_partitions={parts!r} must be >= 1")
    edges = np.linspace(0, n, parts + 1).round().astype(np.int64)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def _scan_task(tables: Tables, a: int, b: int, k: int) -> SearchOutcome:
    return scan_range(tables, a, b, k, parallel=False, progress=False)


def _reduce(outs: list[SearchOutcome], k: int) -> SearchOutcome:
    q = np.concatenate([o.top_q for o in outs])
    i = np.concatenate([o.top_idx for o in outs])
    tq, ti = merge_topk(q, i, k)
    return SearchOutcome(
        tq, ti, sum(o.stable_feedback for o in outs), sum(o.stability_s for o in outs),
        sum(o.cost_s for o in outs), sum(o.chunks for o in outs),
        {**{key: sum(o.extra.get(key, 0) for o in outs)
            for key in ("pruned_feedback_entries", "tested_feedback_entries",
                        "group_skipped_feedback_entries", "partial_skipped_feedback_entries",
                        "fine_entries")},
         "partitions": len(outs)})


def search_pool_dask(omega, H, plant, pool, client, *, n_partitions: int | None = None, **kw):
    """:func:`hoid.ssid.search.search_pool` with the scan spread over ``client``'s workers.

    ``stability_s`` and ``cost_s`` are summed over tasks (worker-seconds).
    """
    if n_partitions is None:
        nthreads = sum(client.nthreads().values()) or 1
        n_partitions = 4 * nthreads

    def scan(tables: Tables, k: int) -> SearchOutcome:
        ranges = partition_ranges(tables.n_combos, n_partitions)
        tfut = client.scatter(tables, broadcast=True)
        futs = [client.submit(_scan_task, tfut, a, b, k, pure=False) for a, b in ranges]
        return _reduce(client.gather(futs), k)

    kw.pop("parallel", None)
    res = search_pool(omega, H, plant, pool, scan=scan, parallel=False, progress=False, **kw)
    res["dask_partitions"] = n_partitions
    res["threads"] = sum(client.nthreads().values())
    return res
