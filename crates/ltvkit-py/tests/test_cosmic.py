"""COSMIC against a dense solve of its normal equations, built from the data in numpy."""

import numpy as np
import pytest

import ltvkit
from conftest import random_system, trajectories


def dense_cosmic(xs, us, lam):
    """argmin 1/(2N) sum_k sum_l ||C(k)' v_l(k) - x_l(k+1)||^2 + 1/2 sum_k lam_k ||C(k) - C(k-1)||^2
    by one dense solve of the stationarity condition; xs, us are lists of (N_l+1, p), (N_l, q)."""
    p, q = xs[0].shape[1], us[0].shape[1]
    d, n = p + q, max(u.shape[0] for u in us)
    lam = np.broadcast_to(np.asarray(lam, float), (n - 1,))
    h = np.zeros((n * d, n * d))
    rhs = np.zeros((n * d, p))
    for x, u in zip(xs, us):
        for k in range(u.shape[0]):
            v = np.concatenate([x[k], u[k]])
            h[k * d:(k + 1) * d, k * d:(k + 1) * d] += np.outer(v, v) / n
            rhs[k * d:(k + 1) * d] += np.outer(v, x[k + 1]) / n
    eye = np.eye(d)
    for k in range(1, n):
        i, j = slice((k - 1) * d, k * d), slice(k * d, (k + 1) * d)
        h[i, i] += lam[k - 1] * eye
        h[j, j] += lam[k - 1] * eye
        h[i, j] -= lam[k - 1] * eye
        h[j, i] -= lam[k - 1] * eye
    c = np.linalg.solve(h, rhs).reshape(n, d, p)
    return np.transpose(c[:, :p], (0, 2, 1)), np.transpose(c[:, p:], (0, 2, 1))


def relative(got, want):
    return np.abs(got - want).max() / max(np.abs(want).max(), 1e-300)


@pytest.mark.parametrize("trial", range(12))
def test_matches_the_dense_solve_on_random_shapes(trial):
    rng = np.random.default_rng(1000 + trial)
    p, q, n, count = rng.integers(1, 4), rng.integers(0, 3), rng.integers(2, 30), rng.integers(1, 6)
    a, b = random_system(rng, n, p, q)
    x, u = trajectories(rng, a, b, count + p + q, noise=0.01)
    lam = 10.0 ** rng.uniform(-3, 2)
    fit = ltvkit.cosmic(x, u, lambda_=lam, dt=0.5)
    want_a, want_b = dense_cosmic(list(x), list(u), lam)
    assert relative(fit.model.a, want_a) < 1e-9
    if q:
        assert relative(fit.model.b, want_b) < 1e-9
    assert fit.model.b.shape == (n, p, q)
    assert fit.model.dt == 0.5


def test_per_step_lambda_and_ragged_trajectories(rng):
    a, b = random_system(rng, 25, 2, 1)
    x, u = trajectories(rng, a, b, 6, noise=0.01)
    lengths = [25, 20, 25, 11, 25, 17]
    xs = [x[l, : lengths[l] + 1] for l in range(6)]
    us = [u[l, : lengths[l]] for l in range(6)]
    lam = 10.0 ** rng.uniform(-2, 1, size=24)
    fit = ltvkit.cosmic(xs, us, lambda_=lam)
    want_a, want_b = dense_cosmic(xs, us, lam)
    assert relative(fit.model.a, want_a) < 1e-9
    assert relative(fit.model.b, want_b) < 1e-9
    assert fit.diagnostics["lambda"] == list(lam)


