"""The Nelder–Mead family's cost: the row cost of :mod:`hoid.identify.cost` with a
compiled backend.

Two backends evaluate the same formula for a batch of parameter vectors
(``theta`` of shape (B, n_par)):

* ``"numpy"`` — the operator model's own code (:class:`hoid.identify.cost.RowCost`).
* ``"compiled"`` — a fused numba kernel (:mod:`hoid.nm._kernels`) that walks the rows once
  per parameter vector without temporaries and replaces most complex exponentials by a
  rotation recursion on the harmonic grid.  It agrees with the numpy backend to ~1e-12
  relative (tested) and is what the fast optimiser uses.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from hoid.errors import check_option
from hoid.identify.cost import CostRows, RowCost
from hoid.models.operator import PreviewModel

__all__ = ["Cost"]

_EQ = {"gain": 0, "SI": 1, "DI": 2}
_DISP = {"preview": 0, "pursuit": 1, "compensatory": 2}
_SLOTS = ("K_e", "T_Le", "T_le", "tau_v", "omega_nms", "zeta_nms", "K_f", "tau_f", "T_lf")


class Cost(RowCost):
    """The row cost of :class:`hoid.identify.cost.RowCost` (same ``model`` and ``rows``)
    with a choice of ``backend``: ``"compiled"`` (default) or ``"numpy"`` (the same
    formula)."""

    def __init__(self, model: PreviewModel, rows: CostRows,
                 backend: Literal["compiled", "numpy"] = "compiled") -> None:
        check_option("backend", backend, ("compiled", "numpy"))
        super().__init__(model, rows)
        self.backend = backend
        self._slot = np.array([model.names.index(s) if s in model.names else -1 for s in _SLOTS],
                              dtype=np.int64)
        self._eq, self._disp = _EQ[model.equalisation], _DISP[model.display]
        if backend == "compiled":
            from hoid.nm import _kernels
            self._prep = _kernels.prepare(rows)
            self._kern = _kernels

    def __call__(self, theta: np.ndarray) -> np.ndarray:
        """Cost of each parameter vector; ``theta`` (B, n_par) -> (B,)."""
        if self.backend != "compiled":
            return super().__call__(theta)
        return self._kern.cost(self._theta(theta), self._slot, self._eq, self._disp, self._prep) * self._inv_energy

    def nm_runner(self, lower: np.ndarray, upper: np.ndarray, threads: int = 1):
        """A compiled per-start Nelder–Mead on this cost (compiled backend only), else None.

        Returns ``run(sims, xatol, fatol, maxiter) -> (x, f, nit, converged, nfev)`` with
        the contract of :func:`hoid.nm.optimizer.nelder_mead_batch` (``z`` space, sine
        bounds map with ``lower``/``upper``).
        """
        if self.backend != "compiled":
            return None
        lo = np.ascontiguousarray(lower, dtype=float)
        half = 0.5 * (np.ascontiguousarray(upper, dtype=float) - lo)
        prep, k = self._prep, self._kern

        def run(sims, xatol, fatol, maxiter):
            return k.nm_rows(np.ascontiguousarray(sims, dtype=float), lo, half, self._inv_energy,
                             self._slot, self._eq, self._disp, *prep, float(xatol), float(fatol),
                             int(maxiter), threads=threads)
        return run
