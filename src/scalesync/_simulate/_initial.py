"""Initial conditions: the stated default distribution."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ["draw_entries"]


def draw_entries(
    rng: np.random.Generator, shape: tuple[int, ...], size: Sequence[float]
) -> NDArray[np.float64]:
    """Entries ``s · U(lo, hi)`` with a random sign ``s``: "entries of size lo–hi".

    The default of :func:`scalesync.simulate` is ``size=(1, 10)`` for every agent state,
    the exosystem state and every controller state.
    """
    lo, hi = (float(v) for v in size)
    if not (0 <= lo <= hi) or not np.isfinite(hi):
        raise ValueError(f"`ic_size` must be (lo, hi) with 0 <= lo <= hi < inf; got {size!r}")
    magnitude = rng.uniform(lo, hi, size=shape)
    sign = rng.choice(np.array([-1.0, 1.0]), size=shape)
    return magnitude * sign
