"""Names, units, typical values and meaning of the human-operator model parameters: the
one table of them (:mod:`hoid.models.operator` adds the bounds of Paper II Table III)."""

from __future__ import annotations

from types import MappingProxyType
from typing import Mapping

__all__ = ["PARAMETER_NAMES", "PARAMETER_TEXT", "PARAMETER_UNITS"]

#: name, unit, typical value, description of every operator parameter, in the order of
#: the full model's vector.  Typical values: Paper II Table II (SI) except T_Le (DI) and
#: T_le (gain plant; a McRuer-style lag).
PARAMETER_TEXT: tuple[tuple[str, str, float, str], ...] = (
    ("K_e", "-", 1.25, "equalisation gain K_e*"),
    ("T_Le", "s", 1.27, "equalisation lead time constant T_L,e* (DI)"),
    ("T_le", "s", 0.5, "equalisation lag time constant T_l,e* (gain plant)"),
    ("tau_v", "s", 0.23, "feedback (visual) time delay"),
    ("omega_nms", "rad/s", 13.0, "neuromuscular natural frequency"),
    ("zeta_nms", "-", 0.13, "neuromuscular damping ratio"),
    ("K_f", "-", 1.0, "far-viewpoint (prefilter) gain"),
    ("tau_f", "s", 0.6, "far-viewpoint look-ahead time (negative delay)"),
    ("T_lf", "s", 0.15, "far-viewpoint lag time constant"),
    ("K_n", "-", 0.0, "near-viewpoint gain"),
    ("tau_n", "s", 0.0, "near-viewpoint look-ahead time"),
    ("T_ln", "s", 0.0, "near-viewpoint lag time constant"),
)
#: the parameter names, in vector order
PARAMETER_NAMES: tuple[str, ...] = tuple(n for n, _, _, _ in PARAMETER_TEXT)
#: unit of each parameter: "s", "rad/s", or "-" (dimensionless)
PARAMETER_UNITS: Mapping[str, str] = MappingProxyType({n: u for n, u, _, _ in PARAMETER_TEXT})
