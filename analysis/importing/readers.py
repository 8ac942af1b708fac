"""Recordings as labs publish them: CSV/text tables, NumPy ``.npz``, MATLAB ``.mat``.

A file is read into a :class:`Recording`: a *table* (CSV: columns by name or by index)
or a *tree* (NPZ and ``.mat``: nested dicts, lists of trials, arrays), addressed by a
path such as ``data.trial(3).target`` (MATLAB's 1-based indices; ``{3}`` for a cell).
A path that passes through a list of trials without an index takes the run's ``trial``
there; a 2-D array at the end of a path holds one trial per row when a trial is given.

* CSV: ``comment`` prefix (lines starting with it are skipped), ``header`` row or none,
  ``delimiter`` (``","``, ``";"``, ``"\\t"``, ``" "`` for any whitespace).
* NPZ: object arrays (ragged trials, dicts) are pickles, and loading a pickle runs code
  from the file; they are refused unless the mapping sets ``allow_pickle = true``, and
  then loaded with a one-line warning.
* ``.mat`` v4–v7 through :func:`scipy.io.loadmat` (structs as dicts, struct arrays and
  cells as lists); v7.3 (HDF5) through h5py in MATLAB's layout (arrays stored
  transposed, struct-array fields and cells as object references).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from hoid.errors import DataError

__all__ = ["Recording", "FileFormat", "read_recording", "parse_path"]

_DELIMS = {",": ",", ";": ";", "\t": "\t", "tab": "\t", " ": r"\s+", "whitespace": r"\s+"}


@dataclass(frozen=True)
class FileFormat:
    """How the files of a mapping are written (the mapping's ``[format]`` table)."""

    comment: str | None = None
    header: bool = True
    delimiter: str = ","
    allow_pickle: bool = False


@dataclass
class Recording:
    """One file's content: ``table`` (name -> column, in file order) or ``tree``."""

    path: Path
    table: dict[str, np.ndarray] | None = None
    tree: Any = None
    notes: list[str] = field(default_factory=list)

    def column(self, *, name: str | None = None, index: int | None = None,
               trial: int | None = None, key: str = "") -> np.ndarray:
        """A 1-D float signal by column name/index (tables) or path (trees)."""
        if self.table is not None:
            if trial is not None:
                raise DataError(f"{self.path}: trial = {trial}; a table (CSV) holds one trial; "
                                "give one [[runs]] entry per file")
            names = list(self.table)
            if index is not None:
                if not 0 <= index < len(names):
                    raise DataError(f"{self.path}: {key}.index = {index}; the file has "
                                    f"{len(names)} columns (0..{len(names) - 1})")
                return self.table[names[index]]
            if name not in self.table:
                raise DataError(f"{self.path}: {key}.name = {name!r} is not a column; have "
                                f"{', '.join(names[:20])}")
            return self.table[name]
        if index is not None:
            raise DataError(f"{self.path}: {key}.index = {index}; columns by index exist in "
                            "tables (CSV) only; give name = \"path.to.array\"")
        v, used = resolve(self.tree, str(name), trial, self.path, key)
        if trial is not None and not used:
            a = np.asarray(v)
            if a.ndim == 2 and min(a.shape) > 1:
                if not 1 <= trial <= a.shape[0]:
                    raise DataError(f"{self.path}: {key} = {name!r} has {a.shape[0]} trials "
                                    f"(rows); trial = {trial}")
                v = a[trial - 1]
        return _vector(v, self.path, f"{key} = {name!r}")

    def trial_count(self, name: str, key: str) -> int:
        """How many trials the path ``name`` addresses (first list or rows of an array)."""
        if self.table is not None:
            return 1
        n = _count(self.tree, parse_path(name, self.path, key))
        if n is None:
            a = np.asarray(resolve(self.tree, name, None, self.path, key)[0])
            n = a.shape[0] if a.ndim == 2 and min(a.shape) > 1 else 1
        return n


def _vector(v: Any, path: Path, what: str) -> np.ndarray:
    a = np.asarray(v)
    if a.dtype == object:
        try:
            a = a.astype(float)
        except (TypeError, ValueError):
            raise DataError(f"{path}: {what} holds {type(a.flat[0]).__name__ if a.size else 'nothing'} "
                            "objects, not numbers; address one array of samples") from None
    if a.dtype.kind not in "fiub":
        raise DataError(f"{path}: {what} is of type {a.dtype}; allowed: an array of numbers")
    a = np.squeeze(a)
    if a.ndim != 1:
        raise DataError(f"{path}: {what} has shape {np.shape(v)}; allowed: one vector of samples "
                        "(or one row per trial with trial = N)")
    return a.astype(float)


_SEG = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:[({](\d+)[)}])?$")


