"""Property tests: whatever a protocol, lab config, run file or session manifest holds,
its reader either accepts it or raises one of the suite's own errors
(:class:`hoid.errors.HoidError`) -- never a bare ``KeyError``, ``TypeError``,
``UnicodeDecodeError`` or ``AttributeError``, which the command lines would show as a
traceback.  Example counts are kept modest so the module runs in well under 30 s."""

from __future__ import annotations

import json
import re
import shutil
import tempfile
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from experiment import runfile as rf
from hoid.errors import HoidError

ROOT = Path(__file__).resolve().parents[1]
V1 = ROOT / "tests" / "data" / "runfile_v1"
SETTINGS = settings(max_examples=200, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow])

# JSON values of every kind, small
_scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**13),
                     st.floats(allow_nan=True, allow_infinity=True),
                     st.text(max_size=12), st.sampled_from(["", ".", "..", "a/b", "S01", "1e3"]))
JSON = st.recursive(_scalars, lambda c: st.one_of(st.lists(c, max_size=4),
                                                  st.dictionaries(st.text(max_size=6), c, max_size=4)),
                    max_leaves=8)


_OTHERS = [None, True, False, -1, 0, 1, 10**13, -2.5, 0.5, float("nan"), float("inf"), "",
           "abc", "../x", "a/b", "100.0", [], [1, "a"], {}, {"a": 1}]


def _mutate(rnd, obj, depth=0):
    """``obj`` with one value (at any depth, chosen uniformly) replaced by a value of
    another type, or a key deleted.  Choices come from ``rnd`` so that every key is
    equally likely (hypothesis' own draws favour the first elements)."""
    if not isinstance(obj, (dict, list)) or not obj or (depth and rnd.random() < 0.25):
        return rnd.choice(_OTHERS + ([obj + "/", "." + obj] if isinstance(obj, str) else []))
    if isinstance(obj, dict):
        key = rnd.choice(sorted(obj))
        out = dict(obj)
        if rnd.random() < 0.15:
            del out[key]
        else:
            out[key] = _mutate(rnd, obj[key], depth + 1)
        return out
    i = rnd.randrange(len(obj))
    return [*obj[:i], _mutate(rnd, obj[i], depth + 1), *obj[i + 1:]]


@st.composite
def mutated(draw, base):
    """``base`` with 1-3 mutations, or (sometimes) any JSON value at all."""
    if draw(st.integers(0, 14)) == 0:
        return draw(JSON)
    rnd = draw(st.randoms(use_true_random=False))
    out = base
    for _ in range(rnd.randint(1, 3)):
        out = _mutate(rnd, out)
    return out


# ------------------------------------------------------------------ run-file metadata
_RUN = V1 / "S02" / "S02_DI-t_meas_r002.parquet"
_TABLE = pq.read_table(_RUN)
_META = json.loads(_TABLE.schema.metadata[rf.META_KEY])
_META_V2 = {**_META, "format_version": 2, "data_sha256": rf.data_checksum(
    {n: _TABLE.column(n).to_numpy() for n in rf.COLUMN_NAMES})}


@SETTINGS
@given(meta=st.one_of(mutated(_META), mutated(_META_V2)), raw=st.booleans())
def test_run_metadata_reader_raises_only_suite_errors(meta, raw):
    from analysis.loading import load_run

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "S02_DI-t_meas_r002.parquet"
        blob = json.dumps(meta).encode() if not raw else json.dumps(meta).encode()[:-1]
        pq.write_table(_TABLE.replace_schema_metadata({rf.META_KEY: blob}), p)
        for read in (rf.read_meta, rf.read_run, load_run):
            try:
                read(p)
            except HoidError:
                pass


# ------------------------------------------------------------------ session manifest
_MANIFEST = json.loads((V1 / "S01" / "session.json").read_text())


@SETTINGS
@given(data=mutated(_MANIFEST), garbage=st.one_of(st.none(), st.binary(max_size=40)))
def test_manifest_reader_raises_only_suite_errors(data, garbage):
    from analysis.loading import select_runs
    from experiment.manifest_writer import Manifest

    with tempfile.TemporaryDirectory() as d:
        folder = Path(d) / "S01"
        folder.mkdir()
        m = folder / "session.json"
        m.write_bytes(garbage if garbage is not None else json.dumps(data).encode())
        # two of the stored runs, so that the manifest's file lists can point at files
        for name in ("S01_SI-td_meas_r003.parquet", "S01_DI-t_meas_r007.parquet"):
            shutil.copy(V1 / "S01" / name, folder / name)
        for read in (rf.read_manifest, Manifest.load):
            try:
                read(m)
            except HoidError:
                pass
        try:
            select_runs(folder, strict=False)
        except HoidError:
            pass


