"""The operator and plant as one continuous LTI system, its exact first-order-hold
discretisation, the feedback delay on the internal grid, and the compiled loop kernel."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from hoid.errors import ParameterError
from hoid.models.loop import responses
from hoid.models.plants import ControlledElement
from hoid.models.statespace import foh, tf_to_ss
from hoid.simulate.frequency import _forcing_parts


# ---------------------------------------------------------------------------- LTI assembly
@dataclass
class _Block:
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    inputs: dict  # ("ext", i) or ("blk", j) -> coefficient


def _block(num, den, inputs) -> _Block:
    A, B, C, D = tf_to_ss(num, den)
    return _Block(np.asarray(A, float), np.asarray(B, float), np.asarray(C, float), np.asarray(D, float), inputs)


def _assemble(blocks: Sequence[_Block], n_ext: int, outputs: Sequence[int]):
    """Series/parallel interconnection (acyclic) of SISO blocks → one (A, B, C, D)."""
    n = sum(b.A.shape[0] for b in blocks)
    A = np.zeros((n, n))
    B = np.zeros((n, n_ext))
    Cy: list[np.ndarray] = []  # block output as row over states
    Dy: list[np.ndarray] = []  # ... and over external inputs
    off = 0
    for b in blocks:
        m = b.A.shape[0]
        cin = np.zeros(n)
        din = np.zeros(n_ext)
        for (kind, idx), coef in b.inputs.items():
            if kind == "ext":
                din[idx] += coef
            else:
                cin += coef * Cy[idx]
                din += coef * Dy[idx]
        sl = slice(off, off + m)
        if m:
            A[sl, sl] += b.A
            A[sl, :] += np.outer(b.B[:, 0], cin)
            B[sl, :] += np.outer(b.B[:, 0], din)
        cy = np.zeros(n)
        if m:
            cy[sl] = b.C[0]
        cy = cy + b.D[0, 0] * cin
        dy = b.D[0, 0] * din
        Cy.append(cy)
        Dy.append(dy)
        off += m
    C = np.array([Cy[i] for i in outputs])
    D = np.array([Dy[i] for i in outputs])
    return A, B, C, D


# external inputs of the loop system
_R_F, _R_N, _F_D, _N, _U = range(5)
_N_EXT = 5


def _operator_blocks(p: Mapping[str, float], e_inputs: dict) -> list[_Block]:
    """Operator blocks: prefilter on r_f, equalisation·NMS on e*, near viewpoint on r_n.

    Equalisation and NMS are one block so that a lead without lag stays proper.
    ``e_inputs`` wires the equalisation input e* = p − x − n.
    """
    w, z = p["omega_nms"], p["zeta_nms"]
    nms_den = np.array([1.0, 2 * z * w, w * w])
    P = _block([p["K_f"]], [p["T_lf"], 1.0] if p["T_lf"] > 0 else [1.0], {("ext", _R_F): 1.0})
    eq_num = p["K_e"] * np.array([p["T_Le"], 1.0]) * w * w
    eq_den = np.polymul([p["T_le"], 1.0] if p["T_le"] > 0 else [1.0], nms_den)
    EN = _block(eq_num, eq_den, e_inputs)
    return [P, EN, _near_block(p, nms_den)]


def _near_block(p, nms_den) -> _Block:
    w = p["omega_nms"]
    if p["K_n"] == 0.0:
        return _block([0.0], [1.0], {("ext", _R_N): 1.0})
    if p["T_ln"] <= 0:
        raise ParameterError("near-viewpoint lag T_ln must be > 0 when K_n != 0 (H_on is improper otherwise)")
    num = np.array([p["K_n"] * w * w, 0.0])
    den = np.polymul([p["T_ln"], 1.0], nms_den)
    return _block(num, den, {("ext", _R_N): 1.0})


def _loop_system(plant: ControlledElement, p: Mapping[str, float]):
    """Continuous LTI loop with inputs [r_f, r_n, f_d, n, u] and outputs [v, x]."""
    # block order: 0 P, 1 plant, 2 EN (input P − x − n), 3 NQ, 4 v = EN + NQ (static sum)
    P, EN, NQ = _operator_blocks(p, {("blk", 0): 1.0, ("blk", 1): -1.0, ("ext", _N): -1.0})
    Ap, Bp, Cp, Dp = plant.state_space()
    plant_blk = _Block(np.asarray(Ap, float), np.asarray(Bp, float), np.asarray(Cp, float),
                       np.asarray(Dp, float), {("ext", _U): 1.0, ("ext", _F_D): 1.0})
    sum_blk = _block([1.0], [1.0], {("blk", 2): 1.0, ("blk", 3): 1.0})
    return _assemble([P, plant_blk, EN, NQ, sum_blk], _N_EXT, outputs=[4, 1])


def _delayed_py(v, v_pre, i, frac):
    """Operator output at step ``i`` − ``frac`` (linear interpolation; history if < 0)."""
    a = v[i] if i >= 0 else v_pre[-i - 1]
    b = v[i - 1] if i - 1 >= 0 else v_pre[-i]
    return (1.0 - frac) * a + frac * b


def _kernel_matrix_py(Ad, B0, B1, C, D, W, d_int, frac, s0, v_pre):
    """The loop on the internal grid with whole-matrix products per step: the plain
    statement of the recursion, kept as the reference of :func:`_kernel` in the tests.

    ``W`` holds the external inputs per internal step; its column 4 (``_U``, the
    delayed operator output u(t) = v(t − τ_v)) is filled here.  ``v_pre[j]`` is the
    operator output ``j + 1`` steps before the start (the delay line's history), ``s0``
    the initial state.  Needs ``d_int >= 1`` so that u at the next step is known before
    the first-order-hold state update.
    """
    n_steps = W.shape[0]
    s = s0.copy()
    Y = np.zeros((n_steps, C.shape[0]))
    v = np.zeros(n_steps)
    if n_steps:
        W[0, 4] = _delayed_py(v, v_pre, -d_int, frac)
    for k in range(n_steps):
        y = C @ s + D @ W[k]
        Y[k] = y
        v[k] = y[0]
        if k + 1 < n_steps:
            W[k + 1, 4] = _delayed_py(v, v_pre, k + 1 - d_int, frac)
            s = Ad @ s + B0 @ W[k] + B1 @ W[k + 1]
    return Y


def _kernel_py(Ad, b0u, b1u, C, du, Wk, B0k, B1k, Dk, u, d_int, frac, s0, v_pre):
    """The loop on the internal grid (compiled with numba); same recursion as
    :func:`_kernel_matrix_py` with the known inputs' terms taken apart from u's.

    Parameters
    ----------
    Ad : (n, n) discrete state matrix.
    b0u, b1u : (n,) first-order-hold input columns of u at steps k and k + 1.
    C : (2, n) output rows [v, x].
    du : (2,) feedthrough of u into [v, x].
    Wk : (n_steps, m) the known (nonzero) inputs per step; ``B0k, B1k`` (n, m) and
        ``Dk`` (2, m) their first-order-hold columns and feedthrough.  Their terms
        ``Σ_j (B0k[:, j] w_k,j + B1k[:, j] w_k+1,j)`` and ``Σ_j Dk[:, j] w_k,j`` are
        formed per step, in the order of the columns (no (n_steps, n) arrays).
    u : (n_steps,) filled here with the delayed operator output u_k = v(t_k − τ_v).
    d_int, frac : the delay τ_v in internal steps, whole and fractional part.
    s0 : (n,) initial state; ``v_pre[j]`` is v ``j + 1`` steps before the start.

    Returns
    -------
    Y : (n_steps, 2) outputs [v, x].

    Explicit loops over the few states: no temporary arrays per step, about ten
    times faster than the matrix form.
    """
    n_steps = Wk.shape[0]
    m = Wk.shape[1]
    n = s0.shape[0]
    n_y = C.shape[0]
    s = s0.copy()
    s_new = np.empty(n)
    Y = np.zeros((n_steps, n_y))
    v = np.zeros(n_steps)
    if n_steps:
        u[0] = _delayed(v, v_pre, -d_int, frac)
    for k in range(n_steps):
        uk = u[k]
        for j in range(n_y):
            hy = 0.0
            for c in range(m):
                hy += Wk[k, c] * Dk[j, c]
            acc = hy + du[j] * uk
            for i in range(n):
                acc += C[j, i] * s[i]
            Y[k, j] = acc
        v[k] = Y[k, 0]
        if k + 1 < n_steps:
            un = _delayed(v, v_pre, k + 1 - d_int, frac)
            u[k + 1] = un
            for r in range(n):
                g = 0.0
                for c in range(m):
                    g += Wk[k, c] * B0k[r, c] + Wk[k + 1, c] * B1k[r, c]
                acc = g + b0u[r] * uk + b1u[r] * un
                for i in range(n):
                    acc += Ad[r, i] * s[i]
                s_new[r] = acc
            for r in range(n):
                s[r] = s_new[r]
    return Y


try:  # numba earns its place here: ~1e5 small state updates per run
    import numba

    _delayed = numba.njit(cache=True, inline="always")(_delayed_py)
    _kernel = numba.njit(cache=True)(_kernel_py)
except ImportError:  # pragma: no cover - numba is a dependency
    _delayed = _delayed_py
    _kernel = _kernel_py


def _delay_split(tau_v: float, h: float) -> tuple[int, float]:
    tau = tau_v / h
    d_int = int(np.floor(tau + 1e-9))
    frac = float(tau - d_int) if tau - d_int > 1e-9 else 0.0
    if d_int < 1:
        raise ParameterError(f"tau_v={tau_v} s must be at least one internal step ({h} s)")
    return d_int, frac


_DISCRETE_CACHE: dict[tuple, tuple] = {}
_DISCRETE_CACHE_SIZE = 64


def _discrete_loop(plant, p: Mapping[str, float], h: float):
    """``(A, B, C, D)`` of :func:`_loop_system` and its first-order-hold discretisation at
    step ``h``: the same for every run of one loop (a study's realisations differ only in
    their remnant), so kept per (plant, parameters, h)."""
    key = (plant, tuple(sorted((k, float(v)) for k, v in p.items())), float(h))
    hit = _DISCRETE_CACHE.get(key)
    if hit is None:
        A, B, C, D = _loop_system(plant, p)
        hit = (A, B, C, D, foh(A, B, C, D, h))
        if len(_DISCRETE_CACHE) >= _DISCRETE_CACHE_SIZE:
            _DISCRETE_CACHE.pop(next(iter(_DISCRETE_CACHE)))
        _DISCRETE_CACHE[key] = hit
    return hit


def _run_loop(plant, p, h, r_f, r_n, f_d, n, steady=None):
    """Run the loop; ``steady`` = (omega, W_k (n_omega, 5) complex, t_start) starts it in
    the periodic steady state of inputs ``Re Σ W_k e^{jω(t − t_start)}``.

    ``r_f, r_n, f_d, n`` are the known inputs per internal step (None for an input that
    is zero throughout); returns u and x per internal step.
    """
    A, B, C, D, dss = _discrete_loop(plant, p, h)
    d_int, frac = _delay_split(p["tau_v"], h)
    inputs = {_R_F: r_f, _R_N: r_n, _F_D: f_d, _N: n}
    n_steps = len(next(x for x in inputs.values() if x is not None))
    s0 = np.zeros(A.shape[0])
    v_pre = np.zeros(d_int + 2)
    if steady is not None:
        omega, Wk, t_start = steady
        ph = np.exp(-1j * omega * t_start)
        eye = np.eye(A.shape[0])
        for wk, Wrow, pk in zip(omega, Wk, ph):
            s0 += np.real(np.linalg.solve(1j * wk * eye - A, B @ Wrow) * pk)
        # v(t) = u(t + tau_v): history at t = −(j+1)h
        tj = -(np.arange(d_int + 2) + 1.0) * h + p["tau_v"]
        v_pre = np.real(np.exp(1j * np.outer(tj, omega)) @ (Wk[:, _U] * ph))
    c = np.ascontiguousarray
    B0, B1, Dd = np.asarray(dss.B), np.asarray(dss.B1), np.asarray(dss.D)
    # the known (nonzero) inputs and their columns; u is the loop's own
    cols = [col for col, w in inputs.items() if w is not None and np.any(w)]
    Wk = np.empty((n_steps, len(cols)))
    for j, col in enumerate(cols):
        Wk[:, j] = inputs[col]
    u = np.zeros(n_steps)
    Y = _kernel(c(dss.A), c(B0[:, _U]), c(B1[:, _U]), c(dss.C), c(Dd[:, _U]), Wk, c(B0[:, cols]),
                c(B1[:, cols]), c(Dd[:, cols]), u, d_int, frac, s0, c(v_pre))
    return u, Y[:, 1].copy()


def _steady_inputs(plant, model, theta, p, forcing_t, forcing_d):
    """Input phasors of the noiseless loop at all forcing frequencies (for _run_loop)."""
    omegas, rows = [], []
    for forcing, which in ((forcing_t, "t"), (forcing_d, "d")):
        if forcing is None:
            continue
        k, A, ph, T = _forcing_parts(forcing)
        w = 2 * np.pi * k / T
        F = A * np.exp(1j * (ph - np.pi / 2))
        r = responses(plant, model, theta, w)
        Wk = np.zeros((len(w), _N_EXT), complex)
        if which == "t":
            Wk[:, _R_F] = F * np.exp(1j * w * p["tau_f"])
            Wk[:, _R_N] = F * np.exp(1j * w * p["tau_n"]) if p["K_n"] != 0.0 else 0.0
            Wk[:, _U] = r.H_u_t * F
        else:
            Wk[:, _F_D] = F
            Wk[:, _U] = r.H_u_d * F
        omegas.append(w)
        rows.append(Wk)
    return np.concatenate(omegas), np.concatenate(rows)
