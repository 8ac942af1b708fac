"""Least-squares cost functions of the identification methods (Paper II Eqs. 1–8).

Every cost is a weighted sum over *rows*; each row is one frequency ``omega_k`` with one
complex datum ``y_k`` and one residual kind:

===========  ======================================================  ===============
kind         residual ``eps_k(theta)``                              used by
===========  ======================================================  ===============
``U``        ``H_oe·(H_op·F_t − X) − U`` (``U_mod = H_ot F_t − H_ox X``, Eq. 8)  U1_*, U2_*
``CLt``      ``H_ce H_op H_oe/(1 + H_ce H_oe) − X/F_t`` (Eq. 2)     CLDF_t, CLDF_td, SSID errors
``CLd``      ``H_ce/(1 + H_ce H_oe) − X/F_d`` (Eq. 4)               CLDF_td
``OLt``      ``H_op H_oe − H_ot^DF`` (Eq. 6)                        OLDF
``OLx``      ``H_oe − H_ox^DF`` (Eq. 7)                             OLDF
===========  ======================================================  ===============

The cost is ``J(theta) = Σ_k W_k |eps_k|² / Σ_k W_k |y_k|²``.  The constant denominator
(the weighted data energy) does not move the minimum of Eq. 1; it makes the cost
dimensionless, so one absolute simplex tolerance suits every method and data unit, and
``1 − J`` is a VAF-like fit quality for the U methods.

``U`` rows that carry a noise model (``s_uu``, ``s_xx``, ``c_xu``: the variances and
covariance of the run-averaged U and X, :func:`hoid.frequency.umethod.u_terms`) are the
sample-maximum-likelihood form of Eq. 8: each residual is divided by its own standard
deviation at θ, ``σ_k(θ)² = s_uu + |H_oe|² s_xx + 2 Re(H_oe c_xu)``.  Least squares on U
is biased whenever X carries remnant (X is a regressor of Eq. 8, and in the closed loop
its noise is the operator's own remnant fed back: ``E J`` gains ``s_uu |1 + H_oe H_ce|²``,
which pulls ``H_oe`` towards ``−1/H_ce``); the normalised residuals remove that term
from the minimum: the sample maximum-likelihood estimator of frequency-domain
identification with a non-parametric noise model from repeated periods (Schoukens,
Pintelon, Vandersteen & Guillaume, Automatica, 1997; Pintelon & Schoukens, *System
Identification: A Frequency Domain Approach*).  Their energy is ``Σ W |y|²/s_uu``.

:class:`RowCost` evaluates it with the operator model's own numpy code
(:class:`hoid.models.operator.PreviewModel` ``H_op``/``H_oe``) for a batch of parameter
vectors; the Nelder–Mead family adds a compiled backend on top
(:class:`hoid.nm.cost.Cost`), and SSID uses it for the curvature of its fits.  The rows
themselves are built by :mod:`hoid.identify.rows`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hoid.errors import DataError, ParameterError
from hoid.models.operator import PreviewModel

__all__ = ["KINDS", "CostRows", "RowCost"]

KINDS: tuple[str, ...] = ("U", "CLt", "CLd", "OLt", "OLx")


@dataclass(frozen=True)
class CostRows:
    """The data rows of one cost function.

    Attributes
    ----------
    kind : ndarray of int (K,)
        Index into :data:`KINDS` per row.
    omega : ndarray (K,)
        rad/s.
    y : ndarray complex (K,)
        Datum per row (U, X/F_t, X/F_d, H_ot^DF or H_ox^DF).
    a, b : ndarray complex (K,)
        Row coefficients: ``U`` rows F_t and −X; ``CL*`` rows H_ce(jω) and 0;
        ``OL*`` rows 0.
    weight : ndarray (K,)
        W_k ≥ 0.
    harmonic : ndarray of int (K,) or None
        Harmonic numbers when ``omega = harmonic·omega_base`` (enables the rotation
        recursion of the compiled kernel).
    omega_base : float
        rad/s; 0 when ``harmonic`` is None.
    s_uu, s_xx : ndarray (K,) or None
        ``U`` rows: variance of the run-averaged U and X (their units squared); a row
        with ``s_uu > 0`` is weighted by its residual's variance at θ (module
        docstring).  None: plain least squares.
    c_xu : ndarray complex (K,) or None
        Covariance ``E δX·conj(δU)`` of the run-averaged X and U; with ``s_uu``.
    """

    kind: np.ndarray
    omega: np.ndarray
    y: np.ndarray
    a: np.ndarray
    b: np.ndarray
    weight: np.ndarray
    harmonic: np.ndarray | None = None
    omega_base: float = 0.0
    s_uu: np.ndarray | None = None
    s_xx: np.ndarray | None = None
    c_xu: np.ndarray | None = None

    def __post_init__(self) -> None:
        K = np.asarray(self.omega).shape
        for name in ("kind", "y", "a", "b", "weight"):
            if np.asarray(getattr(self, name)).shape != K:
                raise DataError(f"cost rows: {name} has shape {np.shape(getattr(self, name))}, "
                                f"omega has {K}; they must match")
        if not K[0]:
            raise DataError("cost rows: no frequencies to fit")
        for name in ("omega", "y", "a", "b", "weight"):
            v = np.asarray(getattr(self, name))
            if not np.all(np.isfinite(v)):
                i = int(np.flatnonzero(~np.isfinite(v))[0])
                raise DataError(f"cost data {name}[{i}] = {v[i].item()!r} at omega={self.omega[i]:g} rad/s "
                                "is not finite (NaN or inf); remove or repair that frequency")
        if np.any(np.asarray(self.omega) <= 0):
            raise DataError("cost rows: omega must be > 0 rad/s")
        w = np.asarray(self.weight)
        if np.any(w < 0) or not np.any(w > 0):
            raise DataError("weights must be >= 0 with at least one > 0")
        noise = (self.s_uu, self.s_xx, self.c_xu)
        if any(v is not None for v in noise):
            if any(v is None for v in noise):
                raise DataError("cost rows: s_uu, s_xx and c_xu come together")
            for name in ("s_uu", "s_xx", "c_xu"):
                v = np.asarray(getattr(self, name))
                if v.shape != K or not np.all(np.isfinite(v)):
                    raise DataError(f"cost rows: {name} must be finite with one value per row")
            if np.any(np.asarray(self.s_uu) < 0) or np.any(np.asarray(self.s_xx) < 0):
                raise DataError("cost rows: s_uu and s_xx are variances (>= 0)")
            if np.any((np.asarray(self.s_uu) > 0) & (np.asarray(self.kind) != KINDS.index("U"))):
                raise DataError("cost rows: a noise model (s_uu > 0) applies to U rows only")

    @property
    def noise(self) -> np.ndarray:
        """``(K, 4)`` float: ``s_uu, s_xx, Re c_xu, Im c_xu`` per row (zeros: plain rows)."""
        K = np.asarray(self.omega).size
        if self.s_uu is None:
            return np.zeros((K, 4))
        c = np.asarray(self.c_xu, dtype=complex)
        return np.column_stack([np.asarray(self.s_uu, float), np.asarray(self.s_xx, float), c.real, c.imag])

    @property
    def energy(self) -> float:
        """Σ W |y|² (rows with a noise model: Σ W |y|²/s_uu), the normalisation of the cost."""
        e = self.weight * np.abs(self.y) ** 2
        if self.s_uu is not None:
            su = np.asarray(self.s_uu, float)
            e = np.where(su > 0, e / np.where(su > 0, su, 1.0), e)
        return float(np.sum(e))

    def sigma(self, H_oe: np.ndarray) -> np.ndarray | None:
        """Standard deviation of each row's residual at the model response ``H_oe``
        (..., K), 1 at plain rows; None without a noise model."""
        if self.s_uu is None:
            return None
        su = np.asarray(self.s_uu, float)
        var = su + np.abs(H_oe) ** 2 * np.asarray(self.s_xx, float) + 2.0 * np.real(H_oe * np.asarray(self.c_xu))
        return np.where(su > 0, np.sqrt(np.maximum(var, 0.0)), 1.0)


class RowCost:
    """Batched cost ``J(theta)`` of one method on one data set, numpy evaluation.

    Parameters
    ----------
    model : PreviewModel
        Operator model; ``theta`` is ordered as ``model.names``.
    rows : CostRows
        Data rows.
    """

    backend = "numpy"

    def __init__(self, model: PreviewModel, rows: CostRows) -> None:
        self.model, self.rows = model, rows
        self.n_par = len(model.names)
        en = rows.energy
        if not en > 0:
            raise DataError("cost data are all zero; nothing to fit")
        self._inv_energy = 1.0 / en
        kind = np.asarray(rows.kind)
        self._sets = [(k, np.flatnonzero(kind == k)) for k in range(len(KINDS)) if np.any(kind == k)]

    def _theta(self, theta: np.ndarray) -> np.ndarray:
        theta = np.ascontiguousarray(np.atleast_2d(theta), dtype=float)
        if theta.shape[-1] != self.n_par:
            raise ParameterError(f"theta has {theta.shape[-1]} parameters; the model has "
                                 f"{self.n_par} ({', '.join(self.model.names)})")
        return theta

    def __call__(self, theta: np.ndarray) -> np.ndarray:
        """Cost of each parameter vector; ``theta`` (B, n_par) -> (B,)."""
        e = self.residuals(self._theta(theta))
        return np.sum(self.rows.weight * (e.real ** 2 + e.imag ** 2), axis=-1) * self._inv_energy

    def residuals(self, theta: np.ndarray) -> np.ndarray:
        """Complex residuals ``eps_k`` (B, K) with the numpy backend (the model's own code)."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        r = self.rows
        Hoe = self.model.H_oe(r.omega, theta)
        Hop = self.model.H_op(r.omega, theta)
        Hop = np.broadcast_to(Hop, Hoe.shape)
        e = np.empty(Hoe.shape, dtype=complex)
        for k, ix in self._sets:
            oe, op, a, b, y = Hoe[:, ix], Hop[:, ix], r.a[ix], r.b[ix], r.y[ix]
            if KINDS[k] == "U":
                e[:, ix] = oe * (op * a + b) - y
            elif KINDS[k] == "CLt":
                e[:, ix] = a * op * oe / (1.0 + a * oe) - y
            elif KINDS[k] == "CLd":
                e[:, ix] = a / (1.0 + a * oe) - y
            elif KINDS[k] == "OLt":
                e[:, ix] = op * oe - y
            else:
                e[:, ix] = oe - y
        sd = r.sigma(Hoe)
        if sd is not None:
            with np.errstate(divide="ignore", invalid="ignore"):
                e = e / sd
        return e
