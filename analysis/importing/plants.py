"""Plants of imported recordings: a num/den equal to a standard kind is stored as it."""

from __future__ import annotations

import numpy as np

__all__ = ["canonical_plant"]


def canonical_plant(plant):
    """A num/den plant equal to ``K``, ``K/s`` or ``K/s²`` as that standard kind; else as is."""
    from hoid.models.plants import double_integrator, gain, single_integrator

    if plant.kind != "tf":
        return plant
    num = np.trim_zeros(np.asarray(plant.num, float), "f")
    den = np.trim_zeros(np.asarray(plant.den, float), "f")
    if num.size != 1 or den.size == 0 or num[0] == 0:
        return plant
    K = float(num[0] / den[0])
    tail = den[1:] / den[0]
    if np.any(tail != 0):
        return plant
    return {0: gain, 1: single_integrator, 2: double_integrator}.get(den.size - 1, lambda k: plant)(K)
