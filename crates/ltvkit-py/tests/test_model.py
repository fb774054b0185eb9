"""The model: construction, rollout and loss against plain numpy loops, files."""

import numpy as np
import pytest

import ltvkit
from conftest import random_system, rollout, trajectories


@pytest.mark.parametrize("trial", range(8))
def test_round_trip_and_rollout_on_random_shapes(trial):
    rng = np.random.default_rng(2000 + trial)
    p, q, n = rng.integers(1, 5), rng.integers(0, 4), rng.integers(1, 40)
    a, b = random_system(rng, n, p, q)
    model = ltvkit.Model(a, b, dt=0.2)
    assert np.array_equal(model.a, a) and np.array_equal(model.b, b)
    assert (model.horizon, model.n_states, model.n_inputs, model.dt) == (n, p, q, 0.2)
    x0 = rng.standard_normal((3, p))
    u = rng.standard_normal((3, n, q))
    batched = model.predict(x0, u)
    assert batched.shape == (3, n + 1, p)
    for l in range(3):
        want = rollout(a, b, x0[l], u[l])
        assert np.allclose(batched[l], want, rtol=1e-12, atol=1e-12)
        assert np.array_equal(model.predict(x0[l], u[l]), batched[l])
    shorter = model.predict(x0[0], u[0, : n // 2])
    assert shorter.shape == (n // 2 + 1, p)


def test_loss_is_the_per_trajectory_rmse(rng):
    a, b = random_system(rng, 30, 2, 1)
    x, u = trajectories(rng, a, b, 4, noise=0.1)
    model = ltvkit.Model(a, b)
    want = [np.sqrt(((rollout(a, b, x[l, 0], u[l])[1:] - x[l, 1:]) ** 2).sum(axis=1).mean()) for l in range(4)]
    assert np.allclose(model.loss(x, u), want, rtol=1e-12)


def test_a_diverged_rollout_is_nan_in_the_loss_and_inf_in_the_prediction():
    a = np.full((600, 1, 1), 10.0)
    b = np.zeros((600, 1, 1))
    model = ltvkit.Model(a, b)
    x = np.zeros((2, 601, 1))
    x[:, 0] = [[1.0], [0.0]]
    u = np.zeros((2, 600, 1))
    loss = model.loss(x, u)
    assert np.isnan(loss[0]) and loss[1] == 0.0
    assert not np.isfinite(model.predict(np.ones(1), u[0])[-1]).any()


def test_save_and_load_round_trip_bitwise(tmp_path, rng):
    a, b = random_system(rng, 17, 3, 2)
    model = ltvkit.Model(a, b, dt=0.05)
    path = tmp_path / "model.npz"
    model.save(path)
    back = ltvkit.load_model(path)
    assert back == model
    with np.load(path) as npz:
        assert np.array_equal(npz["a"], a) and np.array_equal(npz["b"], b) and npz["dt"] == 0.05


def test_dataset_round_trip(tmp_path, rng):
    a, b = random_system(rng, 12, 2, 1)
    x, u = trajectories(rng, a, b, 3)
    data = ltvkit.Dataset(x, u, dt=0.1, free=[False, True, False])
    for name in ["data.npz", "data.csv"]:
        data.save(tmp_path / name)
        back = ltvkit.load_dataset(tmp_path / name)
        assert np.array_equal(back.x, x) and np.array_equal(back.u, u)
        assert back.free == [False, True, False] and back.dt == 0.1 and len(back) == 3
    ragged = ltvkit.Dataset([x[0], x[1, :5]], [u[0], u[1, :4]])
    assert isinstance(ragged.x, list) and ragged.x[1].shape == (5, 2) and ragged.horizon == 12


def test_models_and_datasets_pickle_exactly(rng):
    import pickle

    a, b = random_system(rng, 9, 3, 2)
    model = ltvkit.Model(a, b, dt=0.3)
    assert pickle.loads(pickle.dumps(model)) == model
    x, u = trajectories(rng, a, b, 3)
    for data in [ltvkit.Dataset(x, u, dt=0.3, t0=1.0, free=[True, False, False]),
                 ltvkit.Dataset([x[0], x[1, :4]], [u[0], u[1, :3]])]:
        back = pickle.loads(pickle.dumps(data))
        assert (back.dt, back.t0, back.free, len(back)) == (data.dt, data.t0, data.free, len(data))
        assert all(np.array_equal(p, q) for p, q in zip(back.x, data.x))
