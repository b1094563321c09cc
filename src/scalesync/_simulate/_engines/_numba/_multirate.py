"""``"MR"``: multirate Dormand-Prince, the compiled engine's default.

Global Dormand-Prince steps on the linear network rows ``W = [ε(, ξ)]``, error-controlled
on them alone (they never see the saturation); after each accepted step every agent's
``χ`` is integrated on its own steps (:mod:`._agents`), driven by the step's dense output,
ending on every switch of its saturation. Interpolating ``χ`` would mean integrating it
again, so steps end on record times; the event is located by integrating ``χ`` to each
trial point. Everything after the ``kernel`` line is kernel code (see :mod:`._cache`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from ._agents import agent_work, all_chi, largest, pair_error
from ._dopri5 import dense, dp_attempt, dp_commit, dp_grow, dp_shrink, dp_work
from ._loop import CUR, KINKS, LEVEL, no_fit, put, put1
from ._method import CompiledMethod, Setup
from ._system import N_STATE

__all__ = ["Multirate"]


class Multirate(
    CompiledMethod,
    name="MR",
    part="network",
    generated=("stages", "chi_f"),
    kernels=("_sums", "_dopri5", "_agents", "_multirate"),
):
    """Multirate Dormand-Prince: network rows and each agent's ``χ`` on their own steps."""

    def work(self, setup: Setup, module: Any, params: Any, rtol: float, atol: float) -> Any:
        network = np.ascontiguousarray(setup.rows[:, setup.n :])
        dp, h0 = dp_work(setup, network, module, params, rtol, atol)
        return (dp, agent_work(setup, network, h0, dp[10].shape[1], rtol, atol)), h0

    def rows(self, work: Any, st: Any) -> Any:
        dp, chi = work
        return np.hstack([chi[0], dp[0][int(st[CUR])]])

    def kinks(self, st: Any) -> int | None:
        return int(st[KINKS])


# --- kernel ---

LANDS_ON_RECORDS = True

attempt = dp_attempt
commit = dp_commit
fit = no_fit
grow = dp_grow
shrink = dp_shrink


@njit(cache=True, inline="always")
def accept(work, st, ctl, h, PR):
    """Every agent's chi over the accepted step; returns its largest entry."""
    dp, ch = work
    X, Xold, delta, dold = ch[0], ch[1], ch[2], ch[3]
    if ctl[LEVEL] > 0.0:  # the event may need chi inside the step
        put(Xold, X, 0)
        put1(dold, delta)
    Wb, K, slot = dp[0], dp[1], dp[2]
    st[KINKS] += all_chi(X, Wb[int(st[CUR])], K, slot, dp[10], False, h, h, delta, ch, PR)
    return largest(X)


@njit(cache=True, inline="always")
def rows_at(work, st, x, h, out, PR):
    """[chi, network rows] at fraction x of the step: at x == 1 the new point, else chi
    integrated again from the step's start to x."""
    dp, ch = work
    n = N_STATE
    if x == 1.0:
        put(out, ch[0], 0)
        put(out, dp[0][1 - int(st[CUR])], n)
        return
    Xt, dt, Zt = ch[4], ch[5], ch[6]
    put(Xt, ch[1], 0)
    put1(dt, ch[3])
    Wb, K, slot, P = dp[0], dp[1], dp[2], dp[10]
    W = Wb[int(st[CUR])]
    all_chi(Xt, W, K, slot, P, False, h, x * h, dt, ch, PR)
    dense(W, K, slot, P, x, h, Zt)
    put(out, Xt, 0)
    put(out, Zt, n)


@njit(cache=True, inline="always")
def new_error(work, st):
    return pair_error(work[1][0], work[0][0][1 - int(st[CUR])])
