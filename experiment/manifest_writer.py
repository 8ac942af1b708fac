"""Writing the session manifest: ``DATA_DIR/<subject>/session.json``.

One JSON object that records the plan (protocol, condition order and where it came from,
the training rule, breaks) and every run's outcome.  It is rewritten atomically after
every change (temporary file, fsync, ``os.replace``, fsync of the folder), so a crash
leaves either the old or the new version, never a torn one.  ``session --resume`` reads
it and continues where the session stopped.  Its structure is read and checked by
:mod:`experiment.runfile.manifest_reader`.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Callable, Mapping

from hoid.errors import DataError
from hoid.names import safe_path
from hoid.provenance import utc_now

from experiment.runfile import MANIFEST_NAME, atomic_write_bytes, read_manifest

__all__ = ["MANIFEST_NAME", "Manifest", "SessionExistsError"]

FORMAT = "manctl-session"
VERSION = 1


class SessionExistsError(DataError):
    """A session for this subject exists and ``--resume`` was not given."""


class Manifest:
    """The manifest of one subject's session (a thin wrapper around its JSON dict).

    Keys: ``format``, ``version``, ``subject``, ``session``, ``protocol`` (name, sha256,
    path), ``created_utc``, ``updated_utc``, ``state`` (``in_progress``/``complete``),
    ``input``, ``plan`` (``order``, ``order_source``, ``row`` (0-based), ``n_rows``,
    ``row_from`` (``"subject id"`` or ``"--order-row"``), ``familiarisation_runs``,
    ``rule``, ``break_every``, ``break_s``, ``fs``, ``run_in``, ``measurement``, ``seed``,
    ``fast``, ``analysable`` (false: timing analysis refuses, accepted with
    ``--allow-unanalysable``), ``lab_config`` (its path or null), ``display_physical``
    (false without a lab config), ``console``), ``calibration`` (joystick sessions:
    ``centre``, ``min``, ``max``, ``method`` -- what was really used -- and the refused
    attempts), ``conditions`` (per name: ``done``, ``steady``, ``measurement_runs``,
    ``decision``, ``continue_until``), ``runs`` (list: see :meth:`add_run`; a run with
    status ``timing`` also holds its ``timing_verdict``), ``breaks`` (list), ``events``
    (list of ``{utc, what}``; ``stopped`` events give the ``reason``: ``window closed``,
    ``SIGTERM``, ``researcher quit``, ``joystick not reconnected``, ``stop_after_runs``;
    ``joystick lost`` and ``joystick reconnected`` between runs; during a run ``esc
    pressed``, ``esc answered`` (``answer``) and ``joystick lost`` with ``run_index``,
    ``run_file``, ``k`` -- the first step after it -- and ``lsl_time``, recorded while
    the run goes on: :class:`experiment.control_step.RunEvents`).  With LSL recording
    (``[lsl] record``) a run record lists its sidecar files in ``lsl_sidecars`` (and
    ``lsl_sidecars_error`` when they could not be written).

    **Session events are emitted here, in one place.** :meth:`event` records an event
    (``stopped``, ``complete``, ``condition done`` -- the switch from training to
    measurement --, ``continue training``, ``break``, ``preflight``, ``timing repeats``)
    and :meth:`add_run` / :meth:`finish_run` a run's start and end; each is handed to
    every callable registered with :meth:`listen` (the researcher's live console and
    session log, event markers for other recordings) as one dict with ``utc`` and
    ``what`` (``run started`` / ``run ended`` for runs, with the run's record).
    """

    def __init__(self, path: Path, data: dict[str, Any]):
        self.path = Path(path)
        self.data = data
        #: called as ``listener(kind, record, manifest)`` for every record added (``event``,
        #: ``break``, ``run start``, ``run end``) before it is saved: the LSL markers
        #: (:class:`experiment.lsl.LslSession`) are the manifest's own events
        self.listener: Callable[[str, dict[str, Any], "Manifest"], None] | None = None
        #: called with one dict (``utc``, ``what``, ...) for every session event after it
        #: is recorded: the researcher's live console and session log
        self._listeners: list[Callable[[dict[str, Any]], None]] = []

    def _tell(self, kind: str, rec: dict[str, Any]) -> None:
        if self.listener is not None:
            self.listener(kind, rec, self)

    def listen(self, listener: Callable[[dict[str, Any]], None]) -> None:
        """Hand every later session event to ``listener`` (see the class docstring)."""
        self._listeners.append(listener)

    def _emit(self, record: dict[str, Any]) -> None:
        for listener in self._listeners:
            listener(record)

    # ------------------------------------------------------------------ lifecycle
    @classmethod
    def path_for(cls, data_dir: str | Path, subject: str) -> Path:
        return safe_path(data_dir, subject, MANIFEST_NAME)

    @classmethod
    def create(cls, path: Path, *, subject: str, session: str, protocol: Mapping[str, Any],
               plan: Mapping[str, Any], input_kind: str) -> "Manifest":
        """Create and save a new manifest; refuse if one exists."""
        if os.path.lexists(path):  # a link under the name counts: never written through
            raise SessionExistsError(
                f"a session for subject {subject!r} already exists ({path}); continue it "
                "with --resume, or use another subject id or --data-dir")
        path.parent.mkdir(parents=True, exist_ok=True)
        now = utc_now()
        data = {"format": FORMAT, "version": VERSION, "subject": subject, "session": session,
                "protocol": dict(protocol), "created_utc": now, "updated_utc": now,
                "state": "in_progress", "input": input_kind, "plan": dict(plan),
                "conditions": {name: {"done": False, "steady": None, "measurement_runs": [],
                                      "decision": None, "continue_until": None}
                               for name in plan["order"]},
                "runs": [], "breaks": [], "events": [{"utc": now, "what": "created"}]}
        m = cls(path, data)
        m.save()
        return m

    @classmethod
    def load(cls, path: Path) -> "Manifest":
        """Read a manifest; one clear error if it is missing, not UTF-8 JSON, or its
        structure is wrong (:func:`experiment.runfile.read_manifest`)."""
        if not path.is_file():
            raise DataError(f"no session manifest at {path}; start the session without --resume")
        return cls(path, read_manifest(path, session=True))

    def save(self) -> None:
        """Write atomically (temp file, fsync, rename)."""
        self.data["updated_utc"] = utc_now()
        atomic_write_bytes(self.path, json.dumps(self.data, indent=1, sort_keys=False,
                                                 allow_nan=True).encode())

    def event(self, what: str, **kw: Any) -> None:
        """Record a session event (saved with the next :meth:`save`) and emit it."""
        rec = {"utc": utc_now(), "what": what, **kw}
        self._tell("event", rec)
        self.data["events"].append(rec)
        self._emit(rec)

    def add_break(self, **fields: Any) -> None:
        """Record a break that was taken (``after_condition``, ``planned_s``, ``taken_s``,
        ``ended``, ``utc``) and its ``break`` event; the caller saves."""
        self._tell("break", fields)
        self.data["breaks"].append(fields)
        rec = {"utc": fields.get("utc") or utc_now(), "what": "break",
               **{k: v for k, v in fields.items() if k != "utc"}}
        self.data["events"].append(rec)
        self._emit(rec)

    # ------------------------------------------------------------------ accessors
    @property
    def runs(self) -> list[dict[str, Any]]:
        return self.data["runs"]

    @property
    def order(self) -> list[str]:
        return self.data["plan"]["order"]

    @property
    def conditions(self) -> dict[str, dict[str, Any]]:
        return self.data["conditions"]

    @property
    def breaks_done(self) -> list[str]:
        return [b["after_condition"] for b in self.data["breaks"]]

    def next_run_index(self) -> int:
        return 1 + max((r["run_index"] for r in self.runs), default=0)

    def run(self, run_index: int) -> dict[str, Any]:
        for r in self.runs:
            if r["run_index"] == run_index:
                return r
        raise DataError(f"{self.path}: no run with run_index {run_index}")

    def add_run(self, **fields: Any) -> dict[str, Any]:
        """Record a run that is starting (``status`` ``running``) and save.

        Fields: ``run_index``, ``condition``, ``phase``, ``condition_run_index``,
        ``realisation``, ``file`` (name in the subject folder), ``started_utc``; later
        :meth:`finish_run` adds ``status``, ``var_e``, ``var_u``, ``rms_e``,
        ``n_samples``, ``ended_utc``, ``reason``.
        """
        rec = {"status": "running", "var_e": None, "var_u": None, "rms_e": None,
               "n_samples": None, "ended_utc": None, "reason": None, **fields}
        self._tell("run start", rec)
        self.runs.append(rec)
        self.save()
        self._emit({"utc": utc_now(), "what": "run started", **rec})
        return rec

    def finish_run(self, run_index: int, **fields: Any) -> dict[str, Any]:
        rec = self.run(run_index)
        rec.update(fields)
        rec.setdefault("ended_utc", utc_now())
        if rec.get("ended_utc") is None:
            rec["ended_utc"] = utc_now()
        self._tell("run end", rec)
        self.save()
        self._emit({"utc": utc_now(), "what": "run ended", **rec})
        return rec
