"""The names the shared kernel code calls that a kernel module defines elsewhere.

The fixed kernel code (:mod:`._loop` and one module per method) calls what depends on the
system by these names, and the step loop calls the method's hooks (see :mod:`._method`).
In a kernel module they are the generated functions and constants (:mod:`._codegen`) and
the method module's functions; here they are placeholders, so that the fixed code can be imported,
linted and type-checked as the Python it is. Calling a placeholder is an error.
"""

from __future__ import annotations

from typing import Any

from ..._outcome import Status

__all__ = [
    "BUDGET",
    "DELAY_EXCHANGE",
    "DIVERGED",
    "EXCHANGE",
    "FAILED",
    "FINISHED",
    "GO_ON",
    "LANDS_ON_RECORDS",
    "N_INPUT",
    "N_STATE",
    "PARALLEL",
    "SYNCHRONIZED",
    "WIDTH",
    "accept",
    "attempt",
    "chi_f",
    "chi_hold",
    "chi_v",
    "commit",
    "delay_exchange",
    "delay_exchange_at",
    "delay_gathered",
    "delay_input",
    "delay_input_at",
    "delay_inputs",
    "delay_link_at",
    "delay_links",
    "delay_summed",
    "derivative",
    "exchange_row",
    "fit",
    "grow",
    "new_error",
    "rkc_stage",
    "rows_at",
    "shrink",
    "stage1",
    "stage2",
    "stage3",
    "stage4",
    "stage5",
    "stage6",
]

#: States per agent row, exchanged values per agent, states and inputs of one agent.
WIDTH, EXCHANGE, N_STATE, N_INPUT = 0, 0, 0, 0
#: Values in the delayed method's exchange ``[C x̃, ξ]`` (see :mod:`._delayed_rows`).
DELAY_EXCHANGE = 0
#: Whether the passes over the agents run on Numba's threads.
PARALLEL = False
#: Status codes (from :class:`scalesync._simulate._outcome.Status`); ``GO_ON``: not stopped.
FINISHED = Status.FINISHED.code
SYNCHRONIZED = Status.SYNCHRONIZED.code
BUDGET = Status.BUDGET.code
FAILED = Status.FAILED.code
DIVERGED = Status.DIVERGED.code
GO_ON = -1


def _generated(*args: Any) -> Any:
    raise NotImplementedError("generated per system: only a kernel module defines it")


#: ``exchange_row(Y, G, i, PR)``: agent i's exchanged values from its row of Y into G[i].
exchange_row = _generated
#: ``derivative(Y, G, indptr, indices, data, D, PR)``: D = f(Y), G holding Y's exchange.
derivative = _generated
#: ``stage{s}(Y, Gin, Gout, W, k0..ks, h, indptr, indices, data, atol, rtol, gstart,
#: errsq, status, PR)``: one Dormand-Prince stage fused with the next stage point.
stage1 = stage2 = stage3 = stage4 = stage5 = stage6 = _generated
#: ``rkc_stage(...)``: one Runge-Kutta-Chebyshev stage fused with its derivative.
rkc_stage = _generated
#: ``chi_f(xs, fv, hold, out, PR)``: one agent's ``A χ + B σ + forcing``, with ``σ`` held
#: in its regions: ``σ = hold[:m]·(feedback χ) + hold[m:]``.
chi_f = _generated
#: ``chi_hold(reg, hold, PR)``: ``hold`` for the regions ``reg`` (0: unsaturated; ±1: at
#: ± the level).
chi_hold = _generated
#: ``chi_v(xs, out, PR)``: one agent's saturation arguments over their levels (linear).
chi_v = _generated
#: ``delay_exchange(Z, i, G, k, PR)`` and ``delay_input(Z, i, U, k, PR)``: the delayed
#: method's exchange ``[C x̃, ξ]`` and input ``σ(F_c x_c)`` of a natural state (see
#: :mod:`._delayed_rows`); ``delay_exchange_at`` (``(Hy, Hf, a, b, w0, w1, w2, w3, i, G,
#: k, PR)``), ``delay_input_at`` (``(..., i, U, k, PR)``) and ``delay_link_at`` (``(...,
#: i, j, w, out, PR)``: ``out[i] += w (G_i - G_j)``) read the states at a place of the
#: history; ``delay_gathered(Y, G, U, indptr, indices, data, iota, D, PR)`` and
#: ``delay_summed(Y, G, U, iota, D, PR)``: every agent's derivative from the exchanges G,
#: or from each agent's gathered differences of them; ``delay_links(out, Hy, Hf, a, b,
#: t0, ih, h, t, indptr, indices, tau_e, weight, PR)``: those differences, each link's at
#: its own delayed time, all on one cubic piece of the history; ``delay_inputs(U, Hy,
#: Hf, a, b, t0, ih, h, t, tau_in, PR)``: every agent's input at its own delayed time, so.
delay_exchange = delay_input = delay_gathered = delay_summed = _generated
delay_links = delay_inputs = _generated
delay_exchange_at = delay_input_at = delay_link_at = _generated

#: The method's hooks (see :mod:`._method`).
attempt = accept = fit = rows_at = new_error = commit = grow = shrink = _generated
LANDS_ON_RECORDS = False