def parse_path(name: str, where: Path | str = "", key: str = "") -> list[tuple[str, int | None]]:
    """``data.trial(3).target`` -> ``[("data", None), ("trial", 3), ("target", None)]``."""
    out = []
    for seg in str(name).split("."):
        m = _SEG.match(seg)
        if not m:
            raise DataError(f"{where}: {key} = {name!r}: segment {seg!r} is not NAME, NAME(N) or "
                            "NAME{N} (N from 1)")
        out.append((m.group(1), int(m.group(2)) if m.group(2) else None))
    return out


def _is_list(v: Any) -> bool:
    return isinstance(v, (list, tuple)) or (isinstance(v, np.ndarray) and v.dtype == object
                                            and v.ndim >= 1)


def _items(v: Any) -> list:
    return list(v) if isinstance(v, (list, tuple)) else list(np.ravel(v))


def _unwrap(v: Any) -> Any:
    if isinstance(v, np.ndarray) and v.dtype == object and v.ndim == 0:
        return v.item()
    return v


def resolve(tree: Any, name: str, trial: int | None, path: Path,
            key: str) -> tuple[Any, bool]:
    """The value at ``name``; the bool says whether ``trial`` was used on the way."""
    used = False
    cur = tree
    segs = parse_path(name, path, key)
    for j, (seg, idx) in enumerate(segs):
        cur = _unwrap(cur)
        if isinstance(cur, np.ndarray) and cur.dtype.names and seg in cur.dtype.names:
            cur = cur[seg]
        elif isinstance(cur, Mapping):
            if seg not in cur:
                have = ", ".join(k for k in list(cur)[:20] if not str(k).startswith("__"))
                raise DataError(f"{path}: {key} = {name!r}: no {seg!r} in "
                                f"{'the file' if j == 0 else '.'.join(s for s, _ in segs[:j])}; "
                                f"have {have}")
            cur = cur[seg]
        else:
            raise DataError(f"{path}: {key} = {name!r}: {'.'.join(s for s, _ in segs[:j]) or 'the file'} "
                            f"is not a struct (cannot take {seg!r})")
        cur = _unwrap(cur)
        if idx is not None or (_is_list(cur) and not _numeric_list(cur)):
            if not _is_list(cur):
                if idx == 1:
                    continue
                raise DataError(f"{path}: {key} = {name!r}: {seg} holds one element; index {idx}")
            items = _items(cur)
            i = idx
            if i is None:
                if trial is not None and not used:
                    i, used = trial, True
                elif len(items) == 1:
                    i = 1
                else:
                    raise DataError(f"{path}: {key} = {name!r}: {seg} holds {len(items)} trials; "
                                    "give trial = N or trials = \"all\" in [[runs]], or an index "
                                    f"{seg}(N)")
            if not 1 <= i <= len(items):
                raise DataError(f"{path}: {key} = {name!r}: {seg} holds {len(items)} elements; "
                                f"index {i} (allowed 1..{len(items)})")
            cur = items[i - 1]
    return cur, used


def _numeric_list(v: Any) -> bool:
    """An object array or list whose elements are all plain numbers (a signal, not trials)."""
    items = _items(v)
    return bool(items) and all(isinstance(x, (int, float, np.number)) for x in items)


def _count(tree: Any, segs: list[tuple[str, int | None]]) -> int | None:
    cur = tree
    for seg, idx in segs:
        cur = _unwrap(cur)
        cur = cur[seg] if isinstance(cur, Mapping) else cur[seg]
        cur = _unwrap(cur)
        if _is_list(cur) and not _numeric_list(cur):
            items = _items(cur)
            if idx is None:
                return len(items)
            cur = items[idx - 1]
    return None


# --- file types -------------------------------------------------------------------------


def _read_table(path: Path, fmt: FileFormat) -> Recording:
    import pandas as pd

    sep = _DELIMS.get(fmt.delimiter)
    if sep is None:
        raise DataError(f"{path}: format.delimiter = {fmt.delimiter!r}; allowed: "
                        "\",\", \";\", \"\\t\", \" \" (any whitespace)")
    if fmt.comment is None:
        with open(path, "rb") as fh:
            first = fh.readline().lstrip()
        if first[:1] in (b"#", b"%"):
            c = first[:1].decode()
            raise DataError(f"{path}: cannot read as a table: line 1 starts with {c!r} (a comment line?); "
                            f"set format.comment = \"{c}\" in the mapping")
    try:
        df = pd.read_csv(path, comment=fmt.comment or None, header=0 if fmt.header else None,
                         sep=sep, engine="python" if sep == r"\s+" else "c",
                         skipinitialspace=True, skip_blank_lines=True)
    except (ValueError, pd.errors.ParserError, UnicodeDecodeError, OSError) as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        hint = "" if fmt.comment else "; lines starting with '#'? set format.comment = \"#\""
        raise DataError(f"{path}: cannot read as a table ({msg}){hint}") from None
    cols: dict[str, np.ndarray] = {}
    for c in df.columns:
        v = pd.to_numeric(df[c], errors="coerce").to_numpy(float)
        bad = np.flatnonzero(np.isnan(v) & df[c].notna().to_numpy())
        if bad.size:
            raise DataError(f"{path}: column {c!r} row {int(bad[0]) + 1} = {df[c].iloc[bad[0]]!r} "
                            "is not a number" + ("" if fmt.header else
                                                 "; the file has a header row? set format.header = true"))
        cols[str(c)] = v
    return Recording(path, table=cols)


