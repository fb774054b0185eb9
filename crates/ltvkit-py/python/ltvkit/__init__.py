"""ltvkit: identify linear time-varying (LTV) models from trajectory data, and design LQR on them.

Data are time first, as in ltvkit's .npz files: states ``x`` as ``(L, N+1, p)``, ``(N+1, p)`` or
a list of ``(N_l+1, p)`` arrays; inputs ``u`` as ``(L, N, q)``, ``(N, q)`` or a list. Every
method returns a :class:`Fit`: the :class:`Model` and the method's diagnostics. Bad input raises
:class:`LtvkitError`, whose message names the argument, trajectory, step or field at fault.

>>> import numpy as np, ltvkit
>>> rng = np.random.default_rng(0)
>>> a, b = np.array([[1.0, 0.1], [-0.1, 0.98]]), np.array([[0.0], [0.1]])
>>> u = rng.standard_normal((8, 200, 1))
>>> x = np.zeros((8, 201, 2)); x[:, 0] = rng.standard_normal((8, 2))
>>> for k in range(200):
...     x[:, k + 1] = x[:, k] @ a.T + u[:, k] @ b.T
>>> fit = ltvkit.cosmic(x, u, lambda_=1e-3, dt=0.1)
>>> bool(np.abs(fit.model.a - a).max() < 1e-6)
True
"""

from __future__ import annotations

from typing import Any, Optional

from . import _native
from ._native import (
    CosmicIoFit,
    CosmicStats,
    CosmicUncertainty,
    Dataset,
    Fit,
    Lqr,
    LtvkitError,
    Model,
    Tuned,
    load_dataset,
    load_model,
    lqr,
)
from . import paper, sid

__all__ = [
    "CosmicIoFit",
    "CosmicStats",
    "CosmicUncertainty",
    "Dataset",
    "Fit",
    "Lqr",
    "LtvkitError",
    "Model",
    "Tuned",
    "cosmic",
    "cosmic_io",
    "default_grid",
    "default_params",
    "load_dataset",
    "load_model",
    "lqr",
    "lti",
    "methods",
    "paper",
    "sid",
    "tune",
    "tv",
    "tvera",
    "tvokid",
]


def cosmic(
    x: Any,
    u: Any = None,
    *,
    lambda_: Any = None,
    dt: Optional[float] = None,
    uncertainty: bool = False,
    noise_cov: Any = None,
    covariance_mode: str = "diagonal",
    grid: Optional[dict[str, Any]] = None,
) -> Fit:
    """COSMIC: the closed-form smooth LTV fit of many trajectories.

    Minimizes ``1/(2N) sum_k sum_l ||C(k)' v_l(k) - x_l(k+1)||^2
    + 1/2 sum_k lambda_k ||C(k) - C(k-1)||_F^2`` with ``v = [x; u]`` and ``C(k) = [A(k)'; B(k)']``.

    Parameters
    ----------
    x, u : array_like or list of array_like
        The trajectories (see the module docs), or a :class:`Dataset` as ``x``.
    lambda_ : float, array_like or "auto", optional
        Smoothness weight: a float, or ``N-1`` per-step weights. Default 0.1. ``"auto"``: the
        corner of the L-curve over ``grid`` (no validation data needed); the curve is in
        ``diagnostics["l_curve"]`` (``lambda``, ``fidelity``, ``variation``, ``curvature``,
        ``corner``).
    dt : float, optional
        Sample time of array data (default 1); a :class:`Dataset` has its own.
    uncertainty : bool, default False
        Also the posterior uncertainty (``Fit.uncertainty``: ``a_std``, ``b_std``, the row
        covariances, the noise covariance and its degrees of freedom).
    noise_cov : float, array_like or None
        A known noise covariance: a scalar (times the identity), the ``p`` variances or a
        ``(p, p)`` matrix; implies ``uncertainty``. Default: estimated from the residuals.
    covariance_mode : {"diagonal", "full", "isotropic"}
        Structure of the estimated noise covariance.
    grid : dict, optional
        The L-curve grid of ``lambda_="auto"``: ``{"start": -6, "stop": 6, "points": 49}``
        (log10 bounds), the default.

    Returns
    -------
    Fit
        The model; ``diagnostics["cost"]`` holds the fidelity, regularizer, penalty and total.
    """
    if isinstance(lambda_, str) and lambda_ == "auto":
        if uncertainty or noise_cov is not None:
            raise LtvkitError("lambda_: 'auto' and uncertainty: choose lambda_ first, then ask for the uncertainty at it")
        return _native.cosmic_l_curve(x, u, dt=dt, grid=grid)
    if grid is not None:
        raise LtvkitError("grid: only with lambda_='auto' (ltvkit.tune takes a validation grid)")
    if uncertainty or noise_cov is not None:
        return _native.cosmic_uncertainty(
            x, u, dt=dt, lambda_=lambda_, noise_cov=noise_cov, covariance_mode=covariance_mode
        )
    return _native.fit("cosmic", x, u, dt=dt, lambda_=lambda_)


