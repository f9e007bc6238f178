"""Input validation shared by the tasks and the stack: clear ValueErrors that name the bad field."""

from __future__ import annotations

import math

import numpy as np


def finite_vector(field: str, value: object, size: int) -> np.ndarray:
    """``value`` as a float array of shape (size,), finite.

    Raises:
        ValueError: naming ``field``, for a wrong shape or a NaN/inf entry.
    """
    arr = np.asarray(value, dtype=float)
    if arr.shape != (size,):
        if arr.ndim == 0 and size == 1:
            arr = arr.reshape(1)
        else:
            raise ValueError(f"{field} must have shape ({size},), got shape {arr.shape}")
    # One dot product instead of isfinite().all(): NaN and inf propagate (a norm beyond 1e154 is refused too).
    if not math.isfinite(arr.dot(arr)):
        raise ValueError(f"{field} must be finite, got {one_line(arr)}")
    return arr


def gain_vector(field: str, value: object, size: int) -> np.ndarray:
    """A non-negative gain, scalar (broadcast) or one value per row, as a float array of shape (size,).

    Raises:
        ValueError: naming ``field``, for a wrong shape, a negative or a non-finite value.
    """
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(size, float(arr))
    arr = finite_vector(field, arr, size)
    if (arr < 0.0).any():
        raise ValueError(f"{field} must be non-negative, got {one_line(arr)}")
    return arr


def positive(field: str, value: object) -> float:
    """A positive finite float.

    Raises:
        ValueError: naming ``field``.
    """
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{field} must be a positive number, got {value!r}") from None
    if not (np.isfinite(x) and x > 0.0):
        raise ValueError(f"{field} must be a positive finite number, got {value!r}")
    return x


def one_line(arr: np.ndarray) -> str:
    """The array on one line (numpy wraps a long array's repr at 75 characters), at most 12 entries shown."""
    return np.array2string(arr, max_line_width=10**9, threshold=12, edgeitems=3)
