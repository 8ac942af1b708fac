"""Running a study on Dask with checkpointing and resume.

Layout of the output folder ``OUT``::

    OUT/manifest.json        the study specification and its fingerprint, provenance
    OUT/tasks/<key>.json     one finished task (its result row), written atomically
    OUT/results.parquet      all rows (rebuilt from tasks/ after every run)
    OUT/summary_*.parquet    tables (hoid.studies.tables), OUT/figures/*.png

Task graph: one simulation task per (cell, realisation, data kind) that has at least
one unfinished fit, and one fit task per unfinished (cell, method, realisation) that
depends on it.  Submitted with ``pure=False`` so that identical calls are never merged.
The client writes each finished task's row to ``tasks/`` as it arrives (temp file +
fsync + ``os.replace``), so an interrupted study resumes without redoing finished
tasks; tasks that ended in an error are retried on resume.  A resume with a different
specification (fingerprint) is refused.

With ``--scheduler`` the workers may run elsewhere; only the client writes files.

Reuse across studies (``--reuse DIR``).  Every row carries ``input_id``
(:func:`input_id`), a hash of all that determines it: the cell, the method and its
options, realisation and seeds, the simulation set-up of its data kind, the verdict's
settings.  A task whose ``input_id`` matches a finished row of another study folder is
not computed again: that row is copied with this study's key and set-up columns
(``reused_from`` names the folder).  ``paper2`` and ``umethods`` share their U1_t and
U2_td tasks, and the target-only tasks (SSID, CLDF_t, U1_t) do not depend on the
disturbance scaling, so the ``plant_input`` sensitivity run and ``study forcing``
reuse them.  As with a resume, the copied rows are those of the code that made them.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import pandas as pd

from hoid.atomic import atomic_write_text
from hoid.errors import HoidError
from hoid.studies.spec import StudySpec, Task
from hoid.studies.work import run_task, simulate_realisation, warm_up

__all__ = ["CheckpointStore", "RunReport", "run_study", "load_results", "make_client", "input_id"]


def _atomic_write(path: Path, text: str) -> None:
    atomic_write_text(path, text)


class CheckpointStore:
    """Per-task result files under ``OUT/tasks`` plus the manifest."""

    def __init__(self, out: str | Path) -> None:
        self.out = Path(out)
        self.tasks_dir = self.out / "tasks"

    def open(self, spec: StudySpec) -> None:
        """Create the folder or check that it holds the same study (same fingerprint)."""
        self.tasks_dir.mkdir(parents=True, exist_ok=True)
        mpath = self.out / "manifest.json"
        fp = spec.fingerprint()
        if mpath.exists():
            old = json.loads(mpath.read_text(encoding="utf-8"))
            if old.get("fingerprint") == fp and old.get("spec", {}).get("realisations") != spec.realisations:
                old["spec"]["realisations"] = spec.realisations  # extended in place
                _atomic_write(mpath, json.dumps(old, indent=1, default=float))
            if old.get("fingerprint") != fp:
                raise HoidError(
                    f"{mpath}: this folder holds study {old.get('spec', {}).get('name')!r} with fingerprint "
                    f"{old.get('fingerprint')!r}, the requested study has {fp!r} (different settings); "
                    "resume only with identical settings, or choose another --out")
            return
        manifest = {"fingerprint": fp, "spec": spec.to_dict(), "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                    "python": sys.version.split()[0], "platform": platform.platform(),
                    "seed_rule": "SeedSequence(study_seed, spawn_key=(crc32(cell), realisation, crc32(stream)))"}
        _atomic_write(mpath, json.dumps(manifest, indent=1, default=float))

    def path(self, key: str) -> Path:
        return self.tasks_dir / f"{key}.json"

    def done(self) -> set[str]:
        """Keys of tasks finished without error."""
        keys = set()
        for p in self.tasks_dir.glob("*.json"):
            try:
                row = json.loads(p.read_text(encoding="utf-8"))
            except (OSError, json.JSONDecodeError):
                continue  # a damaged file counts as not done; it is rewritten
            if row.get("status") == "ok":
                keys.add(p.stem)
        return keys

    def write(self, row: dict[str, Any]) -> None:
        _atomic_write(self.path(row["key"]), json.dumps(row, default=float))

    def rows(self) -> list[dict[str, Any]]:
        return [json.loads(p.read_text(encoding="utf-8")) for p in sorted(self.tasks_dir.glob("*.json"))]


def input_id(spec: StudySpec, task: Task, verdict: dict[str, Any] | None = None) -> str:
    """Hash of everything that determines ``task``'s row (module docstring): equal ids
    give equal rows up to the study's name and set-up columns.  ``verdict``: the spec's
    verdict settings (``spec.to_dict()["verdict"]``), when the caller has them."""
    import hashlib

    kind = task.variant.data_kind
    d = {"cell": task.cell.to_dict(), "method": task.variant.method, "options": dict(task.variant.options),
         "realisation": task.realisation, "seed": task.seed, "data_seed": task.data_seed, "kind": kind,
         "study_seed": spec.seed, "forcing": spec.forcing, "n_targets": spec.n_targets, "fs": spec.fs,
         "run_in": spec.run_in, "remnant": spec.remnant,
         "verdict": verdict if verdict is not None else spec.to_dict()["verdict"]}
    if kind == "td":  # target-only data never see the disturbance (hoid.studies.work)
        d.update(disturbance_scaling=spec.disturbance_scaling, interpolation=spec.interpolation,
                 normalise=spec.normalise)
    blob = json.dumps(d, sort_keys=True, default=float).encode()
    return hashlib.sha256(blob).hexdigest()[:24]


def _reuse_index(folders: Sequence[str | Path], out: Path) -> dict[str, tuple[str, dict[str, Any]]]:
    """``input_id`` -> (folder, row) of the finished rows in ``folders`` (not ``out``)."""
    index: dict[str, tuple[str, dict[str, Any]]] = {}
    for folder in folders:
        folder = Path(folder)
        if not (folder / "tasks").is_dir():
            from hoid.errors import ParameterError

            raise ParameterError(f"--reuse {folder}: no study folder there (no tasks/ folder)")
        if folder.resolve() == out.resolve():
            continue
        for row in CheckpointStore(folder).rows():
            if row.get("status") == "ok" and row.get("input_id"):
                index.setdefault(row["input_id"], (str(folder), row))
    return index


def _error_row(task: Task, exc: BaseException, spec: StudySpec) -> dict[str, Any]:
    """Row of a task whose simulation (a dependency) failed; retried on resume."""
    from hoid.studies.work import _base_row

    from hoid.studies.spec import DF_SPREAD

    row = _base_row(task, spec)
    row.update(status="error", message=f"{type(exc).__name__}: {exc}"[:500], wall_time=float("nan"),
               task_time=float("nan"))
    if task.variant.method != DF_SPREAD:
        row.update(verdict="failed", reasons="error")
    return row


@dataclass
class RunReport:
    """What one call of :func:`run_study` did."""

    n_tasks: int
    n_skipped: int          # already finished (resume)
    n_run: int
    n_errors: int
    n_simulations: int
    wall_time: float        # s
    results: pd.DataFrame
    n_reused: int = 0       # copied from the --reuse folders


def make_client(*, scheduler: str | None = None, workers: int = 2, processes: bool = True,
                dashboard: bool = False, security: str | Path | None = None):
    """A Dask client: the scheduler at ``scheduler`` (``tls://`` with the ``security``
    file, :func:`hoid.parallel.load_security`) or a new LocalCluster of ``workers``
    single-threaded workers (with ``dashboard``, its URL on loopback is printed)."""
    from hoid.parallel import connect

    client, _ = connect(scheduler, n_workers=workers, processes=processes, dashboard=dashboard,
                        security=security)
    if dashboard:
        print(f"Dask dashboard: {client.dashboard_link}", file=sys.stderr, flush=True)
    return client


def load_results(out: str | Path) -> pd.DataFrame:
    """All task rows of a study folder as a DataFrame (sorted by key)."""
    rows = CheckpointStore(out).rows()
    df = pd.DataFrame(rows)
    if len(df):
        df = df.sort_values("key", kind="stable").reset_index(drop=True)
    return df


def run_study(spec: StudySpec, out: str | Path, *, client=None, workers: int = 2, scheduler: str | None = None,
              processes: bool = True, progress: bool = True, max_tasks: int | None = None,
              on_result: Callable[[dict], None] | None = None, warmup: bool = True,
              dashboard: bool = False, security: str | Path | None = None,
              reuse: Sequence[str | Path] = ()) -> RunReport:
    """Run (or resume) ``spec`` with output in ``out``.

    Parameters
    ----------
    client : dask.distributed.Client, optional
        Use this client; otherwise one is made (:func:`make_client`) and closed after.
    max_tasks : int, optional
        Submit at most this many unfinished tasks (for tests of interruption/resume).
    on_result : callable, optional
        Called with each finished row after it has been written.
    warmup : bool
        Run :func:`hoid.studies.work.warm_up` on every worker first, so that JIT
        compilation is not part of the reported computation times.
    dashboard : bool
        Serve the Dask dashboard of the cluster this call starts (loopback only).
    security : path, optional
        Security file for a ``tls://`` scheduler.
    reuse : folders, optional
        Study folders whose finished rows with the same ``input_id`` are copied instead of
        computed (module docstring).
    """
    from tqdm import tqdm

    t0 = time.perf_counter()
    store = CheckpointStore(out)
    store.open(spec)
    tasks = spec.tasks()
    keys = [t.key for t in tasks]
    if len(set(keys)) != len(keys):  # guards the seed rule: identical keys would collide
        raise HoidError("study has duplicate task keys; check the cells and method labels")
    done = store.done()
    todo: list[Task] = [t for t in tasks if t.key not in done]
    vset = spec.to_dict()["verdict"]
    ids = {t.key: input_id(spec, t, vset) for t in todo}
    n_reused = 0
    if reuse and todo:
        from hoid.studies.work import _base_row

        index = _reuse_index(reuse, Path(out))
        left = []
        for t in todo:
            hit = index.get(ids[t.key])
            if hit is None:
                left.append(t)
                continue
            row = dict(hit[1], **_base_row(t, spec), input_id=ids[t.key], reused_from=hit[0])
            store.write(row)
            n_reused += 1
            if on_result is not None:
                on_result(row)
        todo = left
    if max_tasks is not None:
        todo = todo[: int(max_tasks)]
    own = client is None and todo
    if own:
        client = make_client(scheduler=scheduler, workers=workers, processes=processes,
                             dashboard=dashboard, security=security)
    n_err = 0
    sims: dict[tuple, Any] = {}
    try:
        futures = []
        task_of: dict[str, Task] = {}
        if warmup and todo:
            client.run(warm_up, spec)
        for t in todo:
            dk = t.data_key
            if dk not in sims:
                sims[dk] = client.submit(simulate_realisation, spec, t.cell, t.realisation, dk[2], t.data_seed,
                                         pure=False, key=f"sim-{t.cell.id}-r{t.realisation}-{dk[2]}-{os.urandom(4).hex()}")
            futures.append(client.submit(run_task, spec, t, sims[dk], pure=False,
                                         key=f"fit-{t.key}-{os.urandom(4).hex()}"))
            task_of[futures[-1].key] = t
        if futures:
            from dask.distributed import as_completed

            bar = tqdm(total=len(futures), desc=f"study {spec.name}", unit="task", disable=not progress,
                       file=sys.stderr)
            try:
                for fut in as_completed(futures):
                    try:
                        row = fut.result()
                    except Exception as exc:  # noqa: BLE001 - e.g. the simulation failed
                        row = _error_row(task_of[fut.key], exc, spec)
                    row["input_id"] = ids[task_of[fut.key].key]
                    store.write(row)
                    n_err += row.get("status") != "ok"
                    if on_result is not None:
                        on_result(row)
                    bar.update(1)
                    fut.release()
            finally:
                bar.close()
    finally:
        if own:  # workers retired before the scheduler: a clean shutdown prints nothing
            from hoid.parallel import close

            close(client, getattr(client, "cluster", None))
    results = load_results(out)
    if len(results):
        results.to_parquet(Path(out) / "results.parquet", index=False)
    return RunReport(n_tasks=len(tasks), n_skipped=len(tasks) - len([t for t in tasks if t.key not in done]),
                     n_run=len(todo), n_errors=n_err, n_simulations=len(sims),
                     wall_time=time.perf_counter() - t0, results=results, n_reused=n_reused)