def test_cost_terms_are_the_objective_at_the_solution(rng):
    a, b = random_system(rng, 40, 2, 1)
    x, u = trajectories(rng, a, b, 5, noise=0.05)
    fit = ltvkit.cosmic(x, u, lambda_=0.3)
    ma, mb = fit.model.a, fit.model.b
    predicted = np.einsum("kij,lkj->lki", ma, x[:, :-1]) + np.einsum("kij,lkj->lki", mb, u)
    fidelity = ((predicted - x[:, 1:]) ** 2).sum() / (2 * 40)
    regularizer = 0.5 * (np.diff(ma, axis=0) ** 2).sum() + 0.5 * (np.diff(mb, axis=0) ** 2).sum()
    cost = fit.diagnostics["cost"]
    assert cost["fidelity"] == pytest.approx(fidelity, rel=1e-9)
    assert cost["regularizer"] == pytest.approx(regularizer, rel=1e-9)
    assert cost["total"] == pytest.approx(fidelity + 0.3 * regularizer, rel=1e-9)


def test_any_float_dtype_and_memory_order_give_the_same_fit(rng):
    a, b = random_system(rng, 30, 2, 1)
    x, u = trajectories(rng, a, b, 4)
    x32, u32 = x.astype(np.float32), u.astype(np.float32)
    want = ltvkit.cosmic(x32.astype(np.float64), u32.astype(np.float64), lambda_=1.0).model
    assert ltvkit.cosmic(x32, u32, lambda_=1.0).model == want
    assert ltvkit.cosmic(np.asfortranarray(x32), np.asfortranarray(u32), lambda_=1.0).model == want
    assert ltvkit.cosmic(x32.tolist(), u32.tolist(), lambda_=1.0).model == want
    strided = np.zeros((4, 31, 4))
    strided[:, :, ::2] = x
    direct = ltvkit.cosmic(x, u, lambda_=1.0).model
    assert ltvkit.cosmic(strided[:, :, ::2], u, lambda_=1.0).model == direct
    half = ltvkit.cosmic(x.astype(np.float16), u.astype(np.float16), lambda_=1.0).model
    assert np.isfinite(half.a).all()


def test_a_single_trajectory_and_a_dataset_give_the_same_fit(rng):
    a, b = random_system(rng, 50, 2, 1)
    x, u = trajectories(rng, a, b, 1)
    direct = ltvkit.cosmic(x[0], u[0], lambda_=0.1, dt=0.1)
    data = ltvkit.Dataset(x, u, dt=0.1)
    assert ltvkit.cosmic(data, lambda_=0.1).model == direct.model
    assert ltvkit.cosmic([x[0]], [u[0]], lambda_=0.1, dt=0.1).model == direct.model


@pytest.mark.parametrize("steps", [40, 5000])
def test_arrays_fitted_in_place_equal_the_dataset_fit(rng, steps):
    """Arrays are read where they lie (no copy): the fit is bitwise the one of a Dataset, for
    stacked and ragged data, on the statistics path (short) and the streamed one (long)."""
    a, b = random_system(rng, steps, 3, 2)
    x, u = trajectories(rng, a, b, 3)
    before = x.copy()
    stacked = ltvkit.cosmic(x, u, lambda_=0.5, dt=0.2)
    assert stacked.model == ltvkit.cosmic(ltvkit.Dataset(x, u, dt=0.2), lambda_=0.5).model
    assert stacked.diagnostics == ltvkit.cosmic(ltvkit.Dataset(x, u, dt=0.2), lambda_=0.5).diagnostics
    xs = [x[0], x[1, : steps // 2 + 1], x[2, : steps - 3]]
    us = [u[0], u[1, : steps // 2], u[2, : steps - 4]]
    ragged = ltvkit.cosmic(xs, us, lambda_=0.5)
    assert ragged.model == ltvkit.cosmic(ltvkit.Dataset(xs, us), lambda_=0.5).model
    assert np.array_equal(x, before)


def test_recovers_a_noise_free_system(rng):
    a, b = random_system(rng, 200, 2, 1)
    x, u = trajectories(rng, a, b, 8)
    fit = ltvkit.cosmic(x, u, lambda_=1e-8)
    assert np.abs(fit.model.a - a).max() < 1e-5
    assert np.abs(fit.model.b - b).max() < 1e-5
