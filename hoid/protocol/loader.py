"""Loading and validation of protocol TOML files into :mod:`hoid.protocol.model`
objects; every mistake names the file, the dotted key, the value and what is allowed."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

from hoid.errors import HoidError, ProtocolError
from hoid.forcing import ForcingSet, forcing_from_mapping, load_forcing
from hoid.latin import is_carryover_balanced, is_latin, williams_square
from hoid.models.plants import ControlledElement, from_spec
from hoid.names import ID_RULE, is_id
from hoid.resources import protocol_dirs
from hoid.tomlfile import read_toml
from hoid.protocol.model import (
    DEFAULT_T_LR,
    DISPLAYS,
    OPERATOR_KEYS,
    Condition,
    ConditionOrder,
    Protocol,
    RunTiming,
    SessionPlan,
    TrainingRule,
)


# ---------------------------------------------------------------------------- loading
def available_protocols() -> tuple[str, ...]:
    """Names of the protocols found by name: those in the ``$MANCTL_PROTOCOLS`` folders
    and the shipped ones (``protocols/``)."""
    return tuple(sorted({p.stem for d in protocol_dirs() if d.is_dir() for p in d.glob("*.toml")}))


def protocol_path(name: str) -> Path:
    """The file of the protocol called ``name``: the first ``NAME.toml`` in the
    ``$MANCTL_PROTOCOLS`` folders, else the shipped one."""
    for d in protocol_dirs():
        path = d / f"{name}.toml"
        if path.is_file():
            return path
    raise ProtocolError(f"unknown protocol {name!r}; known protocols: {', '.join(available_protocols())} "
                        "(or give a .toml path, or a folder in $MANCTL_PROTOCOLS)")


def load_protocol(path_or_name: str | Path) -> Protocol:
    """Load and validate a protocol by name (``"bentinck2020"``, ``"smoke"``, ...) or path."""
    s = str(path_or_name)
    if isinstance(path_or_name, Path) or s.endswith(".toml") or "/" in s or "\\" in s:
        path = Path(path_or_name)
        if not path.is_file():
            raise ProtocolError(f"protocol file {path} does not exist")
    else:
        path = protocol_path(s)
    d, raw = read_toml(path, what="protocol file", error=ProtocolError)
    return _Loader(path, d, hashlib.sha256(raw).hexdigest()).protocol()


_TOP = {"name", "description", "source", "notes", "timing", "session", "order", "defaults", "conditions",
        "forcing_sets", "instructions"}
_COND = {"id", "label", "plant", "display", "preview_time", "forcing", "target_realisations", "disturbance",
         "disturbance_scaling", "operator", "notes"}
_DEFAULTS = {"forcing", "display", "preview_time", "target_realisations", "disturbance", "disturbance_scaling"}
DISTURBANCE_SCALINGS = ("plant_input", "output_equivalent")


#: upper bounds of every numeric protocol value: (largest allowed, unit); far above any
#: experiment's needs, low enough that a session's arrays fit in memory and it ends
LIMITS: Mapping[str, tuple[float, str]] = MappingProxyType({
    "timing.fs": (2000.0, "Hz"),
    "timing.duration": (3600.0, "s"),
    "timing.run_in": (3600.0, "s"),
    "timing.measurement": (3600.0, "s"),
    "timing.max_missed_steps": (10_000_000, "steps"),
    "timing.max_lateness_p99_ms": (10_000.0, "ms"),
    "session.familiarisation_runs": (100, "runs"),
    "session.measurement_runs": (100, "runs"),
    "session.break_every": (1000, "runs"),
    "session.break_s": (3600.0, "s"),
    "session.training.window": (100, "runs"),
    "session.training.min_runs": (1000, "runs"),
    "session.training.max_runs": (1000, "runs"),
    "session.training.tolerance": (10.0, "(coefficient of variation)"),
    "preview_time": (10.0, "s"),
    "plant coefficient": (1e6, ""),
    "instruction line": (300, "characters"),
    "operator parameter": (1e4, "(gains, s, rad/s)"),
})
#: the placeholders an instruction line may hold (experiment.instructions fills them in)
INSTRUCTION_FIELDS = ("where", "ahead", "axis", "preview_s", "control")


def _is_num(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


class _Loader:
    def __init__(self, path: Path, d: Mapping[str, Any], digest: str) -> None:
        self.path, self.d, self.digest = path, d, digest
        self.forcing: dict[str, ForcingSet] = {}

    # -- helpers
    def err(self, key: str, value: Any, allowed: str) -> ProtocolError:
        return ProtocolError(f"{self.path}: key '{key}' = {value!r} is invalid: {allowed}")

    def keys(self, prefix: str, d: Any, allowed: set[str]) -> None:
        if not isinstance(d, Mapping):
            raise self.err(prefix, d, "must be a table")
        for k in d:
            if k not in allowed:
                raise self.err(f"{prefix}.{k}" if prefix else k, d[k],
                               f"unknown key; allowed keys: {', '.join(sorted(allowed))}")

    def text(self, key: str, v: Any) -> str:
        if not isinstance(v, str):
            raise self.err(key, v, "must be a string")
        return v

    # -- sections
    def protocol(self) -> Protocol:
        d = self.d
        self.keys("", d, _TOP)
        for k in ("timing", "session", "order", "conditions"):
            if k not in d:
                raise self.err(k, None, f"missing; a protocol needs [{k}]" if k != "conditions"
                               else "missing; a protocol needs at least one [[conditions]] entry")
        notes = d.get("notes", [])
        if isinstance(notes, str):
            notes = [notes]
        if not isinstance(notes, list) or not all(isinstance(n, str) for n in notes):
            raise self.err("notes", notes, "must be a string or a list of strings")
        self.inline = d.get("forcing_sets", {})
        self.keys("forcing_sets", self.inline, set(self.inline) if isinstance(self.inline, Mapping) else set())
        timing = self.timing(d["timing"])
        session = self.session(d["session"])
        conds = self.conditions(d["conditions"], d.get("defaults", {}))
        for name, fs in self.forcing.items():
            users = [i for i, c in enumerate(conds) if c.forcing == name]
            n_per = timing.measurement / fs.base_period
            if abs(n_per - round(n_per)) > 1e-9 or round(n_per) < 1:
                raise self.err("timing.measurement", timing.measurement,
                               f"must be a whole number (>= 1) of base periods of forcing set {name!r} "
                               f"(T = {fs.base_period:g} s, used by conditions{users}); got {n_per:g} periods")
            n_T = fs.base_period * timing.fs
            if abs(n_T - round(n_T)) > 1e-6:
                raise self.err("timing.fs", timing.fs, f"base period {fs.base_period:g} s of forcing set {name!r} "
                               "must be a whole number of samples")
        order = self.order(d["order"], [c.id for c in conds])
        return Protocol(
            name=self.text("name", d.get("name", self.path.stem)), path=self.path.resolve(),
            content_hash=self.digest, description=self.text("description", d.get("description", "")),
            source=self.text("source", d.get("source", "")), notes=tuple(notes), conditions=tuple(conds),
            timing=timing, session=session, order=order, forcing=MappingProxyType(dict(self.forcing)),
            instructions=self.instructions(d.get("instructions", {})))

    def instructions(self, ins: Any) -> Mapping[str, tuple[str, ...]]:
        self.keys("instructions", ins, set(DISPLAYS))
        out = {}
        for k, v in ins.items():
            if not (isinstance(v, list) and v and all(isinstance(x, str) for x in v)):
                raise self.err(f"instructions.{k}", v, "must be a non-empty list of strings (lines)")
            for line in v:
                self.instruction_line(f"instructions.{k}", line)
            out[k] = tuple(v)
        return MappingProxyType(out)

    def bound(self, key: str, v: Any, limit: str | None = None) -> None:
        """Refuse ``v`` above the :data:`LIMITS` entry of ``limit`` (default ``key``)."""
        hi, unit = LIMITS[limit or key]
        if _is_num(v) and abs(v) > hi:
            raise self.err(key, v, f"must be at most {hi:g} {unit}".rstrip())

    def instruction_line(self, key: str, line: str) -> None:
        import string

        hi = int(LIMITS["instruction line"][0])
        if len(line) > hi:
            raise self.err(key, line[:40] + "…", f"lines must be at most {hi} characters")
        try:
            fields = [(name, spec, conv) for _, name, spec, conv in string.Formatter().parse(line)
                      if name is not None]
        except ValueError as exc:
            raise self.err(key, line, f"is not a valid line ({exc}); write {{{{ and }}}} for "
                                      "braces") from None
        for name, spec, conv in fields:
            if name not in INSTRUCTION_FIELDS or spec or conv:
                raise self.err(key, line, "placeholders must be one of "
                               + ", ".join("{" + f + "}" for f in INSTRUCTION_FIELDS)
                               + " (without format specifications)")

    def timing(self, t: Any) -> RunTiming:
        self.keys("timing", t, {"duration", "run_in", "measurement", "fs", "max_missed_steps",
                                "max_lateness_p99_ms"})
        m = t.get("max_missed_steps", 0)
        if isinstance(m, bool) or not isinstance(m, int) or m < 0:
            raise self.err("timing.max_missed_steps", m, "must be an integer >= 0 (steps)")
        p99 = t.get("max_lateness_p99_ms", 5.0)
        if not _is_num(p99) or p99 <= 0:
            raise self.err("timing.max_lateness_p99_ms", p99, "must be a number > 0 (ms)")
        for k, v in t.items():
            if not _is_num(v):
                raise self.err(f"timing.{k}", v, "must be a finite number (s, or Hz for fs)")
            self.bound(f"timing.{k}", v)
        v = {**RunTiming().to_dict(), **t}
        if v["fs"] <= 0:
            raise self.err("timing.fs", v["fs"], "must be > 0 (Hz)")
        for k, lo in (("run_in", 0.0), ("measurement", None), ("duration", None)):
            if v[k] < 0 or (lo is None and v[k] == 0):
                raise self.err(f"timing.{k}", v[k], "must be >= 0 (s)" if lo == 0.0 else "must be > 0 (s)")
        if v["run_in"] + v["measurement"] > v["duration"] + 1e-9:
            raise self.err("timing.measurement", v["measurement"],
                           f"run_in + measurement = {v['run_in'] + v['measurement']:g} s must not exceed "
                           f"duration = {v['duration']:g} s")
        try:
            return RunTiming(**t)
        except HoidError as exc:  # whole-sample checks
            key = next(k for k in ("duration", "run_in", "measurement") if f"timing {k}=" in str(exc))
            raise self.err(f"timing.{key}", v[key], str(exc)) from None

    def session(self, s: Any) -> SessionPlan:
        self.keys("session", s, {"familiarisation_runs", "training", "measurement_runs", "break_every", "break_s"})
        tr = s.get("training", {})
        self.keys("session.training", tr, {"window", "tolerance", "min_runs", "max_runs"})
        for k, v in tr.items():
            ok = (_is_num(v) and v > 0) if k == "tolerance" else (isinstance(v, int) and not isinstance(v, bool)
                                                                  and v >= 1)
            if not ok:
                raise self.err(f"session.training.{k}", v, "must be a number > 0 (coefficient of variation)"
                               if k == "tolerance" else "must be an integer >= 1 (runs)")
            self.bound(f"session.training.{k}", v)
        try:
            rule = TrainingRule(**tr)
        except HoidError as exc:
            raise self.err("session.training", dict(tr), str(exc)) from None
        for k, v in s.items():
            if k == "training":
                continue
            if k == "break_s":
                if not (_is_num(v) and v >= 0):
                    raise self.err(f"session.{k}", v, "must be a number >= 0 (s)")
            elif not (isinstance(v, int) and not isinstance(v, bool) and v >= (1 if k == "measurement_runs" else 0)):
                raise self.err(f"session.{k}", v, f"must be an integer >= {1 if k == 'measurement_runs' else 0}")
            self.bound(f"session.{k}", v)
        kw = {k: v for k, v in s.items() if k != "training"}
        try:
            return SessionPlan(training=rule, **kw)
        except HoidError as exc:
            raise self.err("session.measurement_runs", kw.get("measurement_runs", 5), str(exc)) from None

    def order(self, o: Any, ids: list[str]) -> ConditionOrder:
        self.keys("order", o, {"kind", "table", "note", "expect_balanced"})
        kind = o.get("kind")
        note = self.text("order.note", o.get("note", ""))
        if kind == "williams":
            if "table" in o:
                raise self.err("order.table", o["table"], "not allowed with kind = 'williams' (the table is generated)")
            table = tuple(tuple(ids[i] for i in row) for row in williams_square(len(ids)))
        elif kind == "table":
            tab = o.get("table")
            if not isinstance(tab, list) or not tab or not all(isinstance(r, list) for r in tab):
                raise self.err("order.table", tab, "must be a list of rows, each a list of condition ids")
            for i, row in enumerate(tab):
                for j, cid in enumerate(row):
                    if cid not in ids:
                        raise self.err(f"order.table[{i}][{j}]", cid, f"must be a condition id: {', '.join(ids)}")
                if sorted(row) != sorted(ids):
                    raise self.err(f"order.table[{i}]", row,
                                   f"each row must hold every condition exactly once ({', '.join(ids)})")
            if not is_latin(tab):
                raise self.err("order.table", tab, "is not a Latin square: every condition must appear equally "
                               "often in every column (position), with a number of rows that is a multiple of "
                               f"{len(ids)}")
            table = tuple(tuple(r) for r in tab)
        else:
            raise self.err("order.kind", kind, "must be 'williams' (generated balanced square) or 'table'")
        expect = o.get("expect_balanced", False)
        if not isinstance(expect, bool):
            raise self.err("order.expect_balanced", expect, "must be true or false")
        if expect and not is_carryover_balanced(table):
            raise self.err("order.table", [list(r) for r in table], "is not first-order carry-over balanced "
                           "(expect_balanced = true): some ordered neighbour pairs occur more often than others")
        return ConditionOrder(kind, table, note)

    def resolve_forcing(self, key: str, name: Any) -> str:
        if not isinstance(name, str) or not name:
            raise self.err(key, name, "must be the name of a forcing set (inline [forcing_sets.NAME], a file "
                           "path, or a shipped set)")
        if name in self.forcing:
            return name
        try:
            if name in self.inline:
                fs = forcing_from_mapping(self.inline[name], origin=str(self.path), prefix=f"forcing_sets.{name}",
                                          name=name)
            elif name.endswith((".toml", ".json")):
                fs = load_forcing(self.path.parent / name)
            else:
                fs = load_forcing(name)
        except HoidError as exc:
            if name in self.inline:  # message already names this file and the key
                raise ProtocolError(str(exc)) from None
            raise self.err(key, name, str(exc)) from None
        self.forcing[name] = fs
        return name

    def conditions(self, cs: Any, defaults: Any) -> list[Condition]:
        self.keys("defaults", defaults, _DEFAULTS)
        if not isinstance(cs, list) or not cs or not all(isinstance(c, Mapping) for c in cs):
            raise self.err("conditions", cs, "must be a non-empty array of tables ([[conditions]])")
        out: list[Condition] = []
        for i, c in enumerate(cs):
            p = f"conditions[{i}]"
            self.keys(p, c, _COND)
            c = {**defaults, **c}
            if "id" not in c:
                raise self.err(f"{p}.id", None, "missing; every condition needs a unique id")
            cid = self.text(f"{p}.id", c["id"])
            if not is_id(cid):  # it becomes part of run-file and output file names
                raise self.err(f"{p}.id", cid, ID_RULE)
            if cid in [o.id for o in out]:
                raise self.err(f"{p}.id", cid, "must be an id not used by another condition")
            if "plant" not in c:
                raise self.err(f"{p}.plant", None, "missing; e.g. plant = { type = 'DI', gain = 5.0 }")
            try:
                plant = from_spec(c["plant"])
            except HoidError as exc:
                raise self.err(f"{p}.plant", c["plant"], str(exc)) from None
            hi = LIMITS["plant coefficient"][0]
            coefs = [float(x) for x in (*plant.num, *plant.den, plant.K)]
            if not all(math.isfinite(x) and abs(x) <= hi for x in coefs):
                raise self.err(f"{p}.plant", c["plant"], f"gain and coefficients must be at most "
                               f"{hi:g} in magnitude (the plant output must stay finite)")
            display = c.get("display", "preview")
            if display not in DISPLAYS:
                raise self.err(f"{p}.display", display, f"must be one of {', '.join(DISPLAYS)}")
            tp = c.get("preview_time")
            if tp is None or not _is_num(tp) or tp < 0:
                raise self.err(f"{p}.preview_time", tp, "must be a number >= 0 (s)")
            self.bound(f"{p}.preview_time", tp, "preview_time")
            if display == "preview" and tp <= 0:
                raise self.err(f"{p}.preview_time", tp, "must be > 0 s for display = 'preview'")
            if display != "preview" and tp != 0:
                raise self.err(f"{p}.preview_time", tp, f"must be 0 for display = {display!r}")
            fname = self.resolve_forcing(f"{p}.forcing", c.get("forcing"))
            fs = self.forcing[fname]
            reals = c.get("target_realisations", list(range(1, fs.n_realisations + 1)))
            if (not isinstance(reals, list) or not reals
                    or not all(isinstance(r, int) and not isinstance(r, bool) for r in reals)
                    or len(set(reals)) != len(reals) or not all(1 <= r <= fs.n_realisations for r in reals)):
                raise self.err(f"{p}.target_realisations", reals,
                               f"must be distinct integers in 1..{fs.n_realisations} (realisations of forcing set "
                               f"{fname!r})")
            dist = c.get("disturbance", False)
            if not isinstance(dist, bool):
                raise self.err(f"{p}.disturbance", dist, "must be true or false")
            if dist and not fs.has_disturbance:
                raise self.err(f"{p}.disturbance", dist, f"forcing set {fname!r} has no disturbance signal")
            scaling = c.get("disturbance_scaling", "plant_input")
            if scaling not in DISTURBANCE_SCALINGS:
                raise self.err(f"{p}.disturbance_scaling", scaling, f"must be one of {', '.join(DISTURBANCE_SCALINGS)}")
            op = self.operator(f"{p}.operator", c.get("operator"), plant, display, float(tp))
            out.append(Condition(cid, self.text(f"{p}.label", c.get("label", cid)), plant, float(tp), display, fname,
                                 tuple(reals), dist, op, self.text(f"{p}.notes", c.get("notes", "")), scaling))
        return out

    def operator(self, p: str, op: Any, plant: ControlledElement, display: str, tp: float) -> Mapping[str, float]:
        if not isinstance(op, Mapping):
            raise self.err(p, op, "missing or not a table; needs the reference operator parameters and noise_ratio")
        for k, v in op.items():
            if k not in OPERATOR_KEYS:
                raise self.err(f"{p}.{k}", v, f"unknown operator key; allowed: {', '.join(OPERATOR_KEYS)}")
            if not _is_num(v) or v < 0:
                raise self.err(f"{p}.{k}", v, "must be a finite number >= 0")
            self.bound(f"{p}.{k}", v, "operator parameter")
        for k in ("K_e", "omega_nms", "zeta_nms", "T_lr"):
            if k in op and op[k] <= 0:
                raise self.err(f"{p}.{k}", op[k], "must be > 0")
        if "noise_ratio" in op and not op["noise_ratio"] < 1:
            raise self.err(f"{p}.noise_ratio", op["noise_ratio"], "must be in [0, 1) (sigma_un^2/sigma_u^2)")
        need = ["K_e", "tau_v", "omega_nms", "zeta_nms", "noise_ratio"]
        need += {"DI": ["T_Le"], "gain": ["T_le"]}.get(plant.kind, [])
        if display != "compensatory":
            need.append("K_f")
        if display == "preview":
            need += ["tau_f", "T_lf"]
        if plant.kind not in DEFAULT_T_LR:
            need.append("T_lr")
        for k in need:
            if k not in op:
                raise self.err(f"{p}.{k}", None, f"missing; a {plant.kind} plant with a {display} display needs "
                               f"{', '.join(need)}")
        if display == "pursuit":
            for k in ("tau_f", "T_lf"):
                if op.get(k, 0) != 0:
                    raise self.err(f"{p}.{k}", op[k], "must be 0 or absent for a pursuit display (H_op = K_f)")
        if display == "compensatory":
            for k in ("K_f", "tau_f", "T_lf"):
                if k in op:
                    raise self.err(f"{p}.{k}", op[k], "not allowed for a compensatory display (H_op = 1)")
        if display != "preview":
            for k in ("K_n", "tau_n", "T_ln"):
                if k in op:
                    raise self.err(f"{p}.{k}", op[k], "near-viewpoint parameters need display = 'preview'")
        if "tau_f" in op and op["tau_f"] > tp + 1e-12:
            raise self.err(f"{p}.tau_f", op["tau_f"], f"must be <= preview_time = {tp:g} s (the far viewpoint "
                           "lies within the preview)")
        vals = {k: float(v) for k, v in op.items()}
        vals.setdefault("T_lr", DEFAULT_T_LR.get(plant.kind, 0.0))
        return MappingProxyType(vals)