def cosmic_io(
    y: Any,
    u: Any,
    h: Any,
    *,
    lambda_: Any = None,
    noise_cov: Any = None,
    tolerance: Optional[float] = None,
    max_iterations: Optional[int] = None,
    dt: float = 1.0,
) -> CosmicIoFit:
    """Output-COSMIC: an LTV model from partial observations ``y(k) = h x(k)`` with a known h.

    Minimizes ``J = sum ||y - h x||^2_{R^-1} + sum ||x(k+1) - A(k) x(k) - B(k) u(k)||^2
    + sum_k lambda_k ||C(k+1) - C(k)||_F^2`` over the states and the dynamics. When h has full
    column rank the states are the weighted least squares of y and one COSMIC fit follows;
    otherwise a constant model realized from the input-output frequency response starts an
    alternation of an RTS smoother (states) and COSMIC (dynamics) until J settles.

    Parameters
    ----------
    y : array_like or list of array_like
        Outputs, ``(L, N+1, ny)``, ``(N+1, ny)`` or a list of ``(N_l+1, ny)`` arrays.
    u : array_like or list of array_like
        Inputs, ``(L, N, q)``, ``(N, q)`` or a list of ``(N_l, q)`` arrays.
    h : array_like, shape (ny, n)
        The observation matrix; its columns set the number of states n.
    lambda_ : float or array_like, optional
        Smoothness weight (as in :func:`cosmic`). Default 0.1.
    noise_cov : float, array_like or None
        The measurement noise covariance R: a scalar (times the identity), the ``ny``
        variances or a ``(ny, ny)`` matrix. Default: the identity.
    tolerance : float, optional
        The alternation stops when J changes by less than this relative to ``max(J, 1)``
        (default 1e-6).
    max_iterations : int, optional
        Cap on the alternation (default 50); ``status`` says whether it was reached.
    dt : float, default 1.0
        Sample time.

    Returns
    -------
    CosmicIoFit
        The model, the estimated states, J per iteration and the status.
    """
    return _native.cosmic_io(
        y, u, h, lambda_=lambda_, noise_cov=noise_cov, tolerance=tolerance,
        max_iterations=max_iterations, dt=dt,
    )


def tv(x: Any, u: Any = None, *, lambda_: Optional[float] = None, dt: Optional[float] = None, **settings: Any) -> Fit:
    """LTVModels: total-variation regularized LTV fit (piecewise-constant dynamics) by ADMM.

    Parameters
    ----------
    x, u : array_like or list of array_like
        The trajectories, or a :class:`Dataset` as ``x``.
    lambda_ : float, optional
        Total-variation weight.
    dt : float, optional
        Sample time of array data (default 1); a :class:`Dataset` has its own.
    **settings
        The solver's settings by their command-line names: ``order`` (``"first"`` or
        ``"second"``), ``alpha``, ``eps_abs``, ``eps_rel``, ``max_iter``, ``rho``,
        ``adaptive_rho``, ``adapt_interval``, ``anderson``, ``refit`` (a dict with
        ``threshold`` and ``window``, or None).

    Returns
    -------
    Fit
        ``diagnostics`` holds the status, iterations, residuals and change points.
    """
    return _native.fit("tv", x, u, dt=dt, lambda_=lambda_, **settings)


