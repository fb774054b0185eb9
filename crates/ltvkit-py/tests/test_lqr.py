"""Finite-horizon LQR against the dense equality-constrained QP it solves."""

import numpy as np
import pytest

import ltvkit
from conftest import random_system


def dense_lqr(a, b, q, r, qf, ref, x0):
    """min 1/2 sum_k (x_k-r_k)'Q(x_k-r_k) + u_k'Ru_k + 1/2 (x_N-r_N)'Qf(x_N-r_N), x_{k+1} = A x + B u,
    x_0 given: one KKT solve over z = (x_1..x_N, u_0..u_{N-1}). Returns x (N+1, p), u (N, q), cost."""
    n, p, m = b.shape
    nx, nu = n * p, n * m
    hess = np.zeros((nx + nu, nx + nu))
    grad = np.zeros(nx + nu)
    for k in range(1, n + 1):
        w = qf if k == n else q
        s = slice((k - 1) * p, k * p)
        hess[s, s] = w
        grad[s] = -w @ ref[k]
    for k in range(n):
        s = slice(nx + k * m, nx + (k + 1) * m)
        hess[s, s] = r
    eq = np.zeros((nx, nx + nu))
    rhs = np.zeros(nx)
    for k in range(n):
        rows = slice(k * p, (k + 1) * p)
        eq[rows, rows] = np.eye(p)
        if k > 0:
            eq[rows, (k - 1) * p:k * p] = -a[k]
        else:
            rhs[rows] = a[0] @ x0
        eq[rows, nx + k * m:nx + (k + 1) * m] = -b[k]
    kkt = np.block([[hess, eq.T], [eq, np.zeros((nx, nx))]])
    z = np.linalg.solve(kkt, np.concatenate([-grad, rhs]))[: nx + nu]
    x = np.vstack([x0, z[:nx].reshape(n, p)])
    u = z[nx:].reshape(n, m)
    e = x - ref
    cost = 0.5 * sum(e[k] @ q @ e[k] + u[k] @ r @ u[k] for k in range(n)) + 0.5 * e[n] @ qf @ e[n]
    return x, u, cost


def spd(rng, n):
    m = rng.standard_normal((n, n))
    return m @ m.T + 0.1 * np.eye(n)


@pytest.mark.parametrize("trial", range(10))
def test_closed_loop_equals_the_dense_qp_on_random_shapes(trial):
    rng = np.random.default_rng(3000 + trial)
    p, m, n = rng.integers(1, 6), rng.integers(1, 4), rng.integers(1, 25)
    a, b = random_system(rng, n, p, m)
    q, r, qf = spd(rng, p), spd(rng, m), spd(rng, p)
    ref = rng.standard_normal((n + 1, p))
    x0 = rng.standard_normal(p)
    want_x, want_u, want_cost = dense_lqr(a, b, q, r, qf, ref, x0)
    model = ltvkit.Model(a, b)
    controller = ltvkit.lqr(model, q=q, r=r, qf=qf, reference=ref)
    x, u = controller.rollout(x0)
    scale = max(1.0, np.abs(want_x).max(), np.abs(want_u).max())
    assert np.abs(x - want_x).max() < 1e-8 * scale
    assert np.abs(u - want_u).max() < 1e-8 * scale
    assert controller.gains.shape == (n, m, p) and controller.feedforward.shape == (n, m)
    assert np.allclose(u[0], -controller.gains[0] @ x0 + controller.feedforward[0], rtol=1e-12, atol=1e-12)
    p0, s0, c0 = controller.value_matrices[0], controller.value_vectors[0], controller.value_constants[0]
    assert 0.5 * x0 @ p0 @ x0 - s0 @ x0 + c0 == pytest.approx(want_cost, rel=1e-8, abs=1e-10)


def test_weights_as_scalars_diagonals_and_the_default_terminal_weight(rng):
    a, b = random_system(rng, 15, 3, 1)
    model = ltvkit.Model(a, b)
    full = ltvkit.lqr(model, q=2.0 * np.eye(3), r=np.eye(1) * 0.5, qf=2.0 * np.eye(3))
    for q, r in [(2.0, 0.5), (np.full(3, 2.0), [0.5])]:
        other = ltvkit.lqr(model, q=q, r=r)
        assert np.array_equal(other.gains, full.gains)
        assert np.array_equal(other.feedforward, full.feedforward)


def test_the_loop_runs_on_another_system(rng):
    a, b = random_system(rng, 20, 2, 1)
    design = ltvkit.Model(a, b)
    truth = ltvkit.Model(a * 1.01, b)
    controller = ltvkit.lqr(design, q=1.0, r=0.1)
    x, u = controller.rollout(np.ones(2), truth)
    want = np.ones(2)
    for k in range(20):
        step = -controller.gains[k] @ want + controller.feedforward[k]
        assert np.allclose(u[k], step, rtol=1e-12, atol=1e-14)
        want = truth.a[k] @ want + truth.b[k] @ step
    assert np.allclose(x[-1], want, rtol=1e-12, atol=1e-14)
