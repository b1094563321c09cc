"""The standard saturation ``σ(v)_k = sgn(v_k) min(level_k, |v_k|)``."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._errors import DimensionError

__all__ = ["saturate", "saturation_levels"]


def saturate(v: ArrayLike, level: ArrayLike = 1.0) -> NDArray[np.float64]:
    """Componentwise saturation; ``level`` is a scalar or one level per input (last axis).

    >>> saturate([-3.0, 0.5, 2.0]).tolist()
    [-1.0, 0.5, 1.0]
    """
    lv = np.asarray(level, dtype=np.float64)
    return np.clip(np.asarray(v, dtype=np.float64), -lv, lv)


def saturation_levels(saturation: float | ArrayLike, m: int) -> NDArray[np.float64]:
    """One level per input from ``saturation`` (a scalar or ``m`` values), checked."""
    raw = np.asarray(saturation)
    if raw.dtype.kind not in "iuf":
        raise ValueError(f"`saturation` must be a number or one per input; got {saturation!r}")
    arr = raw.astype(np.float64)
    try:
        level = np.broadcast_to(arr, (m,)).copy()
    except ValueError:
        raise DimensionError(
            f"`saturation` must be one level or one per input ({m}); got shape {arr.shape}"
        ) from None
    if not np.all(np.isfinite(level)) or np.any(level <= 0):
        raise ValueError(f"`saturation` levels must be finite and > 0; got {level}")
    return level
