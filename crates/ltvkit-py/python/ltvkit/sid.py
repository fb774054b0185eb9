"""Converters to and from the sid toolbox's layout, so that sid users switch in one line.

sid stores data as ``(N+1, p, L)`` states and ``(N, q, L)`` inputs, and models as ``(p, p, N)``
and ``(p, q, N)`` arrays; ltvkit is time first: ``(L, N+1, p)``, ``(L, N, q)``, ``(N, p, p)``.
"""

from __future__ import annotations

from typing import Any, Tuple

import numpy as np

from ._native import LtvkitError, Model

__all__ = ["from_sid_data", "from_sid_model", "to_sid_data", "to_sid_model"]


def _data_axes(array: Any, name: str) -> np.ndarray:
    array = np.asarray(array)
    if array.ndim == 2:
        return array
    if array.ndim == 3:
        return np.moveaxis(array, 2, 0)
    raise LtvkitError(f"{name}: expected sid's (steps, n) or (steps, n, L), got shape {array.shape}")


def from_sid_data(x: Any, u: Any) -> Tuple[np.ndarray, np.ndarray]:
    """sid's ``x`` ``(N+1, p, L)`` and ``u`` ``(N, q, L)`` as ltvkit's ``(L, N+1, p)``, ``(L, N, q)``
    (2-D arrays, one trajectory, are the same in both)."""
    return _data_axes(x, "x"), _data_axes(u, "u")


def to_sid_data(x: Any, u: Any) -> Tuple[np.ndarray, np.ndarray]:
    """ltvkit's ``(L, N+1, p)``, ``(L, N, q)`` as sid's ``(N+1, p, L)``, ``(N, q, L)``."""
    x, u = np.asarray(x), np.asarray(u)
    return (np.moveaxis(x, 0, 2) if x.ndim == 3 else x), (np.moveaxis(u, 0, 2) if u.ndim == 3 else u)


def _step_last(array: Any, name: str) -> np.ndarray:
    array = np.asarray(array)
    if array.ndim != 3:
        raise LtvkitError(f"{name}: expected sid's (rows, cols, N), got shape {array.shape}")
    return np.moveaxis(array, 2, 0)


def from_sid_model(a: Any, b: Any, dt: float = 1.0) -> Model:
    """sid's ``A`` ``(p, p, N)`` and ``B`` ``(p, q, N)`` as a :class:`Model`."""
    return Model(_step_last(a, "a"), _step_last(b, "b"), dt)


def to_sid_model(model: Model) -> Tuple[np.ndarray, np.ndarray]:
    """A :class:`Model` as sid's ``A`` ``(p, p, N)`` and ``B`` ``(p, q, N)``."""
    return np.moveaxis(model.a, 0, 2), np.moveaxis(model.b, 0, 2)
