"""Fitted operator models and measured DFs as python-control systems (``manctl[control]``).

Two representations, for two uses:

* :func:`open_loop_frd` / :func:`measured_frd` — ``control.FrequencyResponseData`` of
  the fitted loop evaluated exactly (time delay, preview lead and all) on a dense grid,
  or of the measured DFs at the forcing frequencies.  Use these for margins, Bode and
  Nyquist plots: python-control's ``margin`` of :func:`open_loop_frd` equals the suite's
  ω_c and φ_m of the fit (tested).
* :func:`operator_tf` — ``control.TransferFunction`` of the plant and the fitted operator
  (Paper I Fig. 2; Prelim. Eqs. 6.18–6.26) with every delay replaced by a Padé
  approximant of order ``pade_order`` (default 10): the feedback delay ``e^{−sτ_v}`` by
  ``control.pade(τ_v, N)``, the preview lead ``e^{+sτ_f}`` (a negative delay, which no
  causal system has) by the reciprocal of ``control.pade(τ_f, N)``, which puts N poles in
  the right half-plane: fine for frequency responses, meaningless for a time simulation.
  The Padé phase error grows as ``(ωτ)^(2N+1)``; at order 10 it is below 1e-6 rad for
  ``ωτ ≤ 3`` (τ_v = 0.23 s: up to 13 rad/s).  The responses are checked against the
  exact model on the way out, so a model whose structure this module does not know is
  refused rather than misrepresented.

Frequencies rad/s, delays s.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hoid.errors import DataError, ParameterError

__all__ = ["fitted_loops", "open_loop_frd", "measured_frd", "operator_tf", "PADE_ORDER"]

PADE_ORDER = 10


def _control():
    try:
        import control
    except ImportError:
        raise ParameterError("python-control is not installed: pip install 'manctl[control]'") from None
    return control


def _fit(cond, method: str):
    for f in cond.fits:
        if f.method == method:
            if f.status != "ok" or f.result is None:
                raise DataError(f"condition {cond.condition!r}: method {method} has no fit ({f.status}: "
                                f"{f.message})")
            return f
    raise DataError(f"condition {cond.condition!r}: no fit of method {method!r}; have "
                    f"{', '.join(f.method for f in cond.fits) or 'none'}")


def _model_theta(cond, fit):
    from hoid.models.operator import model_for_plant

    model = cond.operator
    if model is None:
        model = model_for_plant(cond.data.plant.kind, cond.data.preview_time)
    return model, model.vector({k: float(v) for k, v in fit.result.params.items()})


def fitted_loops(cond, fit, omega) -> dict[str, np.ndarray] | None:
    """The fitted ``H_ce, H_ox, H_ot`` and open loops ``H_ol_t = X/E``, ``H_ol_d = H_ox·H_ce``
    at ``omega`` (rad/s), exact; None when the fit has no result or no model."""
    from hoid.metrics import model_open_loops

    if fit.status != "ok" or fit.result is None:
        return None
    try:
        model, theta = _model_theta(cond, fit)
    except Exception:       # no operator model for this plant: nothing to evaluate
        return None
    w = np.asarray(omega, float)
    ce = cond.data.plant.freqresp(w)
    ox, ot = model.H_ox(w, theta), model.H_ot(w, theta)
    ol_t, ol_d = model_open_loops(ce, ot, ox)
    return {"H_ce": ce, "H_ox": ox, "H_ot": ot, "H_ol_t": ol_t, "H_ol_d": ol_d}


def open_loop_frd(cond, method: str, loop: str = "disturbance", omega=None):
    """The fitted open loop as ``control.FrequencyResponseData``, evaluated exactly.

    Parameters
    ----------
    cond : analysis.subject.ConditionResult
    method : str
        Identification method whose fit is exported.
    loop : {"target", "disturbance"}
        ``"target"``: ``X/E``; ``"disturbance"``: ``H_ox·H_ce`` (as the suite's ω_c, φ_m).
    omega : array, optional
        rad/s; default 4000 points from 0.01 to 100 rad/s.
    """
    control = _control()
    if loop not in ("target", "disturbance"):
        raise ParameterError(f"loop={loop!r}; allowed: target, disturbance")
    w = np.logspace(-2, 2, 4000) if omega is None else np.asarray(omega, float)
    H = fitted_loops(cond, _fit(cond, method), w)
    if H is None:
        raise DataError(f"condition {cond.condition!r}: the {method} fit has no operator model to evaluate")
    return control.FrequencyResponseData(H["H_ol_t" if loop == "target" else "H_ol_d"], w,
                                         name=f"{cond.condition}:{method}:H_ol_{loop[0]}")


def measured_frd(cond, name: str = "H_ol_d"):
    """A measured DF (``H_cl_t``, ``H_ol_d``, ``H_ox``, ...) as ``FrequencyResponseData``
    at its forcing frequencies (python-control interpolates between them; the suite's
    measured ω_c interpolates log|H| linearly in log ω, so their margins differ slightly)."""
    control = _control()
    r = cond.dfs.response(name)
    return control.FrequencyResponseData(r.H, r.omega, name=f"{cond.condition}:{name}")


def _plant_tf(plant, control):
    return control.tf(np.asarray(plant.num, float), np.asarray(plant.den, float))


def operator_tf(cond, method: str, *, pade_order: int = PADE_ORDER) -> dict[str, Any]:
    """Plant, fitted operator and open loops as ``control.TransferFunction`` (delays by Padé).

    Returns
    -------
    dict
        ``H_ce``, ``H_ox``, ``H_ot``, ``H_ol_d = H_ox·H_ce``, ``H_ol_t = X/E``, and
        ``pade_order``.

    Raises
    ------
    ParameterError
        A model other than :class:`hoid.models.operator.PreviewModel`, or responses that
        differ from the exact model by more than the Padé error bound.
    """
    from hoid.models.operator import PreviewModel

    control = _control()
    if isinstance(pade_order, bool) or not isinstance(pade_order, int) or not 1 <= pade_order <= 20:
        raise ParameterError(f"pade_order={pade_order!r}; allowed: an integer 1..20")
    fit = _fit(cond, method)
    model, theta = _model_theta(cond, fit)
    if not isinstance(model, PreviewModel):
        raise ParameterError(f"{type(model).__name__}: only the preview model has a transfer-function "
                             "export; use open_loop_frd")
    p = model.mapping(theta)
    s = control.tf("s")
    if model.equalisation == "SI":
        eq = control.tf([p["K_e"]], [1.0])
    elif model.equalisation == "DI":
        eq = control.tf([p["K_e"] * p["T_Le"], p["K_e"]], [1.0])
    else:
        eq = control.tf([p["K_e"]], [p["T_le"], 1.0])
    wn, z = p["omega_nms"], p["zeta_nms"]
    nms = control.tf([wn * wn], [1.0, 2 * z * wn, wn * wn])
    delay = control.tf(*control.pade(p["tau_v"], pade_order))
    ox = eq * nms * delay
    if model.display == "compensatory":
        op = control.tf([1.0], [1.0])
    elif model.display == "pursuit":
        op = control.tf([p["K_f"]], [1.0])
    else:
        num, den = control.pade(p["tau_f"], pade_order)
        op = control.tf([p["K_f"]], [p["T_lf"], 1.0]) * control.tf(den, num)   # e^{+sτ_f} ≈ 1/pade
    ot = op * ox
    ce = _plant_tf(cond.data.plant, control)
    ol_d = ox * ce
    ol_t = control.minreal(ce * ot / (1 + ce * ox - ce * ot), verbose=False)
    # check against the exact model where the Padé approximants are accurate
    tau = max(p["tau_v"], p.get("tau_f", 0.0) if model.display == "preview" else 0.0)
    w = np.logspace(-2, np.log10(max(1e-2, 1.0 / max(tau, 1e-9))), 200)
    exact = fitted_loops(cond, fit, w)
    for name, sys_ in (("H_ox", ox), ("H_ot", ot), ("H_ol_d", ol_d)):
        got = np.asarray(sys_(1j * w)).reshape(-1)
        err = np.max(np.abs(got - exact[name]) / np.maximum(np.abs(exact[name]), 1e-12))
        if err > 1e-6:
            raise ParameterError(f"{name}: the transfer function differs from the fitted model by "
                                 f"{err:.2g} (relative) below ω = 1/τ; refusing to export it")
    del s
    return {"H_ce": ce, "H_ox": ox, "H_ot": ot, "H_ol_d": ol_d, "H_ol_t": ol_t, "pade_order": pade_order}
