"""The options of a run: their checks, and the frozen object that carries them to an engine.

Each check runs before any work, names the argument and says how to fix it;
:class:`RunOptions` is what :func:`simulate` hands the engine once every option is checked
and every default filled in.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._memory import require_memory
from .._validation import as_count, as_positive_float
from ._delay import ResolvedDelay
from ._sampling import ResolvedSampling

__all__ = [
    "LARGEST_STATE",
    "RunOptions",
    "check_ic_size",
    "check_initial_magnitude",
    "check_level",
    "check_max_points",
    "check_progress",
    "check_rtol",
    "check_seed",
    "check_t_eval",
    "check_until",
    "require_run_memory",
]

#: Largest initial entry accepted: the synchronization error ``||x_i - x_r||`` of larger
#: states overflows float64 (its squares pass 1e308).
LARGEST_STATE = 1e150
#: Smallest relative tolerance: below about 100 machine epsilons a step's error estimate is
#: rounding, and no step size satisfies it (SciPy raises such values to this).
SMALLEST_RTOL = 100 * float(np.finfo(float).eps)


@dataclass(frozen=True, eq=False)
class RunOptions:
    """The checked options of one run, every default filled in (see :func:`simulate`).

    Attributes
    ----------
    t_final : float
    method : str
        One of the engine's registered methods.
    rtol, atol : float
    t_eval : ndarray or None
        Record times; None: the accepted steps, at most ``max_points`` of them.
    max_points : int
    until : float or None
        The relative synchronization error at which the run stops.
    max_steps : int or None
    max_wall_time : float or None
    threads : int
    progress : bool
    sampling : ResolvedSampling or None
        The agents' clocks of a sampled-data run (methods with the ``sampling``
        capability); None: continuous-time controllers.
    delay : ResolvedDelay or None
        The input and communication delays of a delayed run (methods with the ``delay``
        capability); None: no delays.
    """

    t_final: float
    method: str
    rtol: float
    atol: float
    t_eval: NDArray[np.float64] | None = None
    max_points: int = 4000
    until: float | None = None
    max_steps: int | None = None
    max_wall_time: float | None = None
    threads: int = 1
    progress: bool = False
    sampling: ResolvedSampling | None = None
    delay: ResolvedDelay | None = None


def check_level(level: Any, name: str) -> float:
    """A relative synchronization error level in (0, 1)."""
    value = as_positive_float(level, name)
    if value >= 1:
        raise ValueError(
            f"`{name}` is a relative synchronization error (1 at t = 0) and must lie in "
            f"(0, 1); got {level!r}: pass e.g. 1e-3"
        )
    return value


def check_until(until: Any) -> float | None:
    """``until``: a relative error level in (0, 1), or None."""
    return None if until is None else check_level(until, "until")


def check_rtol(rtol: Any) -> float | None:
    """``rtol``: in ``[100 eps, 1)``, or None for the engine's default."""
    if rtol is None:
        return None
    value = as_positive_float(rtol, "rtol")
    if not SMALLEST_RTOL <= value < 1:
        raise ValueError(
            f"`rtol` must lie in [{SMALLEST_RTOL:.1e}, 1) (a relative tolerance, at least 100 "
            f"machine epsilons); got {rtol!r}"
        )
    return value


def check_t_eval(t_eval: ArrayLike | None, t_final: float) -> NDArray[np.float64] | None:
    """``t_eval``: a non-empty, 1-D, finite, increasing array of times in ``[0, t_final]``."""
    if t_eval is None:
        return None
    try:
        arr = np.asarray(t_eval, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"`t_eval` must be an array of times; got {t_eval!r}") from exc
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"`t_eval` must be a non-empty 1-D array of times; got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("`t_eval` has NaN or infinite times")
    if np.any(np.diff(arr) <= 0):
        k = int(np.nonzero(np.diff(arr) <= 0)[0][0])
        raise ValueError(
            f"`t_eval` must be strictly increasing; t_eval[{k + 1}] = {arr[k + 1]:g} follows "
            f"t_eval[{k}] = {arr[k]:g}: pass np.unique(t_eval)"
        )
    if arr[0] < 0 or arr[-1] > t_final:
        raise ValueError(
            f"`t_eval` must lie in [0, t_final] = [0, {t_final:g}]; got times from "
            f"{arr[0]:g} to {arr[-1]:g}: drop those outside or raise `t_final`"
        )
    return arr


def check_max_points(value: Any) -> int:
    """``max_points``: an int >= 2."""
    return as_count(value, "max_points", 2)


def check_ic_size(value: Any) -> tuple[float, float]:
    """``ic_size``: ``(lo, hi)`` with ``0 <= lo <= hi``, ``hi > 0`` and ``hi`` finite."""
    try:
        if isinstance(value, str) or any(isinstance(v, str | bool) for v in value):
            raise TypeError("text")
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"`ic_size` must be two numbers (lo, hi), entries of size lo-hi; got {value!r}"
        ) from exc
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo <= hi and hi > 0):
        raise ValueError(
            f"`ic_size` must be (lo, hi) with 0 <= lo <= hi, hi > 0, both finite; got {value!r}"
        )
    if hi > LARGEST_STATE:
        raise ValueError(
            f"`ic_size` hi = {hi:g} is beyond {LARGEST_STATE:g}, where the synchronization "
            "error overflows float64: use smaller entries (other units)"
        )
    return lo, hi


def check_seed(seed: Any) -> Any:
    """``seed``: None, a non-negative int or a ``SeedSequence``."""
    if seed is None or isinstance(seed, np.random.SeedSequence):
        return seed
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise TypeError(
            f"`seed` must be a non-negative int or a numpy SeedSequence; got {seed!r} "
            "(a Generator cannot be recorded in the result: pass the int it came from)"
        )
    return int(seed)


def check_progress(progress: Any) -> bool:
    """``progress``: a bool."""
    if not isinstance(progress, bool | np.bool_):
        raise TypeError(f"`progress` must be True or False; got {progress!r}")
    return bool(progress)


def check_initial_magnitude(arrays: Sequence[tuple[str, NDArray[np.float64]]]) -> None:
    """Refuse initial states whose synchronization error overflows float64."""
    for name, arr in arrays:
        biggest = float(np.abs(arr).max()) if arr.size else 0.0
        if biggest > LARGEST_STATE:
            raise ValueError(
                f"`{name}` has an entry of size {biggest:.3g}, beyond {LARGEST_STATE:g}: the "
                "synchronization error of such states overflows float64. Rescale the states "
                "(other units)"
            )


def require_run_memory(
    *, n_agents: int, n_states: int, n_records: int, n_edges: int, what: str
) -> None:
    """Refuse a run whose arrays cannot fit in memory.

    The estimate counts 8 bytes per number: about 16 copies of the state (the stages and
    scratch of the integrators and the error-coordinate rows), the records three times
    (error rows, full states, inputs) and the network (CSR matrices and their permuted
    copies).
    """
    state = n_agents * n_states
    needed = 8.0 * (16 * state + 3 * n_records * state) + 48.0 * (n_edges + n_agents)
    require_memory(
        needed,
        what=what,
        fix="use fewer agents, fewer records (`t_eval` or `max_points`), or a larger machine",
    )
