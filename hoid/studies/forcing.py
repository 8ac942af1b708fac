"""Sensitivity of the paper2 findings to the unknowns of the forcing design.

The thesis does not print its 10-sine sets, and the disturbance's meaning (added at the
plant input as it is, or as its open-loop effect at the plant output) is a reading
(Paper II Sec. IV-B; App. 7).  ``python -m hoid study forcing`` runs the key paper2
cells for every combination of forcing set × disturbance scaling (default
{bentinck2020, vanderel2016} × {plant_input, output_equivalent}), one ordinary study per
combination in ``OUT/<forcing>__<scaling>/`` (each resumable, with its own
fingerprint), and writes the median MAE of U2_td, OLDF, CLDF_t and SSID side by side
(``OUT/forcing_summary.md`` and ``.parquet``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import pandas as pd

from hoid.studies.spec import StudySpec, build_study

__all__ = ["FORCING_SETS", "SCALINGS", "KEY_METHODS", "forcing_specs", "side_by_side", "forcing_block"]

FORCING_SETS: tuple[str, ...] = ("bentinck2020", "vanderel2016")
SCALINGS: tuple[str, ...] = ("plant_input", "output_equivalent")
KEY_METHODS: tuple[str, ...] = ("U2_td", "OLDF", "CLDF_t", "SSID")


def forcing_specs(*, forcing_sets: Sequence[str] = FORCING_SETS, scalings: Sequence[str] = SCALINGS,
                  methods: Sequence[str] | None = None, **options: Any) -> dict[tuple[str, str], StudySpec]:
    """One paper2 spec per (forcing set, disturbance scaling); ``options`` as
    :func:`hoid.studies.spec.build_study` (plants, noise ratios, realisations, ...)."""
    options.setdefault("noise_ratios", (0.0, 0.5))
    return {(f, s): build_study("paper2", methods=tuple(methods or KEY_METHODS), forcing=f,
                                disturbance_scaling=s, **options)
            for f in forcing_sets for s in scalings}


def side_by_side(results: dict[tuple[str, str], pd.DataFrame], stat: str = "median") -> pd.DataFrame:
    """MAE (``stat`` over realisations) per plant, noise ratio and method, one column
    per forcing set × scaling."""
    from hoid.studies.tables import fit_rows

    cols = {}
    for (f, s), df in results.items():
        fits = fit_rows(df)
        if fits.empty:
            continue
        cols[f"{f} / {s}"] = fits.groupby(["plant", "noise_ratio", "method"])["mae"].agg(stat)
    return pd.DataFrame(cols)


def write_side_by_side(table: pd.DataFrame, out: str | Path, command: str = "") -> Path:
    """``forcing_summary.md`` (and ``.parquet``) in ``out``."""
    out = Path(out)
    table.to_parquet(out / "forcing_summary.parquet")
    lines = ["# Forcing-design sensitivity: median MAE (%) per cell", ""]
    if command:
        lines += [f"Command: `{command}`", ""]
    from hoid.studies.tables import _markdown

    lines.append(_markdown(table.reset_index()))
    path = out / "forcing_summary.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def forcing_block(results: dict[tuple[str, str], pd.DataFrame], command: str = "") -> str:
    """The generated block ``forcing`` of docs/reproduction.md: MAE (%) median (mean)
    over the realisations per plant, noise ratio and method, one column per forcing set
    × disturbance scaling."""
    med, mean = side_by_side(results, "median"), side_by_side(results, "mean")
    n = [int(df.loc[df["noise_ratio"] > 0, "realisation"].max()) for df in results.values()
         if len(df) and (df["noise_ratio"] > 0).any()]
    lines = [f"Command: `{command}`" if command else "", "",
             f"Realisations per noisy cell: {max(n) if n else 0}. MAE (%, Paper II Eq. 12), median over the "
             "realisations, mean in brackets:", ""]
    if med.empty:
        return "\n".join(lines + ["(no finished fits)"]).lstrip("\n")
    cols = [c.replace(" / ", ", ").replace("_", " ") for c in med.columns]
    lines += ["| plant | NR | method | " + " | ".join(cols) + " |", "|---|---|---|" + "---|" * len(cols)]
    order = {m: i for i, m in enumerate(KEY_METHODS)}
    keys = sorted(med.index, key=lambda k: (k[0] != "DI", k[1], order.get(k[2], 99), k[2]))
    for plant, nr, m in keys:
        cells = []
        for c in med.columns:
            a, b = med.loc[(plant, nr, m), c], mean.loc[(plant, nr, m), c]
            if not pd.notna(a):
                cells.append("–")
            else:
                cells.append(f"{a:.3g}" if nr == 0 else f"{a:.3g} ({b:.3g})")
        lines.append(f"| {plant} | {nr:g} | {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines).lstrip("\n")
