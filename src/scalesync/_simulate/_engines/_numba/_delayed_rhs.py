"""The right-hand side of the delayed loop (method ``"DDE"``, :mod:`._delayed`).

For agent ``i`` at time ``t``, in the coordinates ``[x̃, x_c]`` (``x̃ = x - x_r``),

    x̃_i' = A x̃_i + B σ(F_c x_c,i(t - τ_i)),
    x_c,i' = A_c x_c,i + B_c σ(F_c x_c,i) + C_c ζ̄_i + D_c ζ̂_i,
    ζ̄_i = ι_i C x̃_i + Σ_j a_ij C (x̃_i - x̃_j)(t - τ_ij),
    ζ̂_i = Σ_j a_ij (ξ_i - ξ_j)(t - τ_ij),   ξ = H_c x_c + E_c σ(F_c x_c),

with the matrices of :meth:`scalesync.Design.controller` (root agents' own). The delayed
states come from the history (:mod:`._history`); the exchange, input and row of an agent
are generated per system (:mod:`._delayed_rows`). The work is a few passes over the
agents, each a small function of its own: Numba compiles such a loop about five times
faster than the same loop among the branches of a larger function (one evaluation at
10⁴ agents: 0.25 ms in passes, 1.3 ms as one loop). Where every link has one delay, the
states at the delayed time are interpolated for every agent at once and each agent's
exchange computed once. Where the links' (or the inputs') delays differ, their delayed
times lie in a window ``[t - τ_max, t - τ_min]`` that a few of the history's pieces
cover: a table of them (:func:`._history.window`) places each time without a search,
and each link reads only the states its ends' exchanges need, straight into its sum
(``delay_link_at``; 4.3 → 1.5 ms an evaluation at 10⁴ agents, the search from a hint
and the states through a buffer before). A window over more pieces than the table
holds is searched per link from where it was found last. Everything after the
``kernel`` line is kernel code (see :mod:`._cache`).
"""

from __future__ import annotations

from numba import njit

from ._history import place, seek, states_at, window
from ._system import (
    DELAY_EXCHANGE,
    delay_exchange,
    delay_input,
    delay_input_at,
    delay_link_at,
    delay_row,
)

__all__: list[str] = []

# --- kernel ---


@njit(cache=True)
def rhs(work, t, Y, D, PR):
    """D = f(t, Y) for every agent, in tight passes over the agents: their exchanges
    (where every link has one delay, or none, each agent's once, from the states at the
    delayed time; else each link's difference of them), their inputs, then their rows
    (:mod:`._delayed_rows`)."""
    hist = work[2]
    indptr, indices, data, _, _, iota = work[4]
    _, Zd, _, net, U, G, _, _, _ = work[9]  # Zd: every agent's state at a delayed time
    links, inputs = work[8][8], work[8][9]  # the one delay of all (0: none), else -1
    src = Y
    if links > 0.0:
        states_at(hist, t - links, Zd)
        src = Zd
    if links >= 0.0:
        exchanges(src, G, PR)
    else:  # G[i]: agent i's gathered differences
        differences(work, t, Y, G, PR)
    if inputs < 0.0:
        varying_inputs(work, t, Y, U, PR)
    else:
        if inputs == 0.0:
            src = Y
        elif inputs != links:
            states_at(hist, t - inputs, Zd)
            src = Zd
        inputs_of(src, U, PR)
    if links >= 0.0:
        gathered(Y, G, U, indptr, indices, data, iota, net, D, PR)
    else:
        summed(Y, G, U, iota, net, D, PR)


@njit(cache=True)
def exchanges(Z, G, PR):
    """G[i] = agent i's exchange of its state Z[i], for every agent."""
    for i in range(Z.shape[0]):
        delay_exchange(Z, i, G, i, PR)


@njit(cache=True)
def inputs_of(Z, U, PR):
    """U[i] = agent i's input of its state Z[i], for every agent."""
    for i in range(Z.shape[0]):
        delay_input(Z, i, U, i, PR)


@njit(cache=True)
def varying_inputs(work, t, Y, U, PR):
    """U[i] = σ(F_c x_c,i(t - τ_i)) for every agent, the input delays differing (each
    delayed time located in the table of the pieces they lie in, or from where it was
    found last)."""
    hist = work[2]
    _, Hy, Hf, _ = hist
    tau_in = work[4][4]
    hint, win = work[9][7], work[9][8]
    table = window(hist, t - work[8][14], t - work[8][13], win)
    for i in range(Y.shape[0]):
        tin = tau_in[i]
        if tin > 0.0:
            if table:
                a, b, w0, w1, w2, w3 = place(win, t - tin)
            else:
                a, b, w0, w1, w2, w3 = seek(hist, t - tin, hint[i])
                hint[i] = a
            delay_input_at(Hy, Hf, a, b, w0, w1, w2, w3, i, U, i, PR)
        else:
            delay_input(Y, i, U, i, PR)


@njit(cache=True)
def differences(work, t, Y, out, PR):
    """out[i] = Σ_j a_ij (G_i - G_j)(t - τ_ij) for every agent, the links' delays
    differing: both ends' exchanges at each link's delayed time (located as the inputs'
    are in :func:`varying_inputs`)."""
    hist = work[2]
    _, Hy, Hf, _ = hist
    indptr, indices, data, tau_e, _, _ = work[4]
    Xs, hint, win = work[9][2], work[9][6], work[9][8]
    table = window(hist, t - work[8][12], t - work[8][11], win)
    for i in range(Y.shape[0]):
        for r in range(DELAY_EXCHANGE):
            out[i, r] = 0.0
        for e in range(indptr[i], indptr[i + 1]):
            j = indices[e]
            tau = tau_e[e]
            if tau > 0.0:
                if table:
                    a, b, w0, w1, w2, w3 = place(win, t - tau)
                else:
                    a, b, w0, w1, w2, w3 = seek(hist, t - tau, hint[e])
                    hint[e] = a
                delay_link_at(Hy, Hf, a, b, w0, w1, w2, w3, i, j, data[e], out, PR)
            else:
                delay_exchange(Y, i, Xs, 0, PR)
                delay_exchange(Y, j, Xs, 1, PR)
                for r in range(DELAY_EXCHANGE):
                    out[i, r] += data[e] * (Xs[0, r] - Xs[1, r])


@njit(cache=True)
def gathered(Y, G, U, indptr, indices, data, iota, net, D, PR):
    """D = f(Y) for every agent from each agent's exchange ``G`` and input ``U``, when
    every link has one delay (or none)."""
    for i in range(Y.shape[0]):
        for r in range(DELAY_EXCHANGE):  # a constant: the loops unrolled
            net[r] = 0.0
        for e in range(indptr[i], indptr[i + 1]):
            j = indices[e]
            w = data[e]
            for r in range(DELAY_EXCHANGE):
                net[r] += w * (G[i, r] - G[j, r])
        delay_row(Y, i, U, i, net, iota[i], D, PR)


@njit(cache=True)
def summed(Y, G, U, iota, net, D, PR):
    """D = f(Y) for every agent from its gathered differences ``G`` and its input ``U``."""
    for i in range(Y.shape[0]):
        for r in range(DELAY_EXCHANGE):
            net[r] = G[i, r]
        delay_row(Y, i, U, i, net, iota[i], D, PR)
