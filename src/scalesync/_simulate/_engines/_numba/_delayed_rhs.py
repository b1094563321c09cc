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
10⁴ agents: 0.25 ms in passes, 1.3 ms as one loop). Where every link has one delay, each
agent's exchange is computed once, from the entries of its state at the delayed time that
it needs, read straight from the history (and its input with it where the inputs are
delayed alike): at 10⁵ agents 0.6 ms, against 1.05 ms through a buffer of the states.
Where the links' (or the inputs') delays differ, their delayed times lie in a window
``[t - τ_max, t - τ_min]`` that a few of the history's pieces cover: a table of them
(:func:`._history.window`) places each time without a search or a branch, and each link
reads only the states its ends' exchanges need, straight into its sum
(``delay_link_at``); the undelayed links and agents are patched after. One evaluation at
10⁴ agents with a delay per link and per agent took 1.6 ms so, against 6.1 ms with a
search from a hint and the states through a buffer (beside other work). Where the window
lies on one cubic piece, as it mostly does, generated passes (``delay_links``,
``delay_inputs``) read each time on it with the piece and the constants in locals: the
links' pass at 10⁴ agents takes 0.36 ms, against 0.47 ms through the table. A window
over more pieces than the table holds is searched per link from where it was found
last. Everything after the ``kernel`` line is kernel code (see :mod:`._cache`).
"""

from __future__ import annotations

from numba import njit

from ._history import cubic_piece, place, seek, window
from ._system import (
    DELAY_EXCHANGE,
    delay_exchange,
    delay_exchange_at,
    delay_gathered,
    delay_input,
    delay_input_at,
    delay_inputs,
    delay_link_at,
    delay_links,
    delay_summed,
)

__all__: list[str] = []

# --- kernel ---


@njit(cache=True)
def rhs(work, t, Y, D, PR):
    """D = f(t, Y) for every agent, in tight passes over the agents: their exchanges
    (where every link has one delay, or none, each agent's once, from its state at the
    delayed time; else each link's difference of them), their inputs, then their rows
    (:mod:`._delayed_rows`)."""
    hist = work[2]
    indptr, indices, data, _, _, iota = work[4][:6]
    U, G = work[9][3:5]
    links, inputs = work[8][8], work[8][9]  # the one delay of all (0: none), else -1
    if links > 0.0:  # the inputs too where they are delayed alike
        exchanges_at(hist, t - links, G, U, inputs == links, PR)
    elif links == 0.0:
        exchanges(Y, G, PR)
    else:  # G[i]: agent i's gathered differences
        differences(work, t, Y, G, PR)
    if inputs < 0.0:
        varying_inputs(work, t, Y, U, PR)
    elif inputs == 0.0:
        inputs_of(Y, U, PR)
    elif inputs != links:
        inputs_at(hist, t - inputs, U, PR)
    if links >= 0.0:
        delay_gathered(Y, G, U, indptr, indices, data, iota, D, PR)
    else:
        delay_summed(Y, G, U, iota, D, PR)


@njit(cache=True)
def exchanges(Z, G, PR):
    """G[i] = agent i's exchange of its state Z[i], for every agent."""
    for i in range(Z.shape[0]):
        delay_exchange(Z, i, G, i, PR)


@njit(cache=True)
def exchanges_at(hist, s, G, U, both, PR):
    """G[i] = agent i's exchange of its state at time s, for every agent (one place in
    the history for all, each state read only where the exchange needs it); U[i] its
    input at s too where ``both``."""
    _, Hy, Hf, _ = hist
    a, b, w0, w1, w2, w3 = seek(hist, s, -1)
    for i in range(G.shape[0]):
        delay_exchange_at(Hy, Hf, a, b, w0, w1, w2, w3, i, G, i, PR)
        if both:
            delay_input_at(Hy, Hf, a, b, w0, w1, w2, w3, i, U, i, PR)


@njit(cache=True)
def inputs_at(hist, s, U, PR):
    """U[i] = agent i's input of its state at time s, for every agent."""
    _, Hy, Hf, _ = hist
    a, b, w0, w1, w2, w3 = seek(hist, s, -1)
    for i in range(U.shape[0]):
        delay_input_at(Hy, Hf, a, b, w0, w1, w2, w3, i, U, i, PR)


@njit(cache=True)
def inputs_of(Z, U, PR):
    """U[i] = agent i's input of its state Z[i], for every agent."""
    for i in range(Z.shape[0]):
        delay_input(Z, i, U, i, PR)


@njit(cache=True)
def varying_inputs(work, t, Y, U, PR):
    """U[i] = σ(F_c x_c,i(t - τ_i)) for every agent, the input delays differing: each
    delayed time placed in the table of the history's pieces they lie in (or, over more
    pieces, sought from where it was found last), then the undelayed agents' own."""
    hist, tau_in, win = work[2], work[4][4], work[9][7]
    pieces = window(hist, t - work[8][14], t - work[8][13], win)
    if pieces:
        placed_inputs(hist, win, pieces, t, tau_in, U, PR)
    else:
        sought_inputs(hist, work[9][6], t, tau_in, U, PR)
    for i in work[4][9]:
        delay_input(Y, i, U, i, PR)


@njit(cache=True)
def placed_inputs(hist, win, pieces, t, tau_in, U, PR):
    """U[i] = σ(F_c x_c,i(t - τ_i)) for every agent, placed in the table ``win``; without
    a branch, so an undelayed agent's is wrong (:func:`varying_inputs` sets it after)."""
    _, Hy, Hf, _ = hist
    a, b, t0, ih, h = cubic_piece(win, pieces)
    if a >= 0:  # the usual case: one cubic piece
        delay_inputs(U, Hy, Hf, a, b, t0, ih, h, t, tau_in, PR)
        return
    for i in range(U.shape[0]):
        a, b, w0, w1, w2, w3 = place(win, pieces, t - tau_in[i])
        delay_input_at(Hy, Hf, a, b, w0, w1, w2, w3, i, U, i, PR)


@njit(cache=True)
def sought_inputs(hist, hint, t, tau_in, U, PR):
    """As :func:`placed_inputs`, each time sought from the agent's ``hint``."""
    _, Hy, Hf, _ = hist
    for i in range(U.shape[0]):
        if tau_in[i] > 0.0:
            a, b, w0, w1, w2, w3 = seek(hist, t - tau_in[i], hint[i])
            hint[i] = a
            delay_input_at(Hy, Hf, a, b, w0, w1, w2, w3, i, U, i, PR)


@njit(cache=True)
def differences(work, t, Y, out, PR):
    """out[i] = Σ_j a_ij (G_i - G_j)(t - τ_ij) for every agent, the links' delays
    differing: both ends' exchanges at each link's delayed time (located as the inputs'
    are in :func:`varying_inputs`), then the undelayed links' at t."""
    hist, net, win = work[2], work[4], work[9][7]
    pieces = window(hist, t - work[8][12], t - work[8][11], win)
    if pieces:
        placed_links(hist, win, pieces, t, net, out, PR)
    else:
        sought_links(hist, work[9][5], t, net, out, PR)
    rows, still, Xs = net[7], net[8], work[9][2]
    for k in range(still.shape[0]):
        i, e = rows[k], still[k]
        delay_exchange(Y, i, Xs, 0, PR)
        delay_exchange(Y, net[1][e], Xs, 1, PR)
        for r in range(DELAY_EXCHANGE):
            out[i, r] += net[2][e] * (Xs[0, r] - Xs[1, r])


@njit(cache=True)
def placed_links(hist, win, pieces, t, net, out, PR):
    """out[i] = Σ_j a_ij (G_i - G_j)(t - τ_ij) for every agent, each time placed in the
    table ``win``; without a branch, an undelayed link weighted 0 (``net[6]``:
    :func:`differences` adds its term after)."""
    _, Hy, Hf, _ = hist
    indptr, indices, tau_e, weight = net[0], net[1], net[3], net[6]
    a, b, t0, ih, h = cubic_piece(win, pieces)
    if a >= 0:  # the usual case: one cubic piece
        delay_links(out, Hy, Hf, a, b, t0, ih, h, t, indptr, indices, tau_e, weight, PR)
        return
    for i in range(out.shape[0]):
        for r in range(DELAY_EXCHANGE):
            out[i, r] = 0.0
        for e in range(indptr[i], indptr[i + 1]):
            a, b, w0, w1, w2, w3 = place(win, pieces, t - tau_e[e])
            delay_link_at(Hy, Hf, a, b, w0, w1, w2, w3, i, indices[e], weight[e], out, PR)


@njit(cache=True)
def sought_links(hist, hint, t, net, out, PR):
    """As :func:`placed_links`, each time sought from the link's ``hint``."""
    _, Hy, Hf, _ = hist
    indptr, indices, tau_e, weight = net[0], net[1], net[3], net[6]
    for i in range(out.shape[0]):
        for r in range(DELAY_EXCHANGE):
            out[i, r] = 0.0
        for e in range(indptr[i], indptr[i + 1]):
            if tau_e[e] > 0.0:
                a, b, w0, w1, w2, w3 = seek(hist, t - tau_e[e], hint[e])
                hint[e] = a
                delay_link_at(Hy, Hf, a, b, w0, w1, w2, w3, i, indices[e], weight[e], out, PR)
