"""Bounded multi-start Nelder–Mead: transform, reference vs fast engines, errors."""

import numpy as np
import pytest

from hoid.errors import ParameterError
from hoid.nm.cost import Cost
from hoid.identify.rows import build_rows
from hoid.nm.optimizer import BoxTransform, draw_starts, multistart_nm, nelder_mead_batch
from hoid.nm.scenarios import noiseless_data, reference_case


def rosen(x):
    x = np.atleast_2d(x)
    return np.sum(100.0 * (x[:, 1:] - x[:, :-1] ** 2) ** 2 + (1.0 - x[:, :-1]) ** 2, axis=1)


LO, HI = -2.0 * np.ones(3), 3.0 * np.ones(3)


def test_transform_stays_inside_bounds_and_inverts():
    tr = BoxTransform([0.1, 4.0], [2.0, 16.0], ["K_e", "omega_nms"])
    z = np.array([[-1e6, 1e6], [0.3, -7.0], [np.pi / 2, -np.pi / 2]])
    th = tr.to_theta(z)
    assert np.all(th >= tr.lower) and np.all(th <= tr.upper)
    # pi/2 maps exactly onto the upper bound, -pi/2 onto the lower one
    np.testing.assert_allclose(th[2], [2.0, 4.0], rtol=0, atol=1e-15)
    inner = np.array([[1.0, 10.0], [0.11, 15.9]])
    # round trip: arcsin∘sin is exact to a few ulp in [-pi/2, pi/2] (measured 4e-16)
    np.testing.assert_allclose(tr.to_theta(tr.to_z(inner)), inner, rtol=1e-14)


def test_batch_engine_replicates_scipy_start_by_start():
    ref = multistart_nm(rosen, LO, HI, starts=8, seed=3, implementation="reference", polish=False)
    fast = multistart_nm(rosen, LO, HI, starts=8, seed=3, implementation="fast", polish=False)
    # same decisions in the same order: identical iterations and (bitwise) equal results
    assert np.array_equal(ref.nit_starts, fast.nit_starts)
    assert np.array_equal(ref.f_starts, fast.f_starts)
    assert ref.nfev == fast.nfev
    assert fast.implementation == "fast/batch" and ref.implementation == "reference/scipy"


def test_rosenbrock_optimum_with_polish():
    r = multistart_nm(rosen, LO, HI, starts=6, seed=0)
    # the polish restarts NM with xatol 1e-9 in z (at most 2.5e-9 in x through the box
    # map); NM's distance to the minimiser is not bounded by the simplex size, so these
    # are regression tripwires, consistent with each other (f ~ |x - 1|^2 here):
    # measured |x - 1| <= 1.8e-9 and f = 1.1e-18
    np.testing.assert_allclose(r.x, 1.0, rtol=0, atol=1e-8)
    assert r.fun < 1e-16
    assert r.fun <= r.f_starts.min()


def test_optimum_on_a_bound():
    f = lambda x: np.sum((np.atleast_2d(x) - 5.0) ** 2, axis=1)  # noqa: E731
    r = multistart_nm(f, [0.0, 0.0], [2.0, 9.0], starts=4, seed=1)
    # x0 pinned at its upper bound 2, x1 free at 5: regression tripwire (measured 1.6e-8)
    np.testing.assert_allclose(r.x, [2.0, 5.0], rtol=0, atol=1e-7)


def test_same_seed_same_result_other_seed_other_starts():
    a = multistart_nm(rosen, LO, HI, starts=5, seed=11, polish=False)
    b = multistart_nm(rosen, LO, HI, starts=5, seed=11, polish=False)
    c = multistart_nm(rosen, LO, HI, starts=5, seed=12, polish=False)
    assert np.array_equal(a.x0, b.x0) and np.array_equal(a.x_starts, b.x_starts)
    assert not np.array_equal(a.x0, c.x0)
    tr = BoxTransform(LO, HI)
    assert np.array_equal(draw_starts(tr, 5, 11), a.x0)


def test_start_outside_bounds_is_refused():
    with pytest.raises(ParameterError, match=r"x\[1\]=5.0 lies outside its bounds \[-2, 3\]"):
        multistart_nm(rosen, LO, HI, x0=[0.0, 5.0, 0.0])
    with pytest.raises(ParameterError, match="need finite lower < upper"):
        multistart_nm(rosen, [0.0, 1.0], [1.0, 1.0])
    with pytest.raises(ParameterError, match="starts=0"):
        multistart_nm(rosen, LO, HI, starts=0)
    with pytest.raises(ParameterError, match="implementation='slow'"):
        multistart_nm(rosen, LO, HI, implementation="slow")


def test_non_finite_cost_is_never_accepted():
    # NaN outside the unit ball: the simplex must stay where the cost is finite
    def f(x):
        x = np.atleast_2d(x)
        v = np.sum((x - 0.2) ** 2, axis=1)
        return np.where(np.sum(x**2, axis=1) > 1.0, np.nan, v)

    r = multistart_nm(f, [-2, -2], [2, 2], x0=[[0.0, 0.0]])
    # regression tripwire (measured 5.6e-10)
    np.testing.assert_allclose(r.x, [0.2, 0.2], rtol=0, atol=5e-9)


def test_compiled_engine_equals_batch_engine_on_a_model_cost():
    data = noiseless_data("DI")
    _, model, _ = reference_case("DI")
    cost = Cost(model, build_rows("U2_td", data), "compiled")
    lo, hi = model.spec.lower, model.spec.upper
    a = multistart_nm(cost, lo, hi, starts=4, seed=5, engine="compiled", polish=False, maxiter=300)
    b = multistart_nm(cost, lo, hi, starts=4, seed=5, engine="batch", polish=False, maxiter=300)
    assert a.implementation == "fast/compiled" and b.implementation == "fast/batch"
    assert np.array_equal(a.nit_starts, b.nit_starts)
    # same decisions; costs agree to rounding of the sine map (numba vs numpy sin;
    # measured 0)
    np.testing.assert_allclose(a.f_starts, b.f_starts, rtol=1e-12, atol=1e-15)


def test_batch_nm_respects_maxiter():
    sim = np.array([[[0.0, 0.0], [0.1, 0.0], [0.0, 0.1]]])
    x, f, nit, conv, nfev = nelder_mead_batch(rosen, sim, xatol=1e-12, fatol=1e-12, maxiter=5)
    # scipy semantics: the counter starts at 1, so at most maxiter - 1 = 4 iterations
    assert nit[0] == 5 and not conv[0]
    assert 3 + 4 <= nfev <= 3 + 4 * 4
