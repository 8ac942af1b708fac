"""Measured coverage of each method's 95 % intervals, and the default estimator it implies.

The numbers are those of docs/identification.md, "Interval coverage" (made with
``scripts/interval_coverage.py``: paper2 cells of the bentinck2020 protocol, NR 0.25,
0.5 and 0.75, parameters not at a bound), counted per plant: a method's bias depends on
the loop, so an estimator that covers on one plant can fall short on the other (CLDF_t's
curvature errors: 96.8 % with DI, 83.3 % with SI), and the pooled number would hide it.
A fit is judged by its own plant's row (``plant``: ``"SI"`` or ``"DI"``, the kind of the
data's controlled element); other plants, which were not measured, by the two pooled.

The Gauss–Newton, jackknife and combined errors come with every fit (the curvature is
free, the fold fits are run for the held-out validation anyway); the bootstrap costs
:data:`hoid.identify.bootstrap.REPLICATES` more refits.  :func:`default_estimator` picks
per method and plant:

1. among the free estimators whose measured coverage lies in the target 90–98 %, the
   one closest to the nominal 95 %;
2. else the least conservative of the free ones above 98 % (wider than needed, still
   honest, and free);
3. else the bootstrap, when its coverage lies in the target;
4. else the free one with the highest coverage, and :func:`calibrated` is False: the
   verdict then calls every such fit ``doubtful`` with ``uncalibrated_interval`` (its
   intervals are narrower than they look, so its parameters are not shown as sure; no
   estimator, the bootstrap included, reached the target there, so the extra refits
   would not make its fits usable).

The choice is made on the measured proportions; each carries a binomial uncertainty of
about ± 2 points (docs/identification.md gives the Clopper–Pearson intervals), so an
estimator just outside the target may cover as well as one just inside.

OLDF is measured in each of its readings of the multi-loop FC describing functions
(:func:`variant`: linear or polar interpolation, normalised or raw coefficients): its
error is that interpolation, so each reading covers differently, and a fit is judged by
its own reading's coverage.  The U methods are measured in both their weightings
(``"<method>+sml"``: each residual divided by its run-to-run standard deviation, which
removes the bias of the remnant in X; in that form every U method reaches the target
on both plants).

Methods that were not measured (SSID: its candidate-pool search makes the Monte-Carlo
run too long for the table) default to the jackknife, and :func:`calibrated` is None.
"""

from __future__ import annotations

from typing import Any, Mapping

__all__ = ["MEASURED", "TARGET", "FREE", "PLANTS", "variant", "coverage", "default_estimator",
           "calibrated"]

#: Target coverage of a nominal 95 % interval.
TARGET = (0.90, 0.98)
#: The estimators every fit has without extra refits.
FREE = ("gauss-newton", "jackknife", "combined")
#: The plants the coverage was measured on.
PLANTS = ("SI", "DI")

#: method (or OLDF reading, :func:`variant`) -> plant -> estimator ->
#: (intervals covering the truth, intervals counted)
MEASURED: Mapping[str, Mapping[str, Mapping[str, tuple[int, int]]]] = {
    "CLDF_t": {
        "SI": {"gauss-newton": (577, 693), "jackknife": (625, 693), "combined": (684, 693), "bootstrap": (618, 693)},
        "DI": {"gauss-newton": (877, 906), "jackknife": (774, 906), "combined": (905, 906), "bootstrap": (891, 906)},
    },
    "CLDF_td": {
        "SI": {"gauss-newton": (698, 750), "jackknife": (714, 750), "combined": (749, 750), "bootstrap": (700, 750)},
        "DI": {"gauss-newton": (514, 523), "jackknife": (467, 523), "combined": (523, 523), "bootstrap": (516, 523)},
    },
    "OLDF": {
        "SI": {"gauss-newton": (391, 647), "jackknife": (448, 647), "combined": (571, 647), "bootstrap": (518, 647)},
        "DI": {"gauss-newton": (469, 728), "jackknife": (210, 728), "combined": (581, 728), "bootstrap": (264, 728)},
    },
    "U1_t": {
        "SI": {"gauss-newton": (619, 719), "jackknife": (533, 719), "combined": (699, 719), "bootstrap": (525, 719)},
        "DI": {"gauss-newton": (518, 801), "jackknife": (448, 801), "combined": (690, 801), "bootstrap": (626, 801)},
    },
    "U2_td": {
        "SI": {"gauss-newton": (764, 807), "jackknife": (760, 807), "combined": (804, 807), "bootstrap": (767, 807)},
        "DI": {"gauss-newton": (779, 957), "jackknife": (859, 957), "combined": (940, 957), "bootstrap": (905, 957)},
    },
    "U1_n": {
        "SI": {"gauss-newton": (441, 735), "jackknife": (409, 735), "combined": (708, 735), "bootstrap": (448, 735)},
        "DI": {"gauss-newton": (144, 794), "jackknife": (155, 794), "combined": (263, 794), "bootstrap": (629, 794)},
    },
    "U2_n": {
        "SI": {"gauss-newton": (348, 699), "jackknife": (407, 699), "combined": (619, 699), "bootstrap": (459, 699)},
        "DI": {"gauss-newton": (448, 954), "jackknife": (795, 954), "combined": (885, 954), "bootstrap": (859, 954)},
    },
    "OLDF+polar": {
        "SI": {"gauss-newton": (432, 587), "jackknife": (432, 587), "combined": (566, 587)},
        "DI": {"gauss-newton": (495, 886), "jackknife": (372, 886), "combined": (576, 886)},
    },
    "OLDF+raw": {
        "SI": {"gauss-newton": (447, 625), "jackknife": (475, 625), "combined": (587, 625)},
        "DI": {"gauss-newton": (507, 756), "jackknife": (138, 756), "combined": (609, 756)},
    },
    "OLDF+polar+raw": {
        "SI": {"gauss-newton": (416, 551), "jackknife": (390, 551), "combined": (534, 551)},
        "DI": {"gauss-newton": (694, 917), "jackknife": (499, 917), "combined": (862, 917)},
    },
    "U1_t+sml": {
        "SI": {"gauss-newton": (656, 726), "jackknife": (674, 726), "combined": (722, 726)},
        "DI": {"gauss-newton": (854, 936), "jackknife": (856, 936), "combined": (933, 936)},
    },
    "U2_td+sml": {
        "SI": {"gauss-newton": (762, 820), "jackknife": (791, 820), "combined": (817, 820)},
        "DI": {"gauss-newton": (875, 960), "jackknife": (919, 960), "combined": (954, 960)},
    },
    "U1_n+sml": {
        "SI": {"gauss-newton": (364, 711), "jackknife": (674, 711), "combined": (695, 711)},
        "DI": {"gauss-newton": (361, 870), "jackknife": (827, 870), "combined": (836, 870)},
    },
    "U2_n+sml": {
        "SI": {"gauss-newton": (731, 818), "jackknife": (784, 818), "combined": (815, 818)},
        "DI": {"gauss-newton": (833, 959), "jackknife": (930, 959), "combined": (952, 959)},
    },
}