def _read_npz(path: Path, fmt: FileFormat, warn: Callable[[str], None]) -> Recording:
    try:
        with np.load(path, allow_pickle=fmt.allow_pickle) as z:
            tree = {k: z[k] for k in z.files}
    except ValueError as exc:
        if "allow_pickle" in str(exc):
            raise DataError(f"{path}: holds object arrays (Python pickles); loading them runs code "
                            "from the file; if you trust it, set allow_pickle = true in the "
                            "mapping's [format] table") from None
        raise DataError(f"{path}: cannot read the NPZ file ({exc})") from None
    except (OSError, EOFError) as exc:
        raise DataError(f"{path}: cannot read the NPZ file ({exc})") from None
    if fmt.allow_pickle and any(np.asarray(v).dtype == object for v in tree.values()):
        warn(f"warning: {path}: allow_pickle = true: its object arrays were unpickled, which runs "
             "code from the file")
    return Recording(path, tree=tree)


def _is_v73(path: Path) -> bool:
    with open(path, "rb") as f:
        head = f.read(128)
    return head.startswith(b"MATLAB 7.3") or b"\x89HDF" in head[:8]


def _read_mat(path: Path) -> Recording:
    try:
        if _is_v73(path):
            return Recording(path, tree=_read_h5(path))
        from scipy.io import loadmat

        m = loadmat(path, simplify_cells=True)
    except (ValueError, OSError, NotImplementedError, TypeError) as exc:
        raise DataError(f"{path}: cannot read the .mat file ({exc})") from None
    return Recording(path, tree={k: v for k, v in m.items() if not k.startswith("__")})


def _read_h5(path: Path) -> dict[str, Any]:
    """A MATLAB v7.3 file as nested dicts/lists/arrays (as scipy's ``simplify_cells``)."""
    try:
        import h5py
    except ImportError:
        raise DataError(f"{path}: a MATLAB v7.3 (HDF5) file needs h5py: pip install "
                        "'manctl[hdf5]'") from None

    def cls(obj) -> str:
        c = obj.attrs.get("MATLAB_class", b"")
        return c.decode() if isinstance(c, bytes) else str(c)

    def conv(obj, f) -> Any:
        if isinstance(obj, h5py.Group):
            fields = {k: conv(v, f) for k, v in obj.items()}
            arrays = [v for k, v in obj.items() if isinstance(v, h5py.Dataset)
                      and v.dtype == h5py.ref_dtype and cls(v) != "cell"]
            if arrays and len(arrays) == len(obj):      # struct array: fields of references
                n = max(len(v) for v in fields.values())
                return [{k: v[i] for k, v in fields.items()} for i in range(n)]
            return fields
        if obj.dtype == h5py.ref_dtype:
            return [conv(f[r], f) for r in np.ravel(obj[()].T)]
        if obj.attrs.get("MATLAB_empty", 0):
            return np.zeros(0)
        a = np.asarray(obj[()]).T
        if cls(obj) == "char":
            return "".join(map(chr, np.ravel(a)))
        return np.squeeze(a) if a.size > 1 else (a.reshape(()) if a.size == 1 else a)

    with h5py.File(path, "r") as f:
        return {k: conv(v, f) for k, v in f.items() if not k.startswith("#")}


def read_recording(path: str | Path, fmt: FileFormat | None = None, *,
                   warn: Callable[[str], None] | None = None) -> Recording:
    """Read one recording (``.csv``/``.txt``/``.tsv``/``.dat``, ``.npz``, ``.mat``).

    Raises
    ------
    DataError
        One line naming the file and what is allowed.
    """
    import sys

    path = Path(path)
    fmt = fmt or FileFormat()
    warn = warn or (lambda line: print(line, file=sys.stderr))
    if not path.is_file():
        raise DataError(f"{path}: no such recording")
    suf = path.suffix.lower()
    if suf in (".csv", ".txt", ".tsv", ".dat"):
        if suf == ".tsv" and fmt.delimiter == ",":
            fmt = FileFormat(fmt.comment, fmt.header, "\t", fmt.allow_pickle)
        return _read_table(path, fmt)
    if suf == ".npz":
        return _read_npz(path, fmt, warn)
    if suf == ".mat":
        return _read_mat(path)
    raise DataError(f"{path}: recording type {suf!r} is not supported; allowed: .csv, .txt, "
                    ".tsv, .dat, .npz, .mat")