# ------------------------------------------------------------------ protocol loader
_PROTOCOL_LINES = (ROOT / "protocols" / "smoke.toml").read_text().splitlines()
_VALUE_LINES = [i for i, line in enumerate(_PROTOCOL_LINES)
                if "=" in line and not line.lstrip().startswith("#")]
_TOML_VALUES = st.sampled_from([
    '"abc"', '""', '"../x"', '"a/b"', '"S 1"', "0", "-1", "1e12", "-1e12", "1.5", "0.0",
    "nan", "inf", "-inf", "true", "false", "[]", "[1, 2]", '["a", 1]', "{}",
    "{ type = \"SI\" }", "{ type = \"DI\", gain = \"x\" }", "{ num = [1], den = [] }",
    "[[1], [2]]", '"preview"', '"williams"', "2", "100.0", "30.0", "3"])


#: every ``key = value`` of the file, inline tables' keys included (``gain`` of a plant)
_ASSIGN = re.compile(r'(?P<k>[A-Za-z_]+)\s*=\s*(?P<v>"[^"]*"|\[[^\]]*\]|[^,}\s]+)')
_SITES = [(i, m.start("v"), m.end("v")) for i in _VALUE_LINES
          for m in _ASSIGN.finditer(_PROTOCOL_LINES[i])]


@st.composite
def protocol_text(draw):
    lines = list(_PROTOCOL_LINES)
    for _ in range(draw(st.integers(1, 3))):
        how = draw(st.integers(0, 5))
        if how == 0:
            lines[draw(st.sampled_from(_VALUE_LINES))] = ""  # key removed
        elif how == 1:
            lines.insert(draw(st.sampled_from(_VALUE_LINES)),
                         f"{draw(st.sampled_from(['bogus', 'id', 'fs', 'plant']))} = "
                         f"{draw(_TOML_VALUES)}")
        else:  # one value (top-level or inside an inline table) replaced
            i, a, b = draw(st.sampled_from(_SITES))
            if len(lines[i]) >= b and lines[i] == _PROTOCOL_LINES[i]:
                lines[i] = lines[i][:a] + draw(_TOML_VALUES) + lines[i][b:]
    return "\n".join(lines) + "\n"


@settings(SETTINGS, max_examples=200)
@given(text=st.one_of(protocol_text(), st.text(max_size=60)))
def test_protocol_loader_raises_only_suite_errors(text):
    from hoid.protocol import load_protocol

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "fuzz.toml"
        p.write_text(text)
        try:
            load_protocol(p)
        except HoidError:
            pass


# ------------------------------------------------------------------ lab config loader
_CONFIG_VALUES = st.sampled_from([
    '"no"', '"yes"', "true", "false", "1", "0", "-1", "-1.5", "1920.7", "1e12", "nan",
    "inf", '"abc"', "[]", "{}", '"up"', '"right"', '"fifo"', '"normal"', "2.0", "[1, 2]"])
_CONFIG_KEYS = {
    "display": ["width_px", "height_px", "fullscreen", "screen_width_in", "orientation",
                "time_scale_in_per_s", "refresh_hz"],
    "joystick": ["axis", "sign", "gain", "dead_zone", "name"],
    "keyboard": ["gain", "tau"], "mouse": ["gain"], "timing": ["spin_s", "priority"]}


@st.composite
def config_text(draw):
    out = []
    for table in draw(st.lists(st.sampled_from(sorted(_CONFIG_KEYS)), max_size=3, unique=True)):
        out.append(f"[{table}]")
        for key in draw(st.lists(st.sampled_from(_CONFIG_KEYS[table]), max_size=3, unique=True)):
            out.append(f"{key} = {draw(_CONFIG_VALUES)}")
    if draw(st.integers(0, 5)) == 0:  # a table given as a plain value
        out.insert(0, f"{draw(st.sampled_from(sorted(_CONFIG_KEYS)))} = {draw(_CONFIG_VALUES)}")
    return "\n".join(out) + "\n"


@SETTINGS
@given(text=st.one_of(config_text(), st.text(max_size=40)),
       raw=st.one_of(st.none(), st.binary(max_size=20)))
def test_lab_config_loader_raises_only_suite_errors(text, raw):
    from experiment.config import load_config

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "lab.toml"
        if raw is not None:
            p.write_bytes(raw)
        else:
            p.write_text(text)
        try:
            load_config(p)
        except HoidError:
            pass
