"""Measured coverage of each method's 95 % intervals, and the default estimator it implies.

The numbers are those of docs/identification.md, "Interval coverage" (made with
``scripts/interval_coverage.py``: paper2 cells of the bentinck2020 protocol, SI and DI,
NR 0.25, 0.5 and 0.75, parameters not at a bound).  The Gauss–Newton, jackknife and
combined errors come with every fit (the curvature is free, the fold fits are run for
the held-out validation anyway); the bootstrap costs :data:`hoid.identify.bootstrap.REPLICATES`
more refits.  :func:`default_estimator` picks per method:

1. among the free estimators whose measured coverage lies in the target 90–98 %, the
   one closest to the nominal 95 %;
2. else the bootstrap, when its coverage lies in the target;
3. else the least conservative of the free ones above 98 % (wider than needed, still
   honest);
4. else the free one with the highest coverage, and :func:`calibrated` is False: the
   verdict then calls every fit of that method ``doubtful`` with ``uncalibrated_interval``
   (its intervals are narrower than they look, so its parameters are not shown as sure;
   no estimator, the bootstrap included, reached the target for such a method, so
   the extra refits would not make its fits usable).

OLDF is measured in each of its readings of the multi-loop FC describing functions
(:func:`variant`: linear or polar interpolation, normalised or raw coefficients): its
error is that interpolation, so each reading covers differently, and a fit is judged by
its own reading's coverage.

Methods that were not measured (SSID: its candidate-pool search makes the Monte-Carlo
run too long for the table) default to the jackknife, and :func:`calibrated` is None.
"""

from __future__ import annotations

from typing import Any, Mapping

__all__ = ["MEASURED", "TARGET", "FREE", "variant", "coverage", "default_estimator", "calibrated"]

#: Target coverage of a nominal 95 % interval.
TARGET = (0.90, 0.98)
#: The estimators every fit has without extra refits.
FREE = ("gauss-newton", "jackknife", "combined")

#: method -> estimator -> (intervals covering the truth, intervals counted)
MEASURED: Mapping[str, Mapping[str, tuple[int, int]]] = {
    "CLDF_t": {"gauss-newton": (1454, 1599), "jackknife": (1399, 1599), "combined": (1589, 1599),
               "bootstrap": (1509, 1599)},
    "CLDF_td": {"gauss-newton": (1212, 1273), "jackknife": (1181, 1273), "combined": (1272, 1273),
                "bootstrap": (1216, 1273)},
    "OLDF": {"gauss-newton": (860, 1375), "jackknife": (658, 1375), "combined": (1152, 1375),
             "bootstrap": (782, 1375)},
    "U1_t": {"gauss-newton": (1137, 1520), "jackknife": (981, 1520), "combined": (1389, 1520),
             "bootstrap": (1151, 1520)},
    "U2_td": {"gauss-newton": (1543, 1764), "jackknife": (1619, 1764), "combined": (1744, 1764),
              "bootstrap": (1672, 1764)},
    "U1_n": {"gauss-newton": (585, 1529), "jackknife": (564, 1529), "combined": (971, 1529),
             "bootstrap": (1077, 1529)},
    "U2_n": {"gauss-newton": (796, 1653), "jackknife": (1202, 1653), "combined": (1504, 1653),
             "bootstrap": (1318, 1653)},
    # OLDF's other readings of the multi-loop FC method (:func:`variant`)
    "OLDF+polar": {"gauss-newton": (927, 1473), "jackknife": (804, 1473), "combined": (1142, 1473)},
    "OLDF+raw": {"gauss-newton": (954, 1381), "jackknife": (613, 1381), "combined": (1196, 1381)},
    "OLDF+polar+raw": {"gauss-newton": (1110, 1468), "jackknife": (889, 1468), "combined": (1396, 1468)},
}


def variant(method: str, extra: Mapping[str, Any] | None = None) -> str:
    """The key of a fit in :data:`MEASURED`: the method's name, and for OLDF its reading
    of the multi-loop FC describing functions where it is not the default (``extra``:
    the fit's ``IdentificationResult.extra`` or options, with ``interpolation`` and
    ``normalise``), e.g. ``"OLDF+polar+raw"`` for polar interpolation of the raw
    coefficients.  Its intervals cover differently in each reading (the interpolation
    error is OLDF's bias), so each is measured on its own."""
    if method != "OLDF" or not extra:
        return method
    key = method
    if extra.get("interpolation", "linear") == "polar":
        key += "+polar"
    if extra.get("normalise", True) is False:
        key += "+raw"
    return key


def coverage(method: str, estimator: str) -> float | None:
    """Measured coverage (fraction) of ``method``'s ``estimator`` intervals, None if not
    measured (``method``: a name or a :func:`variant` key)."""
    k_n = MEASURED.get(method, {}).get(estimator)
    return None if not k_n or not k_n[1] else k_n[0] / k_n[1]


def default_estimator(method: str) -> str:
    """The estimator reported by default for ``method`` (module docstring)."""
    table = {e: c for e in MEASURED.get(method, {}) if (c := coverage(method, e)) is not None}
    if not table:
        return "jackknife"
    lo, hi = TARGET
    free = {e: c for e, c in table.items() if e in FREE}
    inside = [e for e, c in free.items() if lo <= c <= hi]
    if inside:
        return min(inside, key=lambda e: abs(free[e] - 0.95))
    if "bootstrap" in table and lo <= table["bootstrap"] <= hi:
        return "bootstrap"
    above = [e for e, c in free.items() if c > hi]
    if above:
        return min(above, key=lambda e: free[e])
    return max(free, key=lambda e: free[e])


def calibrated(method: str, estimator: str) -> bool | None:
    """Whether ``method``'s ``estimator`` intervals reach at least the target's lower end
    (None: not measured)."""
    c = coverage(method, estimator)
    return None if c is None else c >= TARGET[0]