def variant(method: str, extra: Mapping[str, Any] | None = None) -> str:
    """The key of a fit in :data:`MEASURED`: the method's name, and for OLDF its reading
    of the multi-loop FC describing functions where it is not the default (``extra``:
    the fit's ``IdentificationResult.extra`` or options, with ``interpolation`` and
    ``normalise``), e.g. ``"OLDF+polar+raw"`` for polar interpolation of the raw
    coefficients.  Its intervals cover differently in each reading (the interpolation
    error is OLDF's bias), so each is measured on its own.  A U method fitted with
    ``weights="sml"`` (each residual divided by its run-to-run standard deviation) is
    ``"<method>+sml"``: that weighting removes the bias of X's remnant, so it is measured
    on its own too."""
    from hoid.identify.rows import U_METHODS

    if not extra:
        return method
    if method in U_METHODS:
        return method + "+sml" if extra.get("weights") == "sml" else method
    if method != "OLDF":
        return method
    key = method
    if extra.get("interpolation", "linear") == "polar":
        key += "+polar"
    if extra.get("normalise", True) is False:
        key += "+raw"
    return key


def _counts(method: str, estimator: str, plant: str | None) -> tuple[int, int] | None:
    by_plant = MEASURED.get(method, {})
    if plant in by_plant:
        return by_plant[plant].get(estimator)
    have = [p[estimator] for p in by_plant.values() if estimator in p]
    if not have:
        return None
    return sum(k for k, _ in have), sum(n for _, n in have)


def coverage(method: str, estimator: str, plant: str | None = None) -> float | None:
    """Measured coverage (fraction) of ``method``'s ``estimator`` intervals on ``plant``
    (``"SI"``/``"DI"``; None or another plant: both pooled), None if not measured
    (``method``: a name or a :func:`variant` key)."""
    k_n = _counts(method, estimator, plant)
    return None if not k_n or not k_n[1] else k_n[0] / k_n[1]


def default_estimator(method: str, plant: str | None = None) -> str:
    """The estimator reported by default for ``method`` on ``plant`` (module docstring)."""
    names = {e for p in MEASURED.get(method, {}).values() for e in p}
    table = {e: c for e in names if (c := coverage(method, e, plant)) is not None}
    if not table:
        return "jackknife"
    lo, hi = TARGET
    free = {e: c for e, c in table.items() if e in FREE}
    inside = [e for e, c in free.items() if lo <= c <= hi]
    if inside:
        return min(inside, key=lambda e: abs(free[e] - 0.95))
    above = [e for e, c in free.items() if c > hi]
    if above:
        return min(above, key=lambda e: free[e])
    if "bootstrap" in table and lo <= table["bootstrap"] <= hi:
        return "bootstrap"
    return max(free, key=lambda e: free[e])


def calibrated(method: str, estimator: str, plant: str | None = None) -> bool | None:
    """Whether ``method``'s ``estimator`` intervals on ``plant`` reach at least the
    target's lower end (None: not measured)."""
    c = coverage(method, estimator, plant)
    return None if c is None else c >= TARGET[0]
