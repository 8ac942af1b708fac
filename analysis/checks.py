"""What analysis checks across the runs of one subject before it averages them.

A run file that is valid on its own can still be the wrong input: a copied subject
folder, a run copied under a second name, one run of a condition recorded with another
plant.  Before a subject's runs are averaged:

* the subject id in each run file equals the folder name, and the session manifest's
  subject (when there is a manifest) equals it too;
* no run is used twice: two files with the same data (the data checksum, computed for
  format version 1 files that do not store one) are one run;
* every run of a condition has the same plant, preview time and sample rate (the value
  most runs share is the condition's; without a majority every run is refused); runs
  whose forcing differs are analysed apart (:mod:`analysis.grouping`), and forcing
  metadata changed after the run are refused by the per-file check of ``f_t``;
* a format version 1 file (written before data checksums) is used but listed as
  unverifiable.

Across the subjects of a batch (:func:`shared_runs`): a run (its data checksum) is in one
subject folder only.  A folder that holds another subject's run (``cp -r d/S02 d/B3``)
is not analysed; when the run's own subject id cannot tell which folder is its own
(both or neither folder is of its id), neither folder is.

Each refusal is one line naming the file (``SubjectRuns.errors``).  The per-file checks
(samples against their own metadata: ``e = f_t − x``, ``f_t`` = the declared forcing) are
:func:`experiment.runfile.checks.check_signals`, made by :func:`analysis.loading.load_run`.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

__all__ = ["refuse_foreign", "refuse_duplicates", "refuse_inconsistent",
           "unverifiable", "shared_runs"]

UNVERIFIABLE = ("format version 1 (written before data checksums): its data cannot be "
                "verified against changes")


def unverifiable(run: Any) -> str | None:
    """Why a run cannot be verified (format version 1), ``None`` when it can."""
    return UNVERIFIABLE if int(run.meta.get("format_version") or 1) < 2 else None


def refuse_foreign(run: Any, folder_subject: str) -> str | None:
    """A message when the run's subject id is not the folder's."""
    if run.subject != folder_subject:
        return (f"{run.path}: the run is of subject {run.subject!r}, but it is in folder "
                f"{folder_subject!r}; allowed: a subject's runs in the folder of its id "
                "(a copied or moved folder is not a new subject)")
    return None


def refuse_duplicates(runs: Sequence[Any], seen: dict[str, str]) -> tuple[list[Any], list[tuple[str, str]]]:
    """Runs whose data were not seen before (``seen``: checksum → file, updated) and one
    error per repeated run (``MeasurementRun.data_sha256``)."""
    keep, errors = [], []
    for r in runs:
        key = r.data_sha256
        if key in seen:
            errors.append((r.path.name, f"{r.path}: the same data as {seen[key]} (data checksum "
                                        f"{key[:12]}…); a run is used once"))
            continue
        seen[key] = r.path.name
        keep.append(r)
    return keep, errors


def _measurement_checksums(folder: Path) -> list[tuple[str, Path, str]]:
    """``(data checksum, file, subject id in the file)`` of each measurement run file in
    ``folder``; files that cannot be read are left to the subject's own checks."""
    from experiment.runfile import data_checksum, read_meta, read_run
    from hoid.errors import DataError

    out = []
    for p in sorted(folder.glob("*.parquet")):
        try:
            meta = read_meta(p)  # the footer only
            if meta.get("phase") != "measurement":
                continue
            key = meta.get("data_sha256") or data_checksum(read_run(p).columns)  # format 1
        except (DataError, OSError):
            continue
        out.append((key, p, str(meta.get("subject"))))
    return out


def shared_runs(folders: Sequence[Path]) -> dict[str, str]:
    """Subject folders (by name) that hold a measurement run another folder of
    ``folders`` holds too (the same data checksum), each with one line naming both
    files.

    The folder whose name is not the run's subject id is the copy; when that does not
    tell (both folders, or neither, are of the run's id: the ids were rewritten) both
    are named, as neither can be told to be the original.
    """
    holders: dict[str, list[tuple[Path, Path, str]]] = {}
    for folder in folders:
        for key, p, subject in _measurement_checksums(Path(folder)):
            holders.setdefault(key, []).append((Path(folder), p, subject))
    lines: dict[str, list[str]] = {}
    for key, held in holders.items():
        if len({f for f, _, _ in held}) < 2:
            continue  # one folder: the subject's own duplicate check (refuse_duplicates)
        home = [h for h in held if h[0].name == h[2]]
        own = home[0] if len({f for f, _, _ in home}) == 1 else None
        for folder, p, subject in held:
            if own is not None and folder == own[0]:
                continue
            other = own if own is not None else next(h for h in held if h[0] != folder)
            why = (f"its subject id is {own[2]!r}" if own is not None else
                   "the run's subject id cannot tell which folder is its own")
            lines.setdefault(folder.name, []).append(
                f"{p}: the same run as {other[1]} (data checksum {key[:12]}…; {why}); "
                f"allowed: each run in one subject folder, so subject {folder.name} is not "
                "analysed")
    return {name: ls[0] + (f" (and {len(ls) - 1} more runs that other folders hold)"
                           if len(ls) > 1 else "") for name, ls in lines.items()}


def _plant(r: Any) -> str:
    return json.dumps(r.meta.get("plant"), sort_keys=True)


_SETTINGS: tuple[tuple[str, Callable[[Any], Any]], ...] = (
    ("plant", _plant),
    ("preview time", lambda r: float(r.preview_time)),
    ("sample rate", lambda r: float(r.fs)),
)


def refuse_inconsistent(condition: str, runs: Sequence[Any]) -> tuple[list[Any], list[tuple[str, str]]]:
    """The runs of a condition that agree on plant, preview time, sample rate, and (per
    target realisation) forcing; one error per other run."""
    keep = list(runs)
    errors: list[tuple[str, str]] = []

    def split(label: str, key: Callable[[Any], Any], group: Sequence[Any]) -> list[Any]:
        values = [key(r) for r in group]
        counts = Counter(values)
        if len(counts) <= 1:
            return list(group)
        top, n_top = counts.most_common(1)[0]
        majority = n_top * 2 > len(group)
        out = []
        for r, v in zip(group, values):
            if majority and v == top:
                out.append(r)
                continue
            why = (f"the other runs of the condition have {_short(top)}" if majority else
                   "no value is shared by most runs of the condition")
            errors.append((r.path.name, f"{r.path}: condition {condition!r} run with {label} "
                                        f"{_short(v)}, but {why}; allowed: one {label} per "
                                        "condition (runs are averaged)"))
        return out

    for label, key in _SETTINGS:
        keep = split(label, key, keep)
    # runs whose forcing differs (another disturbance sign, other amplitudes) are never
    # averaged together: analysis.grouping.forcing_groups analyses them apart; a forcing
    # whose metadata were changed no longer matches the run's own f_t (load_run)
    return keep, errors


def _short(v: Any) -> str:
    text = v if isinstance(v, str) else repr(v)
    if isinstance(v, float) and np.isfinite(v):
        text = f"{v:g}"
    return text if len(text) <= 80 else text[:77] + "..."
