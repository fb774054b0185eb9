"""A method that fits from per-step statistics (COSMIC, LTI) over shards on a Dask cluster: each
worker reads its shards and builds the statistics in Rust (the GIL released), a tree reduction
merges them, and the fit (or the tuning grid) runs once on the merged statistics. The
statistics do not grow with the number of trajectories, so neither does anything that crosses
the network.

>>> from distributed import Client, LocalCluster            # doctest: +SKIP
>>> client = Client(LocalCluster(n_workers=2))               # doctest: +SKIP
>>> fit = ltvkit.dask.cosmic(["a.npz", "b.npz"], lambda_=0.03, client=client)  # doctest: +SKIP

A shard is a dataset file's path (``.npz`` or ``.csv``, read on the worker), a ``Dataset``, an
``(x, u)`` tuple, or a ``dask.delayed`` object that computes one of these.
"""

from __future__ import annotations

import os
from typing import Any, Optional, Sequence

import numpy as np
from dask import compute, delayed

from ._native import Dataset, Fit, LtvkitError, Model, StepStatistics, Tuned, load_dataset

__all__ = ["cosmic", "fit", "loss", "statistics"]


def _name(shard: Any, index: int) -> str:
    return os.fspath(shard) if isinstance(shard, (str, os.PathLike)) else f"#{index}"


def _dataset(shard: Any, index: int) -> Dataset:
    """On a worker: the shard as a Dataset; an error names the shard (its path, else its index)."""
    try:
        if isinstance(shard, (str, os.PathLike)):
            return load_dataset(shard)
        if isinstance(shard, tuple):
            return Dataset(*shard)
        if isinstance(shard, Dataset):
            return shard
        raise LtvkitError(f"expected a path, a Dataset or an (x, u) tuple, got {type(shard).__name__}")
    except Exception as error:
        raise LtvkitError(f"shard {_name(shard, index)}: {error}") from None


def _batch_statistics(batch: list[tuple[int, Any]]) -> tuple[StepStatistics, float]:
    """On a worker: the statistics of a batch of shards, added one shard at a time (so the
    worker holds one shard's data and the statistics)."""
    total, dt = None, None
    for index, shard in batch:
        data = _dataset(shard, index)
        try:
            if total is None:
                total, dt = StepStatistics.from_data(data), data.dt
            else:
                if data.dt != dt:
                    raise LtvkitError(f"sampled at dt = {data.dt}, the shards before it at dt = {dt}")
                total.update(data)
        except Exception as error:
            raise LtvkitError(f"shard {_name(shard, index)}: {error}") from None
    return total, dt


def _merged(*parts: tuple[StepStatistics, float]) -> tuple[StepStatistics, float]:
    """The sum of shards' statistics (a fresh object: the parts are left as they are)."""
    first, dt = parts[0]
    total = StepStatistics(first.n_states, first.n_inputs)
    for stats, shard_dt in parts:
        if shard_dt != dt:
            raise LtvkitError(f"shards sampled at dt = {dt} and dt = {shard_dt}: one system, one dt")
        total.merge(stats)
    return total, dt


def _run(graph: Any, client: Any) -> Any:
    return client.compute(graph).result() if client is not None else compute(graph)[0]


def _workers(client: Any) -> int:
    if client is not None:
        return max(1, sum(client.nthreads().values()))
    return os.cpu_count() or 1


