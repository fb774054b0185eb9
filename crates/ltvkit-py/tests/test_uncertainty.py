"""COSMIC's posterior uncertainty against numpy: the diagonal blocks of the dense inverse
Hessian, the residuals of the fit, the degrees of freedom; a known noise covariance; errors."""

import numpy as np
import pytest

import ltvkit


def noisy_runs(rng, n, count, p, q, noise=0.05):
    base = 0.7 * np.eye(p) + 0.2 * rng.uniform(-1, 1, (p, p))
    b = rng.uniform(-1, 1, (p, q))
    u = rng.uniform(-1, 1, (count, n, q))
    x = np.zeros((count, n + 1, p))
    x[:, 0] = rng.uniform(-1, 1, (count, p))
    for k in range(n):
        a = base * (1 + 0.1 * np.sin(6 * k / n))
        x[:, k + 1] = x[:, k] @ a.T + u[:, k] @ b.T + noise * rng.uniform(-1, 1, (count, p))
    return x, u


def dense_uncertainty(x, u, lam):
    """P(k) from the inverse of the Hessian of N f (data unscaled, weights N lam), the one-step
    residuals of the dense solution, and nu = samples - sum_k tr(S_k P(k))."""
    count, n, q = u.shape
    p = x.shape[2]
    d = p + q
    w = n * lam
    h = np.zeros((n * d, n * d))
    rhs = np.zeros((n * d, p))
    grams = []
    for k in range(n):
        v = np.concatenate([x[:, k], u[:, k]], axis=1)
        s = v.T @ v
        grams.append(s)
        h[k * d:(k + 1) * d, k * d:(k + 1) * d] += s
        rhs[k * d:(k + 1) * d] = v.T @ x[:, k + 1]
    eye = np.eye(d)
    for k in range(1, n):
        i, j = slice((k - 1) * d, k * d), slice(k * d, (k + 1) * d)
        h[i, i] += w * eye
        h[j, j] += w * eye
        h[i, j] -= w * eye
        h[j, i] -= w * eye
    inverse = np.linalg.inv(h)
    c = (inverse @ rhs).reshape(n, d, p)
    rows = np.array([inverse[k * d:(k + 1) * d, k * d:(k + 1) * d] for k in range(n)])
    scatter = np.zeros((p, p))
    for k in range(n):
        v = np.concatenate([x[:, k], u[:, k]], axis=1)
        e = x[:, k + 1] - v @ c[k]
        scatter += e.T @ e
    dof = count * n - sum(np.sum(grams[k] * rows[k]) for k in range(n))
    return rows, scatter, dof


@pytest.mark.parametrize("trial", range(6))
def test_uncertainty_matches_numpy(trial):
    rng = np.random.default_rng(50 + trial)
    p, q = int(rng.integers(1, 4)), int(rng.integers(1, 3))
    n, count = int(rng.integers(10, 30)), int(rng.integers(2, 6))
    lam = 10 ** rng.uniform(-3, 1)
    x, u = noisy_runs(rng, n, count, p, q)
    rows, scatter, dof = dense_uncertainty(x, u, lam)
    for mode in ["diagonal", "full", "isotropic"]:
        fit = ltvkit.cosmic(x, u, lambda_=lam, uncertainty=True, covariance_mode=mode)
        un = fit.uncertainty
        assert np.abs(un.row_covariance - rows).max() <= 1e-9 * np.abs(rows).max()
        assert un.degrees_of_freedom == pytest.approx(dof, rel=1e-10)
        full = scatter / dof
        expected = {"full": full, "diagonal": np.diag(np.diag(full)),
                    "isotropic": np.trace(full) / p * np.eye(p)}[mode]
        assert np.abs(un.noise_cov - expected).max() <= 1e-9 * np.abs(expected).max()
        sd = np.sqrt(np.diag(expected))
        a_std = sd[None, :, None] * np.sqrt(np.diagonal(rows, axis1=1, axis2=2))[:, None, :p]
        b_std = sd[None, :, None] * np.sqrt(np.diagonal(rows, axis1=1, axis2=2))[:, None, p:]
        np.testing.assert_allclose(un.a_std, a_std, rtol=1e-9)
        np.testing.assert_allclose(un.b_std, b_std, rtol=1e-9)
        assert un.a_std.shape == (n, p, p) and un.b_std.shape == (n, p, q)
        assert un.noise_cov_estimated
    plain = ltvkit.cosmic(x, u, lambda_=lam)
    assert plain.uncertainty is None
    np.testing.assert_allclose(fit.model.a, plain.model.a, atol=1e-10)


def test_known_noise_covariance_and_bad_input():
    rng = np.random.default_rng(7)
    x, u = noisy_runs(rng, 20, 3, 2, 1)
    fit = ltvkit.cosmic(x, u, lambda_=0.1, noise_cov=[0.01, 0.04])
    un = fit.uncertainty
    assert not un.noise_cov_estimated and un.degrees_of_freedom is None
    np.testing.assert_array_equal(un.noise_cov, np.diag([0.01, 0.04]))
    assert un.noise_variance == pytest.approx(0.025)
    assert "CosmicUncertainty(20 steps" in repr(un)
    with pytest.raises(ltvkit.LtvkitError, match="noise_cov"):
        ltvkit.cosmic(x, u, noise_cov=np.ones((3, 3)))
    with pytest.raises(ltvkit.LtvkitError, match="not positive semidefinite"):
        ltvkit.cosmic(x, u, noise_cov=[[1.0, 2.0], [2.0, 1.0]])
    with pytest.raises(ltvkit.LtvkitError, match="covariance_mode"):
        ltvkit.cosmic(x, u, uncertainty=True, covariance_mode="round")
    with pytest.raises(ltvkit.LtvkitError, match="lambda"):
        ltvkit.cosmic(x, u, uncertainty=True, lambda_=-1.0)
    with pytest.raises(ltvkit.LtvkitError, match="entry"):
        ltvkit.cosmic(x, u, noise_cov=[[1.0, np.nan], [np.nan, 1.0]])

