"""The one reader of every TOML file the suite reads (protocols, local config, import
mappings, forcing sets, reference tables, constants).

It refuses, in one line naming the file, what the standard parser turns into a crash or
an unbounded amount of work: nesting deeper than :data:`MAX_DEPTH` (``tomllib`` recurses
once per level of arrays and inline tables, so a file nested a few thousand deep ends in
``RecursionError``), files larger than :data:`MAX_BYTES`, bytes that are not UTF-8, and
TOML syntax errors.
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path
from typing import Any

from hoid.errors import DataError, HoidError

__all__ = ["read_toml", "parse_toml", "MAX_DEPTH", "MAX_BYTES", "toml_depth"]

#: deepest nesting of tables and arrays a file may have (the suite's own files use 4)
MAX_DEPTH = 32
#: largest TOML file read (bytes); the largest shipped file is a few tens of KiB
MAX_BYTES = 16 * 1024 * 1024


def toml_depth(value: Any) -> int:
    """Nesting depth of parsed TOML (a scalar 0, ``{}`` or ``[]`` 1), found iteratively."""
    depth, stack = 0, [(value, 0)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, dict):
            d += 1
            stack.extend((x, d) for x in v.values())
        elif isinstance(v, list):
            d += 1
            stack.extend((x, d) for x in v)
        depth = max(depth, d)
    return depth


def _bracket_depth(text: str) -> int:
    # an upper bound of the nesting of arrays and inline tables ([ and { outside of
    # strings and comments), found before the recursive parser sees the text
    depth = best = 0
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c in "\"'":
            q3 = text.startswith(c * 3, i)
            end = text.find(c * 3 if q3 else c, i + (3 if q3 else 1))
            while end != -1 and c == '"' and text[end - 1] == "\\":
                # an escaped quote (an even run of backslashes escapes nothing)
                k = end - 1
                while k >= 0 and text[k] == "\\":
                    k -= 1
                if (end - 1 - k) % 2 == 0:
                    break
                end = text.find(c * 3 if q3 else c, end + 1)
            i = n if end == -1 else end + (3 if q3 else 1)
            continue
        if c == "#":
            nl = text.find("\n", i)
            i = n if nl == -1 else nl + 1
            continue
        if c in "[{":
            depth += 1
            best = max(best, depth)
        elif c in "]}":
            depth = max(0, depth - 1)
        i += 1
    return best


def parse_toml(text: str, *, where: str, error: type[HoidError] = DataError,
               max_depth: int = MAX_DEPTH) -> dict[str, Any]:
    """Parse TOML text; ``where`` names it in errors (raised as ``error``)."""
    if _bracket_depth(text) > max_depth + 1:  # a table header's [[ ]] counts once more
        raise error(f"{where}: TOML nested deeper than {max_depth} levels; allowed: at most "
                    f"{max_depth} levels of tables and arrays")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{where}: not valid TOML ({exc})") from None
    except RecursionError:
        raise error(f"{where}: TOML nested too deeply; allowed: at most {max_depth} levels "
                    "of tables and arrays") from None
    if toml_depth(data) > max_depth:
        raise error(f"{where}: TOML nested deeper than {max_depth} levels; allowed: at most "
                    f"{max_depth} levels of tables and arrays")
    return data


def read_toml(path: str | os.PathLike, *, what: str = "file",
              error: type[HoidError] = DataError, max_depth: int = MAX_DEPTH,
              max_bytes: int = MAX_BYTES) -> tuple[dict[str, Any], bytes]:
    """Read and parse a TOML file; ``(data, raw bytes)`` (the bytes for hashing).

    Parameters
    ----------
    path : path-like
        The file.
    what : str
        What the file is (``"protocol file"``, ``"config file"``), for messages.
    error : HoidError subclass
        The error raised for every refusal (a missing file included).
    max_depth, max_bytes : int
        Limits (see :data:`MAX_DEPTH`, :data:`MAX_BYTES`).
    """
    p = Path(path)
    try:
        with p.open("rb") as fh:
            raw = fh.read(max_bytes + 1)
    except OSError as exc:
        raise error(f"{what} {p}: cannot be read ({exc.strerror or exc})") from None
    if len(raw) > max_bytes:
        raise error(f"{what} {p}: larger than {max_bytes} bytes; allowed: at most "
                    f"{max_bytes} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{what} {p}: not UTF-8 text ({exc.reason} at byte {exc.start}); "
                    "allowed: a UTF-8 TOML file") from None
    return parse_toml(text, where=f"{what} {p}", error=error, max_depth=max_depth), raw
