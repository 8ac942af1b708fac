"""Search bounds of the identification methods, following the task shown.

The bounds are Paper II Table III (``data/reference/paper2_table3.toml``, carried by the
model's :class:`~hoid.models.operator.ParameterSpec`) with one physical restriction of
the task: the far-viewpoint look-ahead τ_f cannot exceed the preview time shown, since
a point farther ahead than the visible preview gives no visual input (Paper II's 2 s
preview equals the table's τ_f upper limit, so Paper II is unchanged).  A pursuit display
has no preview, and its model has no τ_f (``model_for_plant`` picks the pursuit model for
``preview_time == 0``).
"""

from __future__ import annotations

from typing import Mapping

from hoid.models.operator import ParameterSpec

__all__ = ["task_spec", "BOUNDS_SOURCE", "MAX_POOL_DENSITY"]

#: largest SSID candidate-pool density d_CP (Paper I Eq. 20) the suite accepts: 12 is
#: the Paper II Table III pool, whose DI search already takes minutes; 50 leaves room
#: for finer studies, while a larger value describes a pool no search ends on
MAX_POOL_DENSITY = 50

BOUNDS_SOURCE = ("Paper II Table III; tau_f upper limit capped at the preview time shown "
                 "(hoid.identify.bounds)")


def task_spec(spec: ParameterSpec, preview_time: float | None,
              overrides: Mapping[str, tuple[float, float]] | None = None) -> ParameterSpec:
    """``spec`` with τ_f capped at ``preview_time`` (s), then ``overrides`` applied.

    When the preview is shorter than the table's lower τ_f limit (0.3 s), τ_f ranges
    over [0, preview_time].
    """
    out = spec
    if "tau_f" in spec.names and preview_time is not None and preview_time > 0:
        i = spec.names.index("tau_f")
        lo, hi = spec.lower[i], spec.upper[i]
        if preview_time < hi:
            new_lo = lo if lo < preview_time else 0.0
            out = out.with_bounds({"tau_f": (new_lo, float(preview_time))})
    if overrides:
        out = out.with_bounds(overrides)
    return out
