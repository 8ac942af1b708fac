"""Cohort batch: every subject under a root analysed in parallel on Dask.

* Cluster: a :class:`distributed.LocalCluster` by default (``n_workers`` × ``threads``;
  worker processes unless ``processes=False``), or an existing scheduler given by
  ``scheduler=ADDRESS`` or the ``DASK_SCHEDULER_ADDRESS`` environment variable.
* Failure isolation: each subject is one task that catches its own errors; a bad file
  is listed in that subject's issues, a failing subject in the batch summary with its
  error.  A subject folder holding another folder's run (the same data checksum,
  :func:`analysis.checks.shared_runs`) fails before any work: a run is counted once.
  :attr:`BatchSummary.ok` is False when any subject failed or any file was refused;
  the command line turns that into exit status 7 (``ExitCode.PARTIAL``).
* Incremental: a subject whose inputs (content hash of its run files and manifest, and
  the analysis options) are unchanged since its last successful analysis is skipped
  unless ``force=True``.
* Outputs are written atomically: per subject by :func:`analysis.output.write_outputs`,
  and the cohort tables and report into ``OUT/_cohort/`` the same way.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import pandas as pd

from analysis.checks import shared_runs
from hoid.errors import DataError

__all__ = ["discover_subjects", "input_hash", "analyse_one", "run_batch", "BatchSummary", "COHORT_DIR"]

COHORT_DIR = "_cohort"
#: Dask event topic of the workers' progress lines (subject, condition, method)
PROGRESS_TOPIC = "manctl-batch-progress"
HASH_VERSION = "analysis-1"


def discover_subjects(root: str | os.PathLike) -> list[Path]:
    """Subject folders under ``root``: direct sub-folders holding run files or a manifest."""
    root = Path(root)
    if not root.is_dir():
        raise DataError(f"{root}: cohort root is not a folder")
    return sorted(p for p in root.iterdir()
                  if p.is_dir() and not p.name.startswith((".", "_"))
                  and (any(p.glob("*.parquet")) or (p / "session.json").is_file()))


def skipped_folders(root: str | os.PathLike) -> list[str]:
    """One line per folder under ``root`` that :func:`discover_subjects` does not take
    (hidden, ``_``-prefixed outputs, or without run files and manifest), so none is
    passed over without a word."""
    root = Path(root)
    taken = set(discover_subjects(root))
    out = []
    for p in sorted(root.iterdir()):
        if not p.is_dir() or p in taken or p.name == COHORT_DIR:
            continue
        why = ("a hidden folder" if p.name.startswith(".") else
               "an output folder (starts with _)" if p.name.startswith("_") else
               "no run files (*.parquet) and no session.json")
        out.append(f"{p}: not analysed: {why}")
    return out


def input_hash(folder: str | os.PathLike, options: Mapping[str, Any]) -> str:
    """SHA-256 over the subject's inputs (file names and contents) and the options."""
    h = hashlib.sha256()
    h.update(HASH_VERSION.encode())
    h.update(json.dumps(dict(options), sort_keys=True, default=str).encode())
    folder = Path(folder)
    for p in sorted(list(folder.glob("*.parquet")) + [folder / "session.json"]):
        if not p.is_file():
            continue
        h.update(p.name.encode() + b"\0")
        with open(p, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
    return h.hexdigest()


def unchanged_record(folder: Path, out: str | os.PathLike, digest: str) -> dict[str, Any] | None:
    """The status record of a subject whose last result has input hash ``digest``, else None."""
    prev = Path(out) / folder.name / "result.json"
    if not prev.is_file():
        return None
    try:
        old = json.loads(prev.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if old.get("input_hash") != digest:
        return None
    rec = {"subject": folder.name, "status": "unchanged", "previous_status": old.get("batch_status", "ok"),
           "message": "inputs unchanged; kept previous result", "wall_time": 0.0, "input_hash": digest,
           "n_issues": len(old.get("errors", [])) + len(old.get("skipped", []))}
    if rec["previous_status"] != "ok":
        rec["message"] += f" (previous status: {rec['previous_status']})"
    return rec


def analyse_one(folder: str | os.PathLike, out: str | os.PathLike, options: Mapping[str, Any],
                force: bool = False, report: bool = True) -> dict[str, Any]:
    """Analyse one subject folder into ``out``; never raises (errors are returned).

    Returns a status record: ``subject``, ``status`` (``ok``, ``unchanged``, ``failed``),
    ``message``, ``wall_time`` (s), ``input_hash``, ``n_issues``.
    """
    import warnings

    from analysis.loading import IncompleteRunWarning
    from analysis.subject import analyse_subject
    from analysis.output import write_outputs

    folder = Path(folder)
    t0 = time.perf_counter()
    rec: dict[str, Any] = {"subject": folder.name, "status": "failed", "message": "", "wall_time": 0.0,
                           "input_hash": "", "n_issues": 0}
    try:
        digest = input_hash(folder, options)
        rec["input_hash"] = digest
        if not force:
            prev = unchanged_record(folder, out, digest)
            if prev is not None:
                prev["wall_time"] = time.perf_counter() - t0
                return prev
        step = _worker_progress(folder.name)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IncompleteRunWarning)  # recorded in res.skipped
            res = analyse_subject(folder, progress=step, **dict(options))
        if step is not None:
            step("tables and report" if report else "tables")
        status = "ok" if not res.errors else "partial"
        write_outputs(res, out, report=report, extra_meta={"input_hash": digest, "batch_status": status},
                      cohort_link=f"../{COHORT_DIR}/report.html")
        rec["n_issues"] = len(res.errors) + len(res.skipped)
        rec["status"] = status
        rec["message"] = "; ".join(m.splitlines()[0] for _, m in res.errors)[:2000]
    except Exception as exc:  # isolation: one subject never stops the batch
        rec["message"] = f"{type(exc).__name__}: {exc}"
        rec["traceback"] = traceback.format_exc(limit=5)
    finally:
        rec["wall_time"] = time.perf_counter() - t0
    return rec


def _worker_progress(subject: str):
    """On a Dask worker: a callable that sends each analysis step to the client (topic
    :data:`PROGRESS_TOPIC`), so the batch shows progress inside a subject; else None."""
    try:
        from distributed import get_worker

        worker = get_worker()
    except (ImportError, ValueError):
        return None

    def send(line: str) -> None:
        try:
            worker.log_event(PROGRESS_TOPIC, {"subject": subject, "step": line})
        except Exception:  # progress is best effort; the analysis goes on
            pass

    return send


@dataclass
class BatchSummary:
    """Outcome of a batch: one status record per subject, and where the cohort went."""

    records: list[dict[str, Any]]
    out: Path
    wall_time: float
    cluster: str
    cohort_dir: Path | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(r["status"] == "ok" or (r["status"] == "unchanged" and r.get("previous_status", "ok") == "ok")
                   for r in self.records)

    def frame(self) -> pd.DataFrame:
        cols = ["subject", "status", "wall_time", "n_issues", "message", "input_hash"]
        return pd.DataFrame([{c: r.get(c) for c in cols} for r in self.records], columns=cols)

    def text(self) -> str:
        lines = [f"batch: {len(self.records)} subjects in {self.wall_time:.1f} s on {self.cluster}"]
        lines += [f"  {n}" for n in self.notes]
        for r in self.records:
            msg = f" — {r['message']}" if r.get("message") else ""
            lines.append(f"  {r['subject']:<12} {r['status']:<9} {r['wall_time']:7.1f} s{msg}")
        n = {k: sum(r["status"] == k for r in self.records) for k in ("ok", "unchanged", "partial", "failed")}
        parts = [f"{n['ok']} analysed"]
        if n["unchanged"]:
            parts.append(f"{n['unchanged']} unchanged (earlier results kept)")
        if n["partial"]:
            parts.append(f"{n['partial']} with refused input")
        if n["failed"]:
            parts.append(f"{n['failed']} FAILED")
        lines.append(", ".join(parts) + ("" if self.ok else " (see above)"))
        if self.cohort_dir:
            lines.append(f"cohort report: {self.cohort_dir / 'report.html'}")
        return "\n".join(lines)


def _client(scheduler: str | None, n_workers: int, threads: int, processes: bool,
            dashboard: bool = False, security: str | os.PathLike | None = None):
    from hoid.parallel import connect

    address = scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS")
    if address or security is not None:
        return connect(address, security=security)[0], None, f"scheduler {address}"
    client, cluster = connect(n_workers=n_workers, threads_per_worker=threads,
                              processes=processes, dashboard=dashboard)
    if dashboard:
        import sys

        print(f"Dask dashboard: {client.dashboard_link}", file=sys.stderr, flush=True)
    return client, cluster, (f"LocalCluster({n_workers} worker{'s' * (n_workers != 1)} × "
                                      f"{threads} thread{'s' * (threads != 1)}, "
                                      f"{'processes' if processes else 'threads'})")


def write_cohort(out: str | os.PathLike, status: pd.DataFrame, *, report: bool = True) -> Path:
    """Concatenate the subjects' tables into ``OUT/_cohort/`` with a cohort report."""
    from analysis.cohort import cohort_report
    from analysis.output import atomic_dir
    from analysis.tables import TABLES

    out = Path(out)
    tables: dict[str, pd.DataFrame] = {}
    # a failed subject's folder may hold an earlier result: it is not counted
    used = status.loc[status["status"] != "failed", "subject"]
    for name in TABLES:
        parts = []
        for subj in used:
            p = out / subj / f"{name}.parquet"
            if p.is_file():
                parts.append(pd.read_parquet(p))
        tables[name] = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()
    with atomic_dir(out / COHORT_DIR) as tmp:
        for name, df in {**tables, "status": status}.items():
            df.to_parquet(tmp / f"{name}.parquet", index=False)
            df.to_csv(tmp / f"{name}.csv", index=False)
        if report:
            (tmp / "report.html").write_text(cohort_report(tables, status),
                                             encoding="utf-8")
    return out / COHORT_DIR


def run_batch(root: str | os.PathLike, out: str | os.PathLike, *, scheduler: str | None = None,
              n_workers: int = 2, threads_per_worker: int = 1, processes: bool = True,
              force: bool = False, progress: bool = True, report: bool = True,
              subjects: Sequence[str] | None = None, dashboard: bool = False,
              security: str | os.PathLike | None = None, **options: Any) -> BatchSummary:
    """Analyse every subject under ``root`` into ``out`` on Dask.

    Parameters
    ----------
    root, out : path
        Cohort folder (``ROOT/<subject>/...``) and output folder.
    scheduler : str, optional
        Address of an existing Dask scheduler (else ``DASK_SCHEDULER_ADDRESS``, else a
        new LocalCluster of ``n_workers`` × ``threads_per_worker``).  ``root`` and
        ``out`` are resolved to absolute paths before they are sent; every worker must
        see them at those paths (docs/analysis.md).
    processes : bool
        LocalCluster with worker processes (default) or threads.
    force : bool
        Re-analyse subjects whose inputs have not changed.
    progress : bool
        Show a tqdm progress bar on stderr.
    report : bool
        Write the HTML reports (subjects and cohort); tables are always written.
    subjects : sequence of str, optional
        Only these subject folders.
    dashboard : bool
        Serve the Dask dashboard of the LocalCluster (loopback only) and print its URL.
    security : path, optional
        Security file for a ``tls://`` scheduler (:func:`hoid.parallel.load_security`).
    **options
        Passed to :func:`analysis.subject.analyse_subject` (methods, method_options,
        interpolation, normalise, omega_max_fit, include_incomplete).
    """
    from distributed import as_completed
    from tqdm import tqdm

    from hoid.parallel import check_counts

    check_counts(n_workers, threads_per_worker)  # before any work: a usage mistake
    t0 = time.perf_counter()
    # Workers receive paths, not data: they are made absolute here, and a worker on
    # another machine must see the same folders at the same paths (a shared file system).
    root, out = Path(root).resolve(), Path(out).resolve()
    folders = discover_subjects(root)
    if subjects is not None:
        folders = [f for f in folders if f.name in set(subjects)]
    if not folders:
        raise DataError(f"{root}: no subject folders with run files found")
    Path(out).mkdir(parents=True, exist_ok=True)
    records: list[dict[str, Any]] = []
    # a run held by two subject folders is counted once: the copy is not analysed
    shared = shared_runs(folders)
    for f in folders:
        if f.name in shared:
            records.append({"subject": f.name, "status": "failed", "message": shared[f.name],
                            "wall_time": 0.0, "input_hash": "", "n_issues": 1})
    todo = [f for f in folders if f.name not in shared]
    if not force:  # unchanged subjects are settled here, without a cluster
        candidates, todo = todo, []
        for f in candidates:
            t1 = time.perf_counter()
            try:
                rec = unchanged_record(f, out, input_hash(f, dict(options)))
            except OSError:
                rec = None
            if rec is None:
                todo.append(f)
            else:
                rec["wall_time"] = time.perf_counter() - t1
                records.append(rec)
    if not todo:
        order = {f.name: i for i, f in enumerate(folders)}
        records.sort(key=lambda r: order.get(r["subject"], len(order)))
        summary = BatchSummary(records, Path(out), 0.0, "no cluster (all subjects unchanged)",
                               notes=skipped_folders(root))
        cohort = Path(out) / COHORT_DIR
        if not shared and (cohort / "status.parquet").is_file() \
                and (not report or (cohort / "report.html").is_file()):
            summary.cohort_dir = cohort   # nothing changed: the cohort outputs stand
        else:
            summary.cohort_dir = write_cohort(out, summary.frame(), report=report)
        summary.wall_time = time.perf_counter() - t0
        return summary
    client, cluster, desc = _client(scheduler, n_workers, threads_per_worker, processes,
                                    dashboard, security)
    try:
        futures = [client.submit(analyse_one, str(f), str(out), dict(options), force, report, pure=False,
                                 key=f"analyse-{f.name}-{time.time_ns()}") for f in todo]
        bar = tqdm(total=len(folders), initial=len(folders) - len(todo), desc="subjects", unit="subj",
                   disable=not progress)
        if progress:  # the steps inside each subject, as the workers report them
            running: dict[str, str] = {}

            def on_step(event) -> None:
                msg = event[1] if isinstance(event, tuple) else event
                running[msg["subject"]] = msg["step"]
                bar.set_postfix_str("; ".join(f"{k}: {v}" for k, v in sorted(running.items()))[-120:])

            try:
                client.subscribe_topic(PROGRESS_TOPIC, on_step)
            except Exception:  # an older scheduler without topics: subject ticks only
                pass
        for fut in as_completed(futures):
            try:
                rec = fut.result()
            except Exception as exc:  # worker died, etc.
                rec = {"subject": "?", "status": "failed", "message": f"{type(exc).__name__}: {exc}",
                       "wall_time": 0.0, "input_hash": "", "n_issues": 0}
            records.append(rec)
            if progress:
                running.pop(rec["subject"], None)
                bar.write(f"  {rec['subject']}: {rec['status']} in {rec.get('wall_time', 0.0):.1f} s",
                          file=sys.stderr)
            bar.update(1)
        bar.close()
    finally:
        from hoid.parallel import close

        close(client, cluster)
    order = {f.name: i for i, f in enumerate(folders)}
    records.sort(key=lambda r: order.get(r["subject"], len(order)))
    summary = BatchSummary(records, Path(out), 0.0, desc, notes=skipped_folders(root))
    t1 = time.perf_counter()
    if progress:
        tqdm.write(f"cohort tables{' and report' if report else ''} -> {Path(out) / COHORT_DIR} ...",
                   file=sys.stderr)
    summary.cohort_dir = write_cohort(out, summary.frame(), report=report)
    if progress:
        tqdm.write(f"  cohort written in {time.perf_counter() - t1:.1f} s", file=sys.stderr)
    summary.wall_time = time.perf_counter() - t0
    return summary
