"""The standard saturation ``σ(v)_k = sgn(v_k) min(level_k, |v_k|)``."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["saturate"]


def saturate(v: ArrayLike, level: ArrayLike = 1.0) -> NDArray[np.float64]:
    """Componentwise saturation; ``level`` is a scalar or one level per input (last axis).

    >>> saturate([-3.0, 0.5, 2.0]).tolist()
    [-1.0, 0.5, 1.0]
    """
    lv = np.asarray(level, dtype=np.float64)
    return np.clip(np.asarray(v, dtype=np.float64), -lv, lv)
