"""Converters to and from the sid toolbox's layout, so that sid users switch in one line.

sid stores data as ``(N+1, p, L)`` states and ``(N, q, L)`` inputs, and models as ``(p, p, N)``
and ``(p, q, N)`` arrays; ltvkit is time first: ``(L, N+1, p)``, ``(L, N, q)``, ``(N, p, p)``.
"""

from __future__ import annotations

from typing import Any, Tuple

import numpy as np

from ._native import LtvkitError, Model

__all__ = ["from_sid_data", "from_sid_model", "to_sid_data", "to_sid_model"]


def _moved(array: Any, name: str, source: int, destination: int, layout: str) -> np.ndarray:
    """`array` with its trajectory axis moved (2-D arrays, one trajectory, are the same in both
    layouts)."""
    try:
        array = np.asarray(array)
    except ValueError as e:
        raise LtvkitError(f"{name}: not an array ({e})") from None
    if array.ndim == 2:
        return array
    if array.ndim == 3:
        return np.moveaxis(array, source, destination)
    raise LtvkitError(f"{name}: expected {layout}, got shape {array.shape}")


def from_sid_data(x: Any, u: Any) -> Tuple[np.ndarray, np.ndarray]:
    """sid's ``x`` ``(N+1, p, L)`` and ``u`` ``(N, q, L)`` as ltvkit's ``(L, N+1, p)``, ``(L, N, q)``
    (2-D arrays, one trajectory, are the same in both)."""
    layout = "sid's (steps, n) or (steps, n, L)"
    return _moved(x, "x", 2, 0, layout), _moved(u, "u", 2, 0, layout)


def to_sid_data(x: Any, u: Any) -> Tuple[np.ndarray, np.ndarray]:
    """ltvkit's ``(L, N+1, p)``, ``(L, N, q)`` as sid's ``(N+1, p, L)``, ``(N, q, L)``."""
    layout = "ltvkit's (steps, n) or (L, steps, n)"
    return _moved(x, "x", 0, 2, layout), _moved(u, "u", 0, 2, layout)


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
