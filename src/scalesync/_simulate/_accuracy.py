"""An estimate of a run's global error: the same run again, at looser tolerances.

A run's tolerances bound each step's local error; what a user reads is the global error
at the end, the local errors carried and amplified by the dynamics. With every kink of
the saturation located (see docs/simulation.md, "Accuracy"), the global error of an
engine's methods grows about in proportion to the tolerances, so a second solution at
:data:`LOOSER` times the tolerances is off by about :data:`LOOSER` times as much, and the
difference of the two final states, over :data:`SPREAD`, estimates the run's own error.
The second solution costs about ``LOOSER**(-1/5) ≈ 0.6`` of the run for the fifth-order
methods.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ._engines._base import Engine, Start
from ._model import ClosedLoop
from ._options import RunOptions
from ._outcome import Outcome, Status

__all__ = ["LOOSER", "SPREAD", "estimate_error"]

#: The second solution's tolerances are this many times the run's.
LOOSER = 10.0
#: The difference of the two solutions over this is the estimate. With the multirate
#: method at its default tolerance the looser one's error was 5.5-14.5 times the run's on
#: the random models of ``benchmarks/accuracy.py``, so the estimate is 2.3-7.8 times the
#: run's error there. Where kinks are stepped over (RK45, RKC, JAX, the implicit methods)
#: or at loose tolerances, errors are not proportional to the tolerance and the estimate
#: is only an indication; with ``rtol * LOOSER >= 1`` there is none.
SPREAD = 2.0


def estimate_error(
    engine: Engine, loop: ClosedLoop, start: Start, options: RunOptions, out: Outcome
) -> float | None:
    """Estimated ``max_i |x_i(t_end) - x_i,true(t_end)|`` (entries), over the initial
    synchronization error ``max_i ||x_i(0) - x_r(0)||``, at the time ``t_end`` the run
    stopped; ``None`` for a run that diverged or failed, or when the second solution does.
    """
    if out.status in (Status.DIVERGED, Status.FAILED) or out.t.size == 0:
        return None
    t_end = float(out.t[-1])
    if t_end <= 0.0:
        return 0.0
    second = engine.run(
        loop,
        start,
        replace(
            options,
            rtol=options.rtol * LOOSER,
            atol=options.atol * LOOSER,
            t_final=t_end,
            t_eval=np.array([t_end]),
            until=None,
            max_points=2,
            max_steps=None,
            progress=False,
        ),
    )
    if second.status is not Status.FINISHED:
        return None
    x_run = loop.unpack(out.z[-1])[0]
    x_loose = loop.unpack(second.z[-1])[0]
    return float(np.abs(x_run - x_loose).max() / start.sync_error / SPREAD)
