"""What every engine returns: one status vocabulary, one divergence rule, one event locator.

Every engine ends a run with one :class:`Status`; its message is written by
:func:`status_message` alone. A run *diverges* when an entry of the integrated state is NaN
or infinite, or its largest entry passes :data:`DIVERGENCE` times ``1 + max |initial
entry|`` (:func:`divergence_bound`, checked after every accepted step, in the engine's own
coordinates: error coordinates for the compiled and JAX engines, the states themselves for
SciPy's; the coordinates differ by a fixed linear map, so at twelve orders of magnitude they
agree on which runs diverge).

The ``until`` event is located on the last step's interpolant: sampled at every eighth of
the step (:data:`EVENT_SCAN`) for the first sample at or below the level, then refined by
the Illinois variant of regula falsi (:func:`locate`): the fraction ``x`` of the step it
returns is within :data:`EVENT_TOL` of the crossing of the interpolant, and the error
there is at or below the level (the returned point is the end of the bracket where it
is). The interpolant
itself is as accurate as the integration (its dense output), so the event time is as
accurate as the trajectory. The compiled engine runs the same functions (:data:`KERNEL_FUNCTIONS`),
compiled into its kernel module.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "DIVERGENCE",
    "EVENT_SCAN",
    "EVENT_TOL",
    "KERNEL_FUNCTIONS",
    "Outcome",
    "Status",
    "divergence_bound",
    "locate",
    "status_message",
]

#: A run diverges when its largest state entry passes this many times ``1 + max |z0|``.
DIVERGENCE = 1e12
#: Width, as a fraction of the step, to which the ``until`` event is located.
EVENT_TOL = 1e-12
#: Most regula-falsi iterations of one event location.
EVENT_ITERATIONS = 60
#: The step is sampled at every ``1/EVENT_SCAN`` of it before the bracket is set, so that
#: the first of several crossings inside one long step is the one found.
EVENT_SCAN = 8


class Status(enum.Enum):
    """How a run ended; ``code`` is what the compiled kernels return."""

    FINISHED = ("finished", 0)
    SYNCHRONIZED = ("synchronized", 1)
    BUDGET = ("budget", 2)
    FAILED = ("failed", 3)
    DIVERGED = ("diverged", 4)

    def __init__(self, label: str, code: int) -> None:
        self.label = label
        self.code = code

    @classmethod
    def from_code(cls, code: int) -> Status:
        for status in cls:
            if status.code == code:
                return status
        raise ValueError(f"no status has code {code}")

    @property
    def success(self) -> bool:
        return self in (Status.FINISHED, Status.SYNCHRONIZED)


def divergence_bound(initial: NDArray[np.float64]) -> float:
    """The largest state entry a run may reach: ``DIVERGENCE · (1 + max |initial|)``."""
    biggest = float(np.abs(initial).max()) if initial.size else 0.0
    return DIVERGENCE * (1.0 + biggest)


def status_message(
    status: Status,
    *,
    t: float,
    t_final: float | None = None,
    bound: float | None = None,
    max_steps: int | None = None,
    max_wall_time: float | None = None,
    detail: str = "",
) -> str:
    """The one message of ``status`` at time ``t``, for every engine."""
    if status is Status.FINISHED:
        text = f"reached t_final = {t_final if t_final is not None else t:g}"
    elif status is Status.SYNCHRONIZED:
        text = f"synchronized at t = {t:.6g}"
    elif status is Status.BUDGET:
        text = (
            f"step budget of {max_steps} steps exhausted at t = {t:.6g}"
            if max_wall_time is None
            else f"wall-time budget of {max_wall_time:g} s exhausted at t = {t:.6g}"
        )
    elif status is Status.FAILED:
        text = f"step size underflow at t = {t:.6g}" if not detail else f"solver failed: {detail}"
        detail = ""
    else:
        text = f"the state became NaN, infinite or larger than {bound:.3g} near t = {t:.6g}"
    return f"{text}; {detail}" if detail else text


@dataclass(frozen=True, eq=False)
class Outcome:
    """What an engine returns for one network.

    ``z`` holds the recorded states in the loop's layout (see
    :class:`scalesync.ClosedLoop`), one row per recorded time ``t``; ``t_event`` is the
    event time (``None``: no event); ``n_steps`` counts accepted steps; ``n_kinks`` the
    switches of the saturation that were located and stepped to (``None``: not located).
    """

    t: NDArray[np.float64]
    z: NDArray[np.float64]
    status: Status
    message: str
    n_steps: int
    n_rejected: int
    nfev: int
    njev: int = 0
    t_event: float | None = None
    n_kinks: int | None = None


# The locator: plain arithmetic on a bracket [a, f(a), b, f(b), side] of fractions of the
# step, f > 0 at a and <= 0 at b. The compiled engine compiles these same functions.


def bracket_start(a: float, fa: float, b: float, fb: float) -> NDArray[np.float64]:
    """The bracket ``[a, fa, b, fb, 0]``."""
    out = np.empty(5)
    out[0] = a
    out[1] = fa
    out[2] = b
    out[3] = fb
    out[4] = 0.0
    return out


def bracket_next(br: NDArray[np.float64]) -> float:
    """The next point to try: where the secant through the bracket crosses zero."""
    return float(br[2] - br[3] * (br[2] - br[0]) / (br[3] - br[1]))


def bracket_update(br: NDArray[np.float64], x: float, fx: float) -> None:
    """Shrink the bracket to ``x``; halve the value at an end kept twice (Illinois)."""
    if fx > 0:
        br[0] = x
        br[1] = fx
        if br[4] == -1.0:
            br[3] *= 0.5
        br[4] = -1.0
    else:
        br[2] = x
        br[3] = fx
        if br[4] == 1.0:
            br[1] *= 0.5
        br[4] = 1.0


def bracket_done(br: NDArray[np.float64]) -> bool:
    """Whether the bracket is narrower than :data:`EVENT_TOL` (or cannot shrink)."""
    return bool(br[1] == br[3] or br[2] - br[0] < EVENT_TOL)


#: The functions above, compiled into the compiled engine's kernels.
KERNEL_FUNCTIONS = (bracket_start, bracket_next, bracket_update, bracket_done)


def locate(gap: Callable[[float], float]) -> float:
    """The fraction of the step where ``gap`` (positive at 0, at most 0 at 1) first crosses
    zero, as far as samples at every :data:`EVENT_SCAN`-th of the step resolve.

    Returns the end of the final bracket where ``gap <= 0``.
    """
    lo, f_lo, hi, f_hi = 0.0, gap(0.0), 1.0, 0.0
    for j in range(1, EVENT_SCAN + 1):  # the first sample at or below zero
        x = j / EVENT_SCAN
        f = gap(x)
        if f <= 0.0:
            hi, f_hi = x, f
            break
        lo, f_lo = x, f
    br = bracket_start(lo, f_lo, hi, f_hi)
    for _ in range(EVENT_ITERATIONS):
        if bracket_done(br):
            break
        x = bracket_next(br)
        bracket_update(br, x, gap(x))
    return float(br[2])
