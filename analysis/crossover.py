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
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from hoid.errors import DataError, ParameterError, check_option
from hoid.tomlfile import read_toml

__all__ = ["forcing_bandwidth", "forcing_spectrum", "mcruer_prediction", "mcruer_constants",
           "mcruer_file", "DROP_FACTOR"]


def mcruer_file() -> Path:
    """The shipped constants of the adjustment rules, with their source and verification
    status (``data/reference/crossover/mcruer_jex1967.toml``)."""
    from hoid.resources import reference_dir

    return reference_dir() / "crossover" / "mcruer_jex1967.toml"


#: A drop of the amplitude by this factor (≈ −10 dB) between neighbouring sines marks ω_i.
DROP_FACTOR = 3.0


@lru_cache(maxsize=None)
def mcruer_constants(path: str | None = None) -> dict[str, Any]:
    """The adjustment-rule constants file: ``constants[kind]``, ``verified``, ``source``."""
    p = Path(path) if path else mcruer_file()
    d, _ = read_toml(p, what="McRuer constants file")
    for kind, c in d.get("constants", {}).items():
        missing = [k for k in ("omega_c0", "tau_0", "delta_tau") if k not in c]
        if missing:
            raise DataError(f"{p}: constants.{kind} lacks {', '.join(missing)}")
    if not isinstance(d.get("verified"), bool) or not d.get("source"):
        raise DataError(f"{p}: needs 'verified' (true/false) and 'source'")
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

    ``ω_c = ω_c0 + 0.18 ω_i``, ``τ_e = τ_0 − Δτ ω_i``, ``φ_m = 90° − τ_e ω_c`` (deg).

    Returns
    -------
    dict
        ``omega_c`` (rad/s), ``tau_e`` (s), ``phase_margin`` (deg), ``verified`` (bool:
        whether the constants were checked against the primary source, see
        ``data/reference/crossover/mcruer_jex1967.toml``) and ``note`` (why a value is
        NaN: the rules give a negative effective delay for this ω_i, outside the
        regression they come from).

    Raises
    ------
    ParameterError
        No constants for ``plant_kind``.
    """
    d = mcruer_constants()
    table = constants if constants is not None else d["constants"]
    verified = constants is None and bool(d["verified"])  # caller constants: unknown provenance
    if plant_kind not in table:
        raise ParameterError(f"no McRuer constants for plant kind {plant_kind!r}; have {', '.join(table)}")
    c = table[plant_kind]
    wc = float(c["omega_c0"]) + 0.18 * float(omega_i)
    tau_e = float(c["tau_0"]) - float(c["delta_tau"]) * float(omega_i)
    out: dict[str, Any] = {"omega_c": wc, "tau_e": tau_e, "verified": verified, "note": "",
                           "phase_margin": float(np.degrees(np.pi / 2 - tau_e * wc))}
    if not tau_e > 0:
        out.update(omega_c=float("nan"), phase_margin=float("nan"),
                   note=f"rules give tau_e = {tau_e:.2f} s <= 0 at omega_i = {omega_i:.3g} rad/s "
                        "(outside the range they were fitted on)")
    return out