def tvera(x: Any, u: Any = None, free: Any = None, *, dt: Optional[float] = None, **settings: Any) -> Fit:
    """TVERA: the time-varying eigensystem realization from free responses and Markov parameters.

    Parameters
    ----------
    x, u : array_like or list of array_like
        The trajectories, or a :class:`Dataset` as ``x``.
    free : sequence of bool
        Which trajectories are free responses (``u = 0`` from random initial states).
    dt : float, optional
        Sample time of array data (default 1); a :class:`Dataset` has its own.
    **settings
        ``future_steps``, ``past_steps`` (Hankel block rows and columns, default 15),
        ``order`` (default the number of states), ``window``.

    Returns
    -------
    Fit
        ``diagnostics`` holds the realized order and the Hankel singular values.
    """
    return _native.fit("tvera", x, u, free, dt=dt, **settings)


def tvokid(x: Any, u: Any = None, free: Any = None, *, dt: Optional[float] = None, **settings: Any) -> Fit:
    """TVOKID/TVERA: Markov parameters from an observer (TVOKID), realized by TVERA.

    Parameters
    ----------
    x, u : array_like or list of array_like
        The trajectories, or a :class:`Dataset` as ``x``.
    free : sequence of bool
        Which trajectories are free responses.
    dt : float, optional
        Sample time of array data (default 1); a :class:`Dataset` has its own.
    **settings
        ``observer_order`` (default 2), ``future_steps``, ``past_steps`` (default 20),
        ``order``.
    """
    return _native.fit("tvokid", x, u, free, dt=dt, **settings)


def lti(x: Any, u: Any = None, *, dt: Optional[float] = None, **settings: Any) -> Fit:
    """Time-invariant least squares: one ``(A, B)`` for all steps, repeated over the horizon.

    ``settings``: ``ridge`` (default 0), a weight on ``||C||_F^2``.
    """
    return _native.fit("lti", x, u, dt=dt, **settings)


def tune(method: str, train: Any, validation: Any, *, grid: Optional[dict] = None, dt: Optional[float] = None, **settings: Any) -> Tuned:
    """Tunes a method's hyperparameters by the prediction loss on validation data.

    The same code as ``ltvkit identify --tune`` and the paper's study: COSMIC solves every
    λ on one set of statistics, LTVModels warm-starts along λ, TVOKID sweeps its joint grid.

    Parameters
    ----------
    method : str
        ``cosmic``, ``tv``, ``tvera``, ``tvokid`` or ``lti``.
    train, validation : Dataset or tuple
        ``(x, u)`` or ``(x, u, free)`` tuples, or :class:`Dataset` objects.
    grid : dict, optional
        The swept values, e.g. ``{"lambda": {"start": -6, "stop": 6, "points": 25}}``; default
        :func:`default_grid`.
    dt : float, optional
        Sample time of array data (default 1); a :class:`Dataset` has its own.
        Sample time of tuple data.
    **settings
        Hyperparameters that are not swept, as for the method's function.

    Returns
    -------
    Tuned
        ``best`` (a :class:`Fit`), ``best_index``, ``points``, and ``edge``: which chosen
        value lies on an edge of the grid, if one does (widen the grid then).
    """
    return _native.tune(method, train, validation, grid=grid, dt=dt, **settings)


def methods() -> list[str]:
    """The methods' names."""
    return _native.methods()


def default_params(method: str) -> dict:
    """A method's default hyperparameters, every field (they work without tuning)."""
    return _native.default_params(method)


def default_grid(method: str) -> dict:
    """A method's default tuning grid."""
    return _native.default_grid(method)
