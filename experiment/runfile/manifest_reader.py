"""Reading the session manifest (``DATA_DIR/<subject>/session.json``) strictly.

The one reader of the manifest's structure, used by the session (``--resume``,
``recover``) and by analysis (which runs are a condition's measurement runs).  It
checks what these readers rely on and names the key and what is allowed; it does not
write (see :mod:`experiment.manifest_writer`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from hoid.atomic import open_regular
from hoid.names import ID_RULE, is_id

from .format import PHASES, RunFileError, shown

__all__ = ["MANIFEST_NAME", "MANIFEST_FORMAT", "ManifestError", "read_manifest",
           "validate_manifest"]

MANIFEST_NAME = "session.json"
MANIFEST_FORMAT = "manctl-session"
_RUN_STATUSES = ("running", "complete", "aborted", "invalid", "partial", "timing")


class ManifestError(RunFileError):
    """A session manifest is unreadable or has the wrong structure."""


def _int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def validate_manifest(data: Any, where: str | os.PathLike, *, session: bool = False
                      ) -> dict[str, Any]:
    """Check the structure of a manifest's JSON; return it.

    ``session=True`` also requires what continuing a session needs (``session``,
    ``state``, ``protocol``); analysis needs only the plan's order, the
    conditions and the runs.

    Raises
    ------
    ManifestError
        Naming the file, the key (as a path such as ``runs[3].file``), the value and
        what is allowed.
    """
    def bad(key: str, value: Any, allowed: str) -> ManifestError:
        return ManifestError(f"{where}: session manifest key {key} = {shown(value)}; "
                             f"allowed: {allowed}")

    if not isinstance(data, dict):
        raise ManifestError(f"{where}: session manifest is a JSON {type(data).__name__}, not "
                            "an object; allowed: one JSON object")
    if data.get("format") != MANIFEST_FORMAT:
        raise bad("format", data.get("format"), repr(MANIFEST_FORMAT))
    if not _int(data.get("version")) or data["version"] < 1:
        raise bad("version", data.get("version"), "an integer >= 1")
    if not is_id(data.get("subject")):
        raise bad("subject", data.get("subject"), ID_RULE)
    for key in ("session", "state"):
        if (session or data.get(key) is not None) and not isinstance(data.get(key), str):
            raise bad(key, data.get(key), "a string")
    if (session or data.get("protocol") is not None) and not isinstance(data.get("protocol"), dict):
        raise bad("protocol", data.get("protocol"), "a JSON object")
    for key in ("plan", "conditions"):
        if not isinstance(data.get(key), dict):
            raise bad(key, data.get(key), "a JSON object")
    seed = data["plan"].get("seed")
    if seed is not None and not _int(seed):
        raise bad("plan.seed", seed, "null or an integer")
    for key in ("runs", "breaks", "events"):
        if not isinstance(data.get(key, []), list):
            raise bad(key, data.get(key), "a list")
    order = data["plan"].get("order")
    if not isinstance(order, list) or not all(is_id(c) for c in order):
        raise bad("plan.order", order, f"a list of condition ids ({ID_RULE})")
    for name, cond in data["conditions"].items():
        if not is_id(name):
            raise bad("conditions", name, f"condition ids as keys ({ID_RULE})")
        if not isinstance(cond, dict):
            raise bad(f"conditions.{name}", cond, "a JSON object")
        if not isinstance(cond.get("done", False), bool):
            raise bad(f"conditions.{name}.done", cond.get("done"), "true or false")
        runs = cond.get("measurement_runs") or []
        if not isinstance(runs, list) or not all(
                (_int(r) and r >= 1) or isinstance(r, str) or
                (isinstance(r, dict) and (_int(r.get("run_index")) or isinstance(r.get("file"), str)))
                for r in runs):
            raise bad(f"conditions.{name}.measurement_runs", runs,
                      "a list of run indices (integers >= 1) or run file names")
    seen = set()
    for i, rec in enumerate(data.get("runs", [])):
        if not isinstance(rec, dict):
            raise bad(f"runs[{i}]", rec, "a JSON object")
        idx = rec.get("run_index")
        if not _int(idx) or idx < 1 or idx in seen:
            raise bad(f"runs[{i}].run_index", idx, "a unique integer >= 1")
        seen.add(idx)
        f = rec.get("file")
        if f is not None and (not isinstance(f, str) or Path(f).name != f or f.startswith(".")):
            raise bad(f"runs[{i}].file", f, "null or a file name in the subject folder")
        if not isinstance(rec.get("status"), str) or rec["status"] not in _RUN_STATUSES:
            raise bad(f"runs[{i}].status", rec.get("status"), ", ".join(_RUN_STATUSES))
        if rec.get("phase") not in PHASES:
            raise bad(f"runs[{i}].phase", rec.get("phase"), ", ".join(PHASES))
        if not is_id(rec.get("condition")):
            raise bad(f"runs[{i}].condition", rec.get("condition"), ID_RULE)
    for i, b in enumerate(data.get("breaks", [])):
        if not isinstance(b, dict) or not isinstance(b.get("after_condition"), str):
            raise bad(f"breaks[{i}]", b, "an object with after_condition (a condition id)")
    return data


def read_manifest(path: str | os.PathLike, *, session: bool = False) -> dict[str, Any]:
    """Read and check a manifest (``session``: see :func:`validate_manifest`).

    Raises
    ------
    ManifestError
        Missing or unreadable file, not UTF-8, not JSON, or the wrong structure.
    """
    path = Path(path)
    try:
        with open_regular(path, "session manifest", error=ManifestError) as f:  # never through a link
            raw = f.read()
    except FileNotFoundError:
        raise ManifestError(f"{path}: no session manifest") from None
    except OSError as exc:
        raise ManifestError(f"{path}: session manifest cannot be read "
                            f"({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ManifestError(f"{path}: session manifest is not UTF-8 (byte {exc.start}); "
                            "allowed: UTF-8 JSON") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ManifestError(f"{path}: session manifest is not valid JSON ({exc}); allowed: "
                            "one JSON object") from None
    except RecursionError:
        raise ManifestError(f"{path}: session manifest is nested too deeply; allowed: one "
                            "JSON object") from None
    return validate_manifest(data, path, session=session)
