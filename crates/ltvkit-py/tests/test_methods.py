"""LTI, LTVModels, TVOKID and tuning against independent numpy computations."""

import os

import numpy as np
import pytest

import ltvkit
from conftest import random_system, rollout, trajectories


def test_lti_is_the_least_squares_solution(rng):
    a, b = random_system(rng, 50, 3, 2)
    x, u = trajectories(rng, a, b, 4, noise=0.05)
    v = np.concatenate([x[:, :-1], u], axis=2).reshape(-1, 5)
    c, *_ = np.linalg.lstsq(v, x[:, 1:].reshape(-1, 3), rcond=None)
    fit = ltvkit.lti(x, u)
    assert np.allclose(fit.model.a, c[:3].T, rtol=1e-9, atol=1e-12)
    assert np.allclose(fit.model.b, c[3:].T, rtol=1e-9, atol=1e-12)
    ridge = ltvkit.lti(x, u, ridge=2.0).model
    c_ridge = np.linalg.solve(v.T @ v + 2.0 * np.eye(5), v.T @ x[:, 1:].reshape(-1, 3))
    assert np.allclose(ridge.a[0], c_ridge[:3].T, rtol=1e-9, atol=1e-12)


def tv_objective(a, b, x, u, lam):
    n = u.shape[1]
    predicted = np.einsum("kij,lkj->lki", a, x[:, :-1]) + np.einsum("kij,lkj->lki", b, u)
    c = np.concatenate([a, b], axis=2)
    return ((predicted - x[:, 1:]) ** 2).sum() / (2 * n) + lam * np.sqrt((np.diff(c, axis=0) ** 2).sum(axis=(1, 2))).sum()


def test_tv_returns_a_minimizer_of_its_objective(rng):
    a, b = random_system(rng, 60, 2, 1)
    a[30:] += 0.2
    x, u = trajectories(rng, a, b, 6, noise=0.02)
    lam = 1e-3
    fit = ltvkit.tv(x, u, lambda_=lam)
    assert fit.diagnostics["status"] in ("certified", "converged")
    best = tv_objective(fit.model.a, fit.model.b, x, u, lam)
    for _ in range(40):
        da, db = rng.standard_normal(a.shape), rng.standard_normal(b.shape)
        for step in [1e-2, 1e-4]:
            other = tv_objective(fit.model.a + step * da, fit.model.b + step * db, x, u, lam)
            assert other >= best * (1 - 1e-9)


def test_tvokid_realizes_a_noise_free_system_exactly(rng):
    n, p, q = 80, 3, 2
    a, b = random_system(rng, n, p, q)
    free = [rollout(a, b, rng.standard_normal(p), np.zeros((n, q))) for _ in range(20)]
    inputs = rng.standard_normal((30, n, q))
    forced = [rollout(a, b, np.zeros(p), inputs[l]) for l in range(30)]
    x = np.stack(free + forced)
    u = np.concatenate([np.zeros((20, n, q)), inputs])
    fit = ltvkit.tvokid(x, u, [True] * 20 + [False] * 30, future_steps=4, past_steps=4)
    realized = fit.diagnostics["realized_steps"]
    assert realized == n - fit.diagnostics["copied_steps"] > 0
    assert np.abs(fit.model.a[:realized] - a[:realized]).max() < 1e-8
    assert np.abs(fit.model.b[:realized] - b[:realized]).max() < 1e-8


def test_tune_picks_the_smallest_validation_loss_of_a_brute_force_sweep(rng):
    a, b = random_system(rng, 60, 2, 1)
    x, u = trajectories(rng, a, b, 10, noise=0.05)
    train, validation = (x[:6], u[:6]), (x[6:], u[6:])
    grid = {"lambda": {"start": -3, "stop": 3, "points": 7}}
    tuned = ltvkit.tune("cosmic", train, validation, grid=grid)
    losses = []
    for lam in np.logspace(-3, 3, 7):
        model = ltvkit.cosmic(*train, lambda_=lam).model
        rmse = [np.sqrt(((model.predict(x0, uv)[1:] - xv[1:]) ** 2).sum(axis=1).mean()) for x0, uv, xv in zip(validation[0][:, 0], validation[1], validation[0])]
        losses.append(np.mean(rmse))
    assert np.allclose([p["loss"] for p in tuned.points], losses, rtol=1e-9)
    assert tuned.best_index == int(np.argmin(losses))
    assert tuned.best.params["lambda"] == pytest.approx(np.logspace(-3, 3, 7)[tuned.best_index], rel=1e-12)


def test_defaults_are_listed_and_used(rng):
    assert {"cosmic", "tv", "tvera", "tvokid", "lti", "cosmic_io"} <= set(ltvkit.methods())
    for name in ltvkit.methods():
        assert callable(getattr(ltvkit, name)) and name in ltvkit.__all__, name
    assert ltvkit.default_params("cosmic") == {"lambda": 0.1}
    assert ltvkit.default_grid("cosmic") == {"lambda": {"start": -6.0, "stop": 6.0, "points": 25}}
    a, b = random_system(rng, 20, 2, 1)
    x, u = trajectories(rng, a, b, 3)
    assert ltvkit.cosmic(x, u).model == ltvkit.cosmic(x, u, lambda_=0.1).model


def test_the_test_only_method_needs_no_code_of_the_package(rng):
    """The core's test-only method (one registry entry, the `test-method` feature that CI
    builds the package with) is a function of the package, tuned and fitted from statistics
    like any other: nothing in the package names it."""
    if "window" not in ltvkit.methods():
        message = "the package was built without the test-only method (MATURIN_PEP517_ARGS=--features=test-method)"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    a, b = random_system(rng, 120, 2, 1)
    x, u = trajectories(rng, a, b, 6)
    fit = ltvkit.window(x, u, window=40, dt=0.1)
    assert fit.diagnostics == {"windows": 3}
    v = np.concatenate([x[:, :40], u[:, :40]], axis=2).reshape(-1, 3)
    c, *_ = np.linalg.lstsq(v, x[:, 1:41].reshape(-1, 2), rcond=None)
    assert np.allclose(fit.model.a[0], c[:2].T, rtol=1e-9, atol=1e-12)
    assert "test-only" in ltvkit.window.__doc__
    tuned = ltvkit.tune("window", (x, u), (x, u), grid={"window": [30, 60]})
    assert tuned.best.description in ("window=30", "window=60")
    stats = ltvkit.StepStatistics.from_data(x, u)
    assert stats.fit("window", window=40, dt=0.1).model == fit.model
