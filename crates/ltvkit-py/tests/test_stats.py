"""COSMIC's statistics: pickling, sharding and merging."""

import pickle

import numpy as np
import pytest

import ltvkit
from conftest import random_system, trajectories


def test_pickle_round_trip_is_bitwise(rng):
    a, b = random_system(rng, 40, 2, 1)
    x, u = trajectories(rng, a, b, 5, noise=0.01)
    stats = ltvkit.CosmicStats.from_data(x, u)
    back = pickle.loads(pickle.dumps(stats))
    assert back == stats and back.to_bytes() == stats.to_bytes()
    assert (back.horizon, back.trajectories, back.n_states, back.n_inputs) == (40, 5, 2, 1)
    assert back.fit("cosmic", lambda_=0.3).model == stats.fit("cosmic", lambda_=0.3).model


def test_four_merged_shards_equal_the_fit_on_all_data(rng):
    a, b = random_system(rng, 300, 3, 2)
    x, u = trajectories(rng, a, b, 16, noise=0.01)
    shards = [ltvkit.CosmicStats.from_data(x[i::4], u[i::4]) for i in range(4)]
    shards = [pickle.loads(pickle.dumps(s)) for s in shards]
    total = ltvkit.CosmicStats(3, 2)
    for shard in shards:
        total.merge(shard)
    want = ltvkit.cosmic(x, u, lambda_=0.05, dt=0.1)
    got = total.fit("cosmic", lambda_=0.05, dt=0.1)
    for name in ["a", "b"]:
        w, g = getattr(want.model, name), getattr(got.model, name)
        assert np.abs(g - w).max() <= 1e-12 * np.abs(w).max()
    assert got.diagnostics["cost"]["total"] == pytest.approx(want.diagnostics["cost"]["total"], rel=1e-10)


def test_update_adds_trajectories(rng):
    a, b = random_system(rng, 20, 2, 1)
    x, u = trajectories(rng, a, b, 6)
    stats = ltvkit.CosmicStats.from_data(x[:2], u[:2])
    stats.update(x[2:], u[2:])
    assert stats.trajectories == 6
    assert np.allclose(stats.fit("cosmic", lambda_=1.0).model.a, ltvkit.cosmic(x, u, lambda_=1.0).model.a, rtol=1e-12, atol=1e-14)


def test_corrupt_bytes_and_mismatched_shards_raise(rng):
    a, b = random_system(rng, 10, 2, 1)
    x, u = trajectories(rng, a, b, 3)
    data = ltvkit.CosmicStats.from_data(x, u).to_bytes()
    for bad in [b"", data[:-1], b"X" + data[1:], data + b"\0" * 8]:
        with pytest.raises(ltvkit.LtvkitError, match="statistics bytes"):
            ltvkit.CosmicStats.from_bytes(bad)
    with pytest.raises(ltvkit.LtvkitError, match="states, inputs"):
        ltvkit.CosmicStats(2, 1).merge(ltvkit.CosmicStats(3, 1))
    with pytest.raises(ltvkit.LtvkitError, match="empty"):
        ltvkit.CosmicStats(2, 1).fit("cosmic", lambda_=1.0)


def test_a_merge_with_itself_doubles_and_a_busy_object_raises(rng):
    import threading

    a, b = random_system(rng, 20, 2, 1)
    x, u = trajectories(rng, a, b, 4)
    stats = ltvkit.CosmicStats.from_data(x, u)
    stats.merge(stats)
    doubled = ltvkit.CosmicStats.from_data(x, u)
    doubled.merge(ltvkit.CosmicStats.from_data(x, u))
    assert stats == doubled and stats.trajectories == 8
    busy = ltvkit.CosmicStats(2, 1)
    big_x, big_u = rng.standard_normal((64, 100_001, 2)), rng.standard_normal((64, 100_000, 1))
    worker = threading.Thread(target=busy.update, args=(big_x, big_u))
    worker.start()
    seen = set()
    while worker.is_alive():
        try:
            seen.add(repr(busy) != "")
        except ltvkit.LtvkitError as err:
            assert "another thread is updating" in str(err)
            seen.add("busy")
    worker.join()
    assert busy.trajectories == 64
