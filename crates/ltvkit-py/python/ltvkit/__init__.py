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
    CosmicUncertainty,
    Dataset,
    Fit,
    Lqr,
    LtvkitError,
    Model,
    StepStatistics,
    Tuned,
    load_dataset,
    load_model,
    lqr,
)
from . import paper, sid

#: The statistics class under its first name.
CosmicStats = StepStatistics

__all__ = [
    "CosmicIoFit",
    "CosmicStats",
    "CosmicUncertainty",
    "Dataset",
    "Fit",
    "Lqr",
    "LtvkitError",
    "Model",
    "StepStatistics",
    "Tuned",
    "cosmic_io",
    "default_grid",
    "default_params",
    "fit",
    "load_dataset",
    "load_model",
    "lqr",
    "methods",
    "paper",
    "sid",
    "tune",
]


def fit(
    method: str,
    x: Any,
    u: Any = None,
    free: Any = None,
    *,
    dt: Optional[float] = None,
    uncertainty: bool = False,
    noise_cov: Any = None,
    covariance_mode: Optional[str] = None,
    grid: Optional[dict[str, Any]] = None,
    **params: Any,
) -> Fit:
    """Fits ``method`` (one of :func:`methods`) on trajectory data; each method is also a
    function of its own name (``ltvkit.cosmic(x, u, lambda_=0.1)``).

    Parameters
    ----------
    method : str
        The method's name.
    x, u : array_like or list of array_like
        The trajectories (see the module docs), or a :class:`Dataset` as ``x``.
    free : sequence of bool, optional
        Which trajectories are free responses (``u = 0`` from random initial states), for the
        methods that use them (TVERA, TVOKID).
    dt : float, optional
        Sample time of array data (default 1); a :class:`Dataset` has its own.
    uncertainty : bool, default False
        Also the posterior uncertainty of the model's entries (``Fit.uncertainty``), for the
        methods that give one (COSMIC).
    noise_cov : float, array_like or None
        A known noise covariance for the uncertainty: a scalar (times the identity), the ``p``
        variances or a ``(p, p)`` matrix; implies ``uncertainty``. Default: estimated from the
        one-step residuals.
    covariance_mode : {"diagonal", "full", "isotropic"}, optional
        Structure of the estimated noise covariance (implies ``uncertainty``).
    grid : dict, optional
        With ``lambda_="auto"``: the grid of the L-curve, in the form of the method's tuning
        grid (``{"lambda": {"start": -6, "stop": 6, "points": 49}}``, the default for COSMIC).
    **params
        The method's hyperparameters by their names (``lambda_`` for ``lambda``), as
        :func:`default_params` lists them. ``lambda_="auto"``: λ at the corner of the L-curve,
        no validation data needed (the curve is in ``diagnostics["l_curve"]``).

    Returns
    -------
    Fit
        The model, the hyperparameters, and the method's diagnostics.
    """
    return _native.fit(method, x, u, free, dt=dt, uncertainty=uncertainty, noise_cov=noise_cov,
                       covariance_mode=covariance_mode, grid=grid, **params)


def _method_function(name: str) -> Any:
    """``ltvkit.<name>``: :func:`fit` of that method."""

    def method(x: Any, u: Any = None, free: Any = None, **kwargs: Any) -> Fit:
        return fit(name, x, u, free, **kwargs)

    method.__name__ = method.__qualname__ = name
    defaults = ", ".join(f"{k}={v!r}" for k, v in _native.default_params(name).items())
    method.__doc__ = (
        f"{_native.method_summary(name)}.\n\n"
        f"``ltvkit.fit({name!r}, x, u, free, **kwargs)``.\n\n"
        "Parameters\n----------\n"
        "x, u, free, **kwargs\n"
        "    As :func:`fit` takes them. The hyperparameters and their defaults: "
        f"{defaults or 'none'}; the default tuning grid: {_native.default_grid(name)!r}.\n\n"
        "Returns\n-------\nFit\n    The model and the method's diagnostics.\n"
    )
    return method


# A method with a function of its own below (cosmic_io, which returns the estimated states)
# keeps it; every other method's function is made here.
for _name in _native.methods():
    globals()[_name] = _method_function(_name)
    if _name not in __all__:
        __all__.append(_name)
del _name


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


def tune(method: str, train: Any, validation: Any, *, grid: Optional[dict] = None, dt: Optional[float] = None, **settings: Any) -> Tuned:
    """Tunes a method's hyperparameters by the prediction loss on validation data.

    The same code as ``ltvkit identify --tune`` and the paper's study: COSMIC solves every
    λ on one set of statistics, LTVModels warm-starts along λ, TVOKID sweeps its joint grid.

    Parameters
    ----------
    method : str
        One of :func:`methods`.
    train, validation : Dataset or tuple
        ``(x, u)`` or ``(x, u, free)`` tuples, or :class:`Dataset` objects.
    grid : dict, optional
        The swept values, e.g. ``{"lambda": {"start": -6, "stop": 6, "points": 25}}``; default
        :func:`default_grid`.
    dt : float, optional
        Sample time of tuple data (default 1); a :class:`Dataset` has its own.
    **settings
        Hyperparameters that are not swept, as for :func:`fit`.

    Returns
    -------
    Tuned
        ``best`` (a :class:`Fit`), ``best_index``, ``points``, and ``edge``: which chosen
        value lies on an edge of the grid, if one does (widen the grid then).
    """
    return _native.tune(method, train, validation, grid=grid, dt=dt, **settings)


def methods() -> list[str]:
    """The methods' names (each is also a function of the package: ``ltvkit.cosmic``)."""
    return _native.methods()


def default_params(method: str) -> dict:
    """A method's default hyperparameters, every field (they work without tuning)."""
    return _native.default_params(method)


def default_grid(method: str) -> dict:
    """A method's default tuning grid."""
    return _native.default_grid(method)
