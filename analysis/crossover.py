"""Forcing bandwidth and McRuer's verbal adjustment rules (App. 7.2, Eqs. 7.1–7.3).

Crossover frequency and phase margin themselves are computed by the suite's one
implementation, :func:`hoid.metrics.crossover` (measured DFs and fitted models alike,
phase margin in the branch :data:`hoid.metrics.PHASE_MARGIN_BRANCH`).

Forcing bandwidth ω_i
---------------------
McRuer et al. (1965) and the thesis (App. 3, App. 7.2) define ω_i on the forcing
function's own spectrum: the frequency up to which it carries its power, above which it
is attenuated (the "−20 dB after ω_i" designs).  A disturbance that the experiment
defines by its effect at the plant output (``disturbance_scaling = "output_equivalent"``)
enters the plant input filtered by the inverse plant; its own spectrum is then the
output-equivalent one, ``|F_d·H_ce|``, not the inverse-plant-shaped input amplitudes
(whose growth with ω hides the drop).  :func:`forcing_spectrum` undoes that shaping,
:func:`forcing_bandwidth` applies the rule.

McRuer's rules: sourced numbers or none
---------------------------------------
App. 7.2 prints the rules' form (Eqs. 7.1–7.3) and the common slope 0.18, not the
per-plant constants ω_c0, τ_0 and Δτ.  :func:`mcruer_prediction` returns numbers only
for a plant kind whose constants are in ``data/reference/crossover/mcruer_jex1967.toml``
with their primary source, table and page; the file holds none today (the copies of
McRuer et al. 1965, McRuer & Jex 1967 and McRuer & Krendel 1974 at hand lack the tables),
so predictions are NaN and the reports state the rules qualitatively
(:data:`MCRUER_RULES`) and check the measured crossovers against their directions
(:func:`mcruer_checks`).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from hoid.errors import DataError, ParameterError, check_option
from hoid.tomlfile import read_toml

__all__ = ["forcing_bandwidth", "forcing_spectrum", "mcruer_prediction", "mcruer_constants",
           "mcruer_file", "mcruer_checks", "MCRUER_RULES", "CONSTANT_KEYS", "SOURCE_KEYS", "DROP_FACTOR"]

#: the constants of one plant kind (rad/s, s, s per rad/s) and what must name their source
CONSTANT_KEYS = ("omega_c0", "tau_0", "delta_tau")
SOURCE_KEYS = ("reference", "table", "page")

#: McRuer's rules as the thesis states them, without numbers that have no source:
#: (id, statement, source)
MCRUER_RULES: tuple[tuple[str, str, str], ...] = (
    ("bandwidth", "ω_c rises with the forcing bandwidth ω_i, with the same slope for every plant "
                  "(Eq. 7.1: ω_c = ω_c0(H_c) + 0.18 ω_i)", "App. 7.2, Eq. 7.1"),
    ("delay", "the effective delay τ_e falls linearly as ω_i rises (Eq. 7.2: τ_e = τ_0(H_c) − Δτ(H_c) ω_i)",
     "App. 7.2, Eq. 7.2"),
    ("margin", "φ_m = 90° − τ_e ω_c: a higher crossover frequency goes with a lower phase margin",
     "App. 7.2, Eq. 7.3"),
    ("plant", "with SI (K/s) dynamics both ω_c and φ_m are higher than with DI (K/s²) dynamics",
     "App. 7.2 ('with SI dynamics, higher crossover frequencies and higher phase margins are found, "
     "as expected')"),
    ("preview", "the rules are for compensatory tracking: with preview the target loop's φ_m lies far "
                "above them; the disturbance loop is compensatory and should follow them",
     "App. 7.2 (target φ_m 'about 5 times larger than estimated')"),
)


def mcruer_file() -> Path:
    """The shipped constants of the adjustment rules, with their source and verification
    status (``data/reference/crossover/mcruer_jex1967.toml``)."""
    from hoid.resources import reference_dir

    return reference_dir() / "crossover" / "mcruer_jex1967.toml"


#: A drop of the amplitude by this factor (≈ −10 dB) between neighbouring sines marks ω_i.
DROP_FACTOR = 3.0


@lru_cache(maxsize=None)
def mcruer_constants(path: str | None = None) -> dict[str, Any]:
    """The adjustment-rule constants file: ``constants[kind]`` (only sourced ones),
    ``verified``, ``source``, ``searched``.

    Raises
    ------
    DataError
        A plant kind's constants lack one of :data:`CONSTANT_KEYS` or one of
        :data:`SOURCE_KEYS` (a number is never accepted without its source, table and
        page), or the file lacks ``verified``/``source``.
    """
    p = Path(path) if path else mcruer_file()
    d, _ = read_toml(p, what="McRuer constants file")
    for kind, c in d.get("constants", {}).items():
        missing = [k for k in CONSTANT_KEYS if k not in c]
        if missing:
            raise DataError(f"{p}: constants.{kind} lacks {', '.join(missing)}")
        unsourced = [k for k in SOURCE_KEYS if not str(c.get(k, "")).strip()]
        if unsourced:
            raise DataError(f"{p}: constants.{kind} has numbers without {', '.join(unsourced)}; "
                            "a constant needs its primary source, table and page")
    if not isinstance(d.get("verified"), bool) or not d.get("source"):
        raise DataError(f"{p}: needs 'verified' (true/false) and 'source'")
    d.setdefault("constants", {})
    return d


def forcing_spectrum(omega, amplitude, *, scaling: str = "plant_input", plant=None) -> np.ndarray:
    """Amplitudes of a forcing function's own spectrum, inch.

    Parameters
    ----------
    omega : array (n,)
        Frequencies, rad/s.
    amplitude : array (n,)
        Amplitudes of the signal as it was injected (run metadata / |F| coefficients).
    scaling : {"plant_input", "output_equivalent"}
        How the experiment defined the disturbance; with ``"output_equivalent"`` the
        injected amplitudes are multiplied by ``|H_ce(jω)|`` (needs ``plant``).
    plant : ControlledElement, optional
    """
    a = np.abs(np.asarray(amplitude, dtype=float))
    if scaling == "plant_input":
        return a
    check_option("disturbance scaling", scaling, ("plant_input", "output_equivalent"))
    if plant is None:
        raise ParameterError("an output-equivalent disturbance needs the plant to undo its shaping")
    return a * np.abs(plant.freqresp(np.asarray(omega, dtype=float)))


def forcing_bandwidth(omega, amplitude) -> float:
    """Bandwidth ``ω_i`` of a multisine from its own spectrum, rad/s.

    ``ω_i`` is the frequency just below the first drop of the amplitude by a factor of
    :data:`DROP_FACTOR` or more between neighbouring sines (the −20 dB designs of
    Paper II Sec. IV-B1, Prelim. Table 7.1: 1.52 rad/s for the bentinck2020 target,
    1.41 rad/s for the vanderel2016 target).  A spectrum without such a drop (flat, or a
    smooth 1/f profile) carries power up to its highest sine, which is then ω_i.

    Pass the signal's own spectrum (:func:`forcing_spectrum`), not an input shaped by
    the inverse plant.
    """
    omega = np.asarray(omega, float).reshape(-1)
    amplitude = np.abs(np.asarray(amplitude, float)).reshape(-1)
    if omega.size == 0 or omega.shape != amplitude.shape:
        raise DataError(f"forcing bandwidth: {omega.size} frequencies, {amplitude.size} amplitudes")
    order = np.argsort(omega)
    omega, amplitude = omega[order], amplitude[order]
    drops = np.flatnonzero(amplitude[:-1] >= DROP_FACTOR * amplitude[1:])
    return float(omega[drops[0]] if drops.size else omega[-1])


def mcruer_prediction(plant_kind: str, omega_i: float, *,
                      constants: Mapping[str, Mapping[str, float]] | None = None) -> dict[str, Any]:
    """Crossover frequency and phase margin by McRuer's rules (App. Eqs. 7.1–7.3).

    ``ω_c = ω_c0 + 0.18 ω_i``, ``τ_e = τ_0 − Δτ ω_i``, ``φ_m = 90° − τ_e ω_c`` (deg), with
    the constants of ``plant_kind`` from the shipped file (only constants with a named
    source, table and page are there) or from ``constants``.

    Returns
    -------
    dict
        ``omega_c`` (rad/s), ``tau_e`` (s), ``phase_margin`` (deg): NaN when no sourced
        constants exist for ``plant_kind`` or the rules give τ_e ≤ 0; ``sourced`` (the
        shipped file's constants were used), ``verified`` (the same, and the file is
        marked verified; caller constants are never), ``source`` (reference, table and
        page of the constants, "" without), ``note`` (why a value is NaN).
    """
    d = mcruer_constants()
    table = constants if constants is not None else d["constants"]
    nan = float("nan")
    out: dict[str, Any] = {"omega_c": nan, "tau_e": nan, "phase_margin": nan, "verified": False,
                           "sourced": False, "source": "", "note": ""}
    if plant_kind not in table:
        out["note"] = (f"no sourced constants for plant kind {plant_kind!r}: the rules are shown "
                       "qualitatively (App. 7.2)")
        return out
    c = table[plant_kind]
    sourced = constants is None
    wc = float(c["omega_c0"]) + 0.18 * float(omega_i)
    tau_e = float(c["tau_0"]) - float(c["delta_tau"]) * float(omega_i)
    out.update(omega_c=wc, tau_e=tau_e, phase_margin=float(np.degrees(np.pi / 2 - tau_e * wc)),
               sourced=sourced, verified=sourced and bool(d["verified"]),
               source=(", ".join(str(c[k]) for k in SOURCE_KEYS) if sourced else ""))
    if not tau_e > 0:
        out.update(omega_c=nan, phase_margin=nan,
                   note=f"rules give tau_e = {tau_e:.2f} s <= 0 at omega_i = {omega_i:.3g} rad/s "
                        "(outside the range they were fitted on)")
    return out


def mcruer_checks(summary) -> list[dict[str, Any]]:
    """The measured crossovers against the directions of :data:`MCRUER_RULES`.

    ``summary``: one row per condition with ``plant_kind`` and the measured
    ``meas_{t,d}_omega_c`` (rad/s), ``meas_{t,d}_phase_margin`` (deg).  For each loop
    (target, disturbance) with both an SI and a DI condition, the rule "plant" is
    checked on the means over the conditions of each plant.  Returns rows
    ``{"rule", "loop", "expected", "measured", "holds"}`` (``holds`` None when a value
    is missing).
    """
    rows: list[dict[str, Any]] = []
    if summary is None or len(summary) == 0 or "plant_kind" not in summary:
        return rows
    for loop, name in (("t", "target"), ("d", "disturbance")):
        for q, sym, unit in (("omega_c", "ω_c", "rad/s"), ("phase_margin", "φ_m", "deg")):
            col = f"meas_{loop}_{q}"
            if col not in summary:
                continue
            v = {k: np.asarray(summary.loc[summary["plant_kind"] == k, col], dtype=float) for k in ("SI", "DI")}
            v = {k: x[np.isfinite(x)] for k, x in v.items()}
            if not all(x.size for x in v.values()):
                continue
            si, di = float(np.mean(v["SI"])), float(np.mean(v["DI"]))
            rows.append({"rule": "plant", "loop": name, "expected": f"{sym}(SI) > {sym}(DI)",
                         "measured": f"{si:.3g} vs {di:.3g} {unit}", "holds": bool(si > di)})
    return rows
