"""Input checking shared by the public constructors."""

from __future__ import annotations

from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from ._errors import DimensionError

__all__ = ["as_count", "as_matrix", "as_positive_float"]


def as_matrix(value: Any, name: str) -> NDArray[np.float64]:
    """Return ``value`` as a 2-D, real, finite float64 array, or raise naming ``name``.

    A 1-D input is refused rather than guessed into a row or a column.
    """
    try:
        arr = np.asarray(value)
    except Exception as exc:  # pragma: no cover - numpy raises for ragged input
        raise ValueError(f"`{name}` could not be converted to an array: {exc}") from exc
    if arr.dtype == object:
        raise ValueError(f"`{name}` must be a numeric matrix; got a ragged or object array")
    if np.iscomplexobj(arr):
        if np.any(np.imag(arr) != 0):
            raise ValueError(
                f"`{name}` has complex entries; agent models are real: pass a real matrix"
            )
        arr = np.real(arr)
    if arr.dtype.kind not in "biuf":
        raise ValueError(f"`{name}` must be numeric; got dtype {arr.dtype}")
    if arr.ndim != 2:
        raise DimensionError(
            f"`{name}` must be a 2-D array; got {arr.ndim} dimension(s) with shape {arr.shape}"
            " (write a column as [[b1], [b2]] and a row as [[c1, c2]])"
        )
    if arr.size == 0:
        raise DimensionError(f"`{name}` is empty (shape {arr.shape})")
    arr = arr.astype(np.float64)
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(
            f"`{name}` has a non-finite entry (NaN or inf) at index {tuple(int(i) for i in bad)}"
        )
    return arr


def as_positive_float(value: Any, name: str) -> float:
    """Return ``value`` as a finite float > 0, or raise a ``ValueError`` naming ``name``.

    Text and booleans are refused, not converted: ``"50"`` or ``True`` for a number is a
    mistake to report, not to guess at.
    """
    if isinstance(value, str | bytes | bool | np.bool_):
        raise ValueError(f"`{name}` must be a positive number; got {value!r}")
    try:
        out = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"`{name}` must be a positive number; got {value!r}") from exc
    if not np.isfinite(out) or out <= 0:
        raise ValueError(f"`{name}` must be a finite number > 0; got {value!r}")
    return out


def as_count(value: Any, name: str, minimum: int = 1) -> int:
    """Return ``value`` as an int ``>= minimum`` (not a bool or a float), or raise a
    ``ValueError`` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        what = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
        raise ValueError(f"`{name}` must be {what}; got {value!r}")
    return int(value)


T = TypeVar("T")


def check_option(value: Any, kind: type[T], name: str, example: str) -> T | None:
    """``value``: None or an instance of the option class ``kind``, else a TypeError that
    names ``name`` and shows ``example`` (how to make one)."""
    if value is None or isinstance(value, kind):
        return value
    raise TypeError(
        f"`{name}` must be a scalesync.{kind.__name__}; got {type(value).__name__}: pass "
        f"{name}={example}"
    )
