"""Row costs: the compiled kernel against the foundation's numpy model."""

import zlib

import numpy as np
import pytest

from hoid.errors import DataError, ParameterError
from hoid.models.operator import PreviewModel
from hoid.identify.cost import KINDS, CostRows
from hoid.nm.cost import Cost

WB = 2 * np.pi / 120.0


def _rows(rng, K, harmonic=True, zero_a=0.3, noise=False):
    h = np.sort(rng.choice(np.arange(1, 400), K, replace=False))
    a = rng.standard_normal(K) + 1j * rng.standard_normal(K)
    kind = rng.integers(0, len(KINDS), K)
    a[(kind == 0) & (rng.random(K) < zero_a)] = 0.0  # U rows without target power
    nz = {}
    if noise:
        # a noise model on most U rows (a sample covariance: |c_xu|² <= s_uu·s_xx)
        su = np.where((kind == 0) & (rng.random(K) < 0.8), rng.random(K) + 0.1, 0.0)
        sx = rng.random(K) + 0.1
        c = 0.9 * np.sqrt(su * sx) * np.exp(2j * np.pi * rng.random(K))
        nz = {"s_uu": su, "s_xx": sx, "c_xu": c}
    return CostRows(kind=kind, omega=h * WB, y=rng.standard_normal(K) + 1j * rng.standard_normal(K),
                    a=a, b=rng.standard_normal(K) + 1j * rng.standard_normal(K), weight=rng.random(K),
                    harmonic=h if harmonic else None, omega_base=WB if harmonic else 0.0, **nz)


@pytest.mark.parametrize("eq", ["gain", "SI", "DI"])
@pytest.mark.parametrize("display", ["preview", "pursuit", "compensatory"])
@pytest.mark.parametrize("harmonic", [True, False])
@pytest.mark.parametrize("noise", [False, True])
def test_compiled_equals_numpy_model(eq, display, harmonic, noise):
    rng = np.random.default_rng(zlib.crc32(f"{eq}{display}{harmonic}{noise}".encode()))  # deterministic
    model = PreviewModel(eq, display)
    lo, hi = np.array(model.spec.lower), np.array(model.spec.upper)
    rows = _rows(rng, 120, harmonic, noise=noise)
    theta = lo + rng.random((16, lo.size)) * (hi - lo)
    ref = Cost(model, rows, "numpy")(theta)
    got = Cost(model, rows, "compiled")(theta)
    # rotation tables (<= ~45 products) and the common-denominator form differ from the
    # model's direct exp and divisions by rounding only: 1e-12 relative is ~100x margin
    np.testing.assert_allclose(got, ref, rtol=1e-12)


def test_cost_is_normalised_and_zero_at_truth():
    model = PreviewModel("DI")
    theta = np.array(model.spec.typical)
    w = np.arange(1, 30) * WB
    Ft = np.exp(1j * w)
    X = 0.3 * np.exp(-1j * w)
    U = model.H_ot(w, theta) * Ft - model.H_ox(w, theta) * X
    rows = CostRows(kind=np.zeros(w.size, int), omega=w, y=U, a=Ft, b=-X, weight=np.ones(w.size),
                    harmonic=np.arange(1, 30), omega_base=WB)
    for backend in ("numpy", "compiled"):
        c = Cost(model, rows, backend)
        # squared rounding of the model relative to the data energy (measured 1e-32 numpy,
        # 4e-31 compiled)
        assert c(theta)[0] < 1e-29
        # a model that predicts U = 0 has cost exactly 1 (normalisation by the data energy;
        # measured 0)
        far = theta.copy()
        far[0] = 0.0  # K_e = 0 -> U_mod = 0
        assert c(far)[0] == pytest.approx(1.0, rel=1e-14, abs=0)


def test_cost_errors():
    model = PreviewModel("SI")
    rows = CostRows(kind=np.zeros(2, int), omega=np.array([1.0, 2.0]), y=np.ones(2, complex),
                    a=np.ones(2, complex), b=np.ones(2, complex), weight=np.ones(2))
    with pytest.raises(ParameterError, match="theta has 3 parameters; the model has 7"):
        Cost(model, rows)(np.ones((1, 3)))
    with pytest.raises(ParameterError, match="backend='gpu'"):
        Cost(model, rows, "gpu")
    with pytest.raises(DataError, match="all zero"):
        Cost(model, CostRows(kind=np.zeros(1, int), omega=np.array([1.0]), y=np.zeros(1, complex),
                             a=np.ones(1, complex), b=np.ones(1, complex), weight=np.ones(1)))
    with pytest.raises(DataError, match="omega must be > 0"):
        CostRows(kind=np.zeros(1, int), omega=np.array([0.0]), y=np.ones(1, complex),
                 a=np.ones(1, complex), b=np.ones(1, complex), weight=np.ones(1))
