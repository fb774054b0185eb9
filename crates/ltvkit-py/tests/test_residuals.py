"""Residual diagnostics against numpy: the one-step residuals' autocorrelation and their
cross-correlation with the inputs, the band, the portmanteau statistics and the verdicts; the
exact model of data with white process noise passes, a time-invariant model of the varying
system fails."""

import numpy as np
import pytest

import ltvkit


def varying_system(rng, n, count, noise):
    """Runs of x(k+1) = A(k) x(k) + B u(k) + w(k) with A(k) varying and w white."""
    t = np.arange(n)
    a = np.zeros((n, 2, 2))
    a[:, 0, 0] = 0.9 + 0.08 * np.sin(2 * np.pi * t / n)
    a[:, 0, 1] = 0.1
    a[:, 1, 0] = -0.2 + 0.15 * np.cos(2 * np.pi * t / n)
    a[:, 1, 1] = 0.85
    b = np.tile(np.array([[0.0], [0.1]]), (n, 1, 1))
    u = rng.standard_normal((count, n, 1))
    x = np.zeros((count, n + 1, 2))
    x[:, 0] = rng.standard_normal((count, 2))
    for k in range(n):
        x[:, k + 1] = x[:, k] @ a[k].T + u[:, k] @ b[k].T + noise * rng.standard_normal((count, 2))
    return ltvkit.Model(a, b, 1.0), x, u


def numpy_test(model, x, u, max_lag):
    e = x[:, 1:] - np.einsum("kij,lkj->lki", model.a, x[:, :-1]) - np.einsum("kij,lkj->lki", model.b, u)
    m = e.shape[0] * e.shape[1]
    r = lambda a, b, tau: np.sum(a[:, tau:] * b[:, : a.shape[1] - tau]) / m
    auto = [[r(e[..., i], e[..., i], tau) / r(e[..., i], e[..., i], 0) for tau in range(max_lag + 1)]
            for i in range(e.shape[2])]
    cross = [[[r(e[..., i], u[..., j], tau) / np.sqrt(r(e[..., i], e[..., i], 0) * r(u[..., j], u[..., j], 0))
               for tau in range(max_lag + 1)] for j in range(u.shape[2])] for i in range(e.shape[2])]
    return np.array(auto), np.array(cross), 2.58 / np.sqrt(m)


@pytest.mark.parametrize("seed", range(10))
def test_statistics_match_numpy_and_the_verdicts_hold(seed):
    rng = np.random.default_rng(seed)
    true, x, u = varying_system(rng, 400, 6, 0.05)
    test = true.residual_test(x, u)
    assert test["max_lag"] == 25 and test["samples"] == 2400
    auto, cross, band = numpy_test(true, x, u, 25)
    np.testing.assert_allclose(test["autocorrelation"], auto, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(test["cross_correlation"], cross, rtol=1e-10, atol=1e-13)
    assert test["band"] == pytest.approx(band, rel=1e-14)
    q = 2400 * np.sum(auto[:, 1:] ** 2, axis=1)
    np.testing.assert_allclose(test["whiteness_statistic"], q, rtol=1e-10)
    np.testing.assert_allclose(test["independence_statistic"], 2400 * np.sum(cross ** 2, axis=2), rtol=1e-10)
    assert test["whiteness_threshold"] == pytest.approx(44.314, rel=0.001)
    # The exact model leaves the white process noise: it passes; a time-invariant model of the
    # varying system leaves the variation in the residuals: it fails.
    assert test["white"] and test["independent"]
    mean_a = np.broadcast_to(true.a.mean(axis=0), true.a.shape).copy()
    frozen = ltvkit.Model(mean_a, true.b, 1.0)
    assert not frozen.residual_test(x, u)["white"]


def test_bad_lags_and_exact_fits_are_named():
    rng = np.random.default_rng(9)
    true, x, u = varying_system(rng, 50, 2, 0.05)
    with pytest.raises(ltvkit.LtvkitError, match="max lag"):
        true.residual_test(x, u, max_lag=50)
    exact, x0, u0 = varying_system(np.random.default_rng(9), 50, 2, 0.0)
    with pytest.raises(ltvkit.LtvkitError, match="no residual variance"):
        exact.residual_test(x0 * 0, u0 * 0)
