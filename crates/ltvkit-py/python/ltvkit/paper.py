"""The paper's bench: five perturbed and reconfiguring spring-mass-damper plants, their datasets,
the plant-derived baselines, LQR tracking on the true plants, and the whole study.

Scenarios: ``ltv`` (time-varying), ``nl`` (perturbed), ``nld`` (highly perturbed),
``inst-reconfig`` (instantaneous reconfiguration), ``reconfig`` (reconfiguration), as
``ltvkit simulate --help`` lists them. Splits: ``train``, ``validation``, ``test`` and
``ensemble`` (forced and free-response runs for TVERA and TVOKID). ``config`` is None (the defaults), a dict of sections merged over them
(``{"plant": {"dt": 0.005}}``) or the path of a TOML file as ``ltvkit --config`` reads it.
"""

from __future__ import annotations

from typing import Any, Optional

from . import _native
from ._native import Dataset, Model

__all__ = ["baseline", "default_config", "run", "simulate", "track"]


def simulate(scenario: str, split: str, *, seed: Optional[int] = None, config: Any = None,
             trajectories: Optional[int] = None, free: Optional[int] = None) -> Dataset:
    """A dataset split of a scenario, bitwise as ``ltvkit simulate`` writes it.

    ``seed`` defaults to the configuration's (42); ``trajectories`` and ``free`` override the
    split's numbers of forced and free-response runs.
    """
    return _native.paper_simulate(scenario, split, seed=seed, config=config,
                                  trajectories=trajectories, free=free)


def baseline(scenario: str, kind: str, *, config: Any = None) -> Model:
    """A plant-derived model: ``linearization`` (L-LTV) or ``nominal-lti``."""
    return _native.paper_baseline(scenario, kind, config=config)


def track(model: Model, scenario: str, *, seed: Optional[int] = None, config: Any = None) -> dict:
    """The configuration's LQR designed on ``model``, run on the true plant from every initial
    condition, as ``ltvkit track`` runs it.

    Returns
    -------
    dict
        ``stats`` and ``per_run`` (``mean``, ``std``, ``rmse`` of the position error, and
        ``diverged``), the closed-loop ``x`` ``(R, N+1, 2)`` and ``u`` ``(R, N, 1)``, the
        per-run ``error`` arrays and the ``reference`` ``(N+1, 2)``.
    """
    return _native.paper_track(model, scenario, seed=seed, config=config)


def run(out: Optional[str] = None, quick: bool = False, seed: Optional[int] = None,
        config: Any = None, seeds: int = 1) -> dict:
    """The whole study, as ``ltvkit paper`` runs it; with ``out`` the same report directory is
    written there. With ``seeds`` > 1 it runs for ``seed`` and the ``seeds - 1`` after it, as
    ``ltvkit paper --seeds``: the result is the first seed's, plus ``seeds`` and ``over_seeds``
    (every cell's mean and 95 % interval half-width over the seeds, and how often each model was
    the best identified one).

    Returns
    -------
    dict
        The study's results as plain Python data: ``config``, ``quick``, and per scenario the
        models with their tuning grids, test losses, tracking statistics, closed-loop
        responses and COSMIC's λ sweep, and ``explanations``: the experiments that explain
        the differences from the paper (reconfiguration severity, the ``paper-severe`` preset,
        velocity jumps, TVERA's Markov parameters, NLD's disturbance exposure). Values that are
        not finite (a failed fit, a diverged loop) are None.
    """
    return _native.paper_run(out=None if out is None else str(out), quick=quick, seed=seed,
                             config=config, seeds=seeds)


def default_config() -> dict:
    """The study's default configuration."""
    return _native.paper_default_config()
