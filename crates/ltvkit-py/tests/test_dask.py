"""COSMIC over shards on a Dask LocalCluster (two process workers, loopback) against the fit
on all the data, shards in any order; a failing shard fails the whole fit, naming it."""

import os

import numpy as np
import pytest

import ltvkit

try:
    import dask  # noqa: F401
    from distributed import Client, LocalCluster
except ImportError:  # pragma: no cover - CI installs them
    if os.environ.get("CI"):
        raise
    pytest.skip("dask and distributed are not installed", allow_module_level=True)

import ltvkit.dask
from conftest import random_system, trajectories


@pytest.fixture(scope="module")
def client():
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None)
    with Client(cluster) as c:
        yield c
    cluster.close()


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    rng = np.random.default_rng(11)
    a, b = random_system(rng, 80, 2, 1)
    x, u = trajectories(rng, a, b, 12)
    tmp = tmp_path_factory.mktemp("shards")
    paths = []
    for i in range(6):
        part = slice(2 * i, 2 * i + 2)
        steps = 80 - 5 * (i % 3)  # ragged across shards
        path = tmp / f"shard{i}.npz"
        ltvkit.Dataset(list(x[part, : steps + 1]), list(u[part, :steps]), dt=0.05).save(path)
        paths.append(path)
    everything = ltvkit.Dataset([t for p in paths for t in ltvkit.load_dataset(p).x],
                                [t for p in paths for t in ltvkit.load_dataset(p).u], dt=0.05)
    validation = trajectories(rng, a, b, 3)
    return paths, everything, validation


def relative(got, want):
    return np.abs(got - want).max() / np.abs(want).max()


def test_the_cluster_fit_is_the_fit_on_all_data(client, shards):
    paths, everything, _ = shards
    want = ltvkit.cosmic(everything, lambda_=0.2).model
    for order, per_task in [(paths, 1), (paths[::-1], 2), (paths[3:] + paths[:3], None)]:
        got = ltvkit.dask.cosmic(order, lambda_=0.2, client=client, split_every=2,
                                 shards_per_task=per_task).model
        assert relative(got.a, want.a) < 1e-12 and relative(got.b, want.b) < 1e-12
        assert got.dt == 0.05
    streamed = ltvkit.CosmicStats(2, 1)
    for path in paths:
        streamed.update(ltvkit.load_dataset(path))
    in_process = ltvkit.dask.cosmic(paths, lambda_=0.2)  # threads in this process, no client
    assert relative(in_process.model.a, want.a) < 1e-12
    assert relative(streamed.fit("cosmic", lambda_=0.2, dt=0.05).model.a, want.a) < 1e-12


def test_tuning_and_the_loss_on_the_cluster(client, shards):
    paths, everything, validation = shards
    grid = {"lambda": {"start": -3, "stop": 1, "points": 5}}
    tuned = ltvkit.dask.cosmic(paths, tune=validation, grid=grid, client=client)
    want = ltvkit.tune("cosmic", everything, validation, grid=grid)
    assert tuned.best_index == want.best_index
    assert np.allclose([p["loss"] for p in tuned.points], [p["loss"] for p in want.points], rtol=1e-9)
    model = want.best.model
    losses = ltvkit.dask.loss(model, paths, client=client)
    assert np.allclose(losses, model.loss(everything.x, everything.u), rtol=1e-12, atol=0)


def test_a_failing_shard_fails_the_fit_naming_it(client, shards, tmp_path):
    paths, _, _ = shards
    missing = tmp_path / "missing.npz"
    with pytest.raises(ltvkit.LtvkitError, match="missing.npz"):
        ltvkit.dask.cosmic(paths + [missing], lambda_=0.2, client=client)
    bad = tmp_path / "nan.npz"
    x = np.ones((1, 11, 2))
    x[0, 4, 1] = np.nan
    np.savez(bad, x=x, u=np.ones((1, 10, 1)), dt=np.float64(0.05))
    with pytest.raises(ltvkit.LtvkitError, match=r"nan\.npz.*(non-finite|NaN)"):
        ltvkit.dask.cosmic([bad] + paths, lambda_=0.2, client=client)
    other_dt = tmp_path / "dt.npz"
    ltvkit.Dataset(np.zeros((1, 11, 2)), np.ones((1, 10, 1)), dt=0.1).save(other_dt)
    with pytest.raises(ltvkit.LtvkitError, match="dt"):
        ltvkit.dask.cosmic(paths + [other_dt], lambda_=0.2, client=client)
    with pytest.raises(ltvkit.LtvkitError, match="shards: an empty list"):
        ltvkit.dask.cosmic([], lambda_=0.2, client=client)
