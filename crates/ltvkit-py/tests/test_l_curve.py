"""lambda_="auto": the fit at the L-curve corner the library computes, and its errors."""

import numpy as np
import pytest

import ltvkit
from test_uncertainty import noisy_runs


def test_lambda_auto_is_the_l_curve_corner():
    rng = np.random.default_rng(3)
    x, u = noisy_runs(rng, 60, 4, 2, 1)
    fit = ltvkit.cosmic(x, u, lambda_="auto", grid={"lambda": {"start": -4, "stop": 4, "points": 17}})
    curve = fit.diagnostics["l_curve"]
    lam = np.array(curve["lambda"])
    assert len(lam) == 17 and np.allclose(np.log10(lam), np.linspace(-4, 4, 17))
    corner = curve["corner"]
    assert curve["curvature"][corner] == max(curve["curvature"])
    assert fit.params["lambda"] == lam[corner]
    np.testing.assert_array_equal(fit.model.a, ltvkit.cosmic(x, u, lambda_=lam[corner]).model.a)
    assert len(ltvkit.cosmic(x, u, lambda_="auto").diagnostics["l_curve"]["lambda"]) == 49
    with pytest.raises(ltvkit.LtvkitError, match="grid"):
        ltvkit.cosmic(x, u, lambda_=0.1, grid={"lambda": {"start": 0, "stop": 1, "points": 5}})
    with pytest.raises(ltvkit.LtvkitError, match="at least 3 points"):
        ltvkit.cosmic(x, u, lambda_="auto", grid={"lambda": {"start": 0, "stop": 1, "points": 2}})
    with pytest.raises(ltvkit.LtvkitError, match="uncertainty"):
        ltvkit.cosmic(x, u, lambda_="auto", uncertainty=True)
