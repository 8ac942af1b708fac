"""Closed- and open-loop responses of the tracking loop.

Loop (Paper II Sec. II; App. Eqs. 4.1–4.5)::

    x = H_ce·(u + f_d),   u = H_ot·f_t − H_ox·(x + n),   e = f_t − x

with the disturbance ``f_d`` at the plant input and the remnant ``n`` added to the
plant output that the operator perceives.  All functions take complex frequency
responses (broadcasting arrays) and return complex arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "closed_loop_target",
    "closed_loop_disturbance",
    "closed_loop_remnant",
    "control_target",
    "control_disturbance",
    "control_remnant",
    "open_loop_target",
    "open_loop_disturbance",
    "LoopResponse",
    "responses",
]


def closed_loop_target(H_ce, H_ot, H_ox):
    """``X/F_t = H_ce·H_ot/(1 + H_ce·H_ox)``."""
    return H_ce * H_ot / (1.0 + H_ce * H_ox)


def closed_loop_disturbance(H_ce, H_ox):
    """``X/F_d = H_ce/(1 + H_ce·H_ox)``."""
    return H_ce / (1.0 + H_ce * H_ox)


def closed_loop_remnant(H_ce, H_ox):
    """``X/N = −H_ce·H_ox/(1 + H_ce·H_ox)``."""
    return -H_ce * H_ox / (1.0 + H_ce * H_ox)


def control_target(H_ce, H_ot, H_ox):
    """``U/F_t = H_ot/(1 + H_ce·H_ox)`` (App. Eq. 4.1)."""
    return H_ot / (1.0 + H_ce * H_ox)


def control_disturbance(H_ce, H_ox):
    """``U/F_d = −H_ox·H_ce/(1 + H_ce·H_ox)``."""
    return -H_ox * H_ce / (1.0 + H_ce * H_ox)


def control_remnant(H_ce, H_ox):
    """``U/N = −H_ox/(1 + H_ce·H_ox)``."""
    return -H_ox / (1.0 + H_ce * H_ox)


def open_loop_target(H_ce, H_ot, H_ox):
    """Target open loop ``H_ol,t = X/E`` for target forcing only.

    From ``X = H_cl,t F_t`` and ``E = F_t − X``: ``X/E = H_cl,t/(1 − H_cl,t)``
    ``= H_ce H_ot/(1 + H_ce H_ox − H_ce H_ot)``.
    """
    return H_ce * H_ot / (1.0 + H_ce * H_ox - H_ce * H_ot)


def open_loop_disturbance(H_ce, H_ox):
    """Disturbance open loop ``H_ol,d = H_ox·H_ce`` (= ``−U/(U + F_d)`` at ω_d)."""
    return H_ox * H_ce


@dataclass(frozen=True)
class LoopResponse:
    """All loop responses of one model at ``omega`` (rad/s)."""

    omega: np.ndarray
    H_ce: np.ndarray
    H_ot: np.ndarray
    H_ox: np.ndarray

    @property
    def H_cl_t(self):
        return closed_loop_target(self.H_ce, self.H_ot, self.H_ox)

    @property
    def H_cl_d(self):
        return closed_loop_disturbance(self.H_ce, self.H_ox)

    @property
    def H_cl_n(self):
        return closed_loop_remnant(self.H_ce, self.H_ox)

    @property
    def H_u_t(self):
        return control_target(self.H_ce, self.H_ot, self.H_ox)

    @property
    def H_u_d(self):
        return control_disturbance(self.H_ce, self.H_ox)

    @property
    def H_u_n(self):
        return control_remnant(self.H_ce, self.H_ox)

    @property
    def H_ol_t(self):
        return open_loop_target(self.H_ce, self.H_ot, self.H_ox)

    @property
    def H_ol_d(self):
        return open_loop_disturbance(self.H_ce, self.H_ox)


def responses(plant, model, theta, omega) -> LoopResponse:
    """Evaluate plant and operator at ``omega`` (rad/s) and bundle the loop responses.

    Parameters
    ----------
    plant : ControlledElement
    model : PreviewModel or VanDerElModel
    theta : parameter vector (..., n_par) or mapping
    omega : array of rad/s
    """
    omega = np.asarray(omega, dtype=float)
    return LoopResponse(omega, plant.freqresp(omega), model.H_ot(omega, theta), model.H_ox(omega, theta))