def statistics(
    shards: Sequence[Any],
    *,
    client: Any = None,
    split_every: int = 8,
    shards_per_task: Optional[int] = None,
) -> tuple[StepStatistics, float]:
    """The merged per-step statistics of all shards and their shared sample time.

    Parameters
    ----------
    shards : sequence
        Paths, Datasets, ``(x, u)`` tuples or ``dask.delayed`` objects computing them.
    client : distributed.Client, optional
        Where to run; default the current Dask scheduler (a ``Client`` made earlier, else
        threads in this process).
    split_every : int, default 8
        Fan-in of the tree reduction.
    shards_per_task : int, optional
        Shards one task adds up before its statistics travel (they are as large as the
        horizon, not the trajectory count). Default: about four tasks per worker thread.

    Returns
    -------
    (StepStatistics, float)
        The statistics and dt.
    """
    shards = list(shards)
    if not shards:
        raise LtvkitError("shards: an empty list (no data)")
    if split_every < 2:
        raise LtvkitError(f"split_every: must be at least 2, got {split_every}")
    per_task = shards_per_task or -(-len(shards) // (4 * _workers(client)))
    if per_task < 1:
        raise LtvkitError(f"shards_per_task: must be at least 1, got {per_task}")
    numbered = list(enumerate(shards))
    parts = [delayed(_batch_statistics)(numbered[i:i + per_task]) for i in range(0, len(numbered), per_task)]
    while len(parts) > 1:
        parts = [delayed(_merged)(*parts[i:i + split_every]) for i in range(0, len(parts), split_every)]
    return _run(parts[0], client)


def fit(
    method: str,
    shards: Sequence[Any],
    *,
    tune: Any = None,
    grid: Optional[dict[str, Any]] = None,
    client: Any = None,
    split_every: int = 8,
    shards_per_task: Optional[int] = None,
    **params: Any,
) -> Fit | Tuned:
    """``method`` (one that fits from statistics) on all shards, the statistics reduced on the
    cluster and fitted once.

    Parameters
    ----------
    method : str
        The method's name (``cosmic``, ``lti``).
    shards : sequence
        Paths, Datasets, ``(x, u)`` tuples or ``dask.delayed`` objects computing them.
    tune : Dataset or (x, u) tuple, optional
        Validation data: the hyperparameters are tuned over ``grid`` on the merged statistics.
    grid : dict, optional
        The tuning grid, default the method's (COSMIC: ``{"lambda": {"start", "stop",
        "points"}}`` in log10).
    client : distributed.Client, optional
        Where to run (see :func:`statistics`).
    split_every : int, default 8
        Fan-in of the tree reduction.
    shards_per_task : int, optional
        See :func:`statistics`.
    **params
        The method's hyperparameters, as :func:`ltvkit.fit` takes them; with ``tune``, those
        not swept.

    Returns
    -------
    Fit or Tuned
        The fit, or with ``tune`` the tuning run (as :func:`ltvkit.tune` returns it).
    """
    stats, dt = statistics(shards, client=client, split_every=split_every, shards_per_task=shards_per_task)
    if tune is not None:
        return stats.tune(method, tune, grid=grid, dt=dt, **params)
    if grid is not None:
        raise LtvkitError("grid: only with tune")
    return stats.fit(method, dt=dt, **params)


def cosmic(
    shards: Sequence[Any],
    *,
    lambda_: Any = None,
    tune: Any = None,
    grid: Optional[dict[str, Any]] = None,
    client: Any = None,
    split_every: int = 8,
    shards_per_task: Optional[int] = None,
) -> Fit | Tuned:
    """COSMIC on all shards: :func:`fit` of ``cosmic``, with ``lambda_`` (default 0.1) or λ
    tuned on ``tune``."""
    if tune is not None and lambda_ is not None:
        raise LtvkitError("lambda_: give either lambda_ or tune (which chooses it), not both")
    return fit("cosmic", shards, tune=tune, grid=grid, client=client, split_every=split_every,
               shards_per_task=shards_per_task, lambda_=lambda_)


def _shard_loss(model: Model, shard: Any, index: int) -> np.ndarray:
    data = _dataset(shard, index)
    try:
        return model.loss(data.x, data.u)
    except Exception as error:
        raise LtvkitError(f"shard {_name(shard, index)}: {error}") from None


def loss(model: Model, shards: Sequence[Any], *, client: Any = None) -> np.ndarray:
    """Each trajectory's prediction RMSE (NaN for a diverged rollout) over sharded data, in
    shard order, each shard scored on a worker.

    Parameters
    ----------
    model : Model
        The model to score.
    shards : sequence
        Paths, Datasets, ``(x, u)`` tuples or ``dask.delayed`` objects computing them.
    client : distributed.Client, optional
        Where to run (see :func:`statistics`).

    Returns
    -------
    ndarray
        One loss per trajectory.
    """
    shards = list(shards)
    if not shards:
        raise LtvkitError("shards: an empty list (no data)")
    losses = [delayed(_shard_loss)(model, shard, i) for i, shard in enumerate(shards)]
    return np.concatenate(_run(delayed(list)(losses), client))
