"""The right-hand side of the delayed loop (method ``"DDE"``, :mod:`._delayed`).

For agent ``i`` at time ``t``, in the coordinates ``[x̃, x_c]`` (``x̃ = x - x_r``),

    x̃_i' = A x̃_i + B σ(F_c x_c,i(t - τ_i)),
    x_c,i' = A_c x_c,i + B_c σ(F_c x_c,i) + C_c ζ̄_i + D_c ζ̂_i,
    ζ̄_i = ι_i C x̃_i + Σ_j a_ij C (x̃_i - x̃_j)(t - τ_ij),
    ζ̂_i = Σ_j a_ij (ξ_i - ξ_j)(t - τ_ij),   ξ = H_c x_c + E_c σ(F_c x_c),

with the matrices of :meth:`scalesync.Design.controller` (root agents' own). The delayed
states come from the history (:mod:`._history`), each delayed time located once for every
agent; the exchange, input and row of an agent are generated per system
(:mod:`._delayed_rows`). Everything after the ``kernel`` line is kernel code (see
:mod:`._cache`).
"""

from __future__ import annotations

from numba import njit

from ._history import seek, state_at
from ._system import delay_exchange, delay_input, delay_row

__all__: list[str] = []

# --- kernel ---


@njit(cache=True)
def rhs(work, t, Y, D, PR):
    """D = f(t, Y) for every agent, the delayed values from the history (each delayed
    time located once, for every agent) and the rows generated (:mod:`._delayed_rows`)."""
    hist = work[2]
    indptr, indices, data, tau_e, tau_in, iota = work[4]
    z0 = work[10]  # the states before 0 (unless the history is in the buffer)
    _, Zs, Xs, net, Ud, Gd, loc, lin, le, Us = work[9]  # Zs: own, neighbour's, input's
    N = Y.shape[0]
    E = net.size
    uniform, uniform_in = work[8][8], work[8][9]
    shared_in = uniform_in > 0.0 and uniform_in == uniform  # the input delay is the links'
    if uniform > 0.0:  # one delay on every link: each agent's past exchange (input) once
        seek(hist, t - uniform, loc)
        for i in range(N):
            state_at(hist, loc, i, z0, Zs, 0)
            delay_exchange(Zs, 0, Gd, i, PR)
            if shared_in:
                delay_input(Zs, 0, Ud, i, PR)
    if uniform_in > 0.0 and not shared_in:
        seek(hist, t - uniform_in, lin)
    last_in = -1.0
    for i in range(N):
        for r in range(E):
            net[r] = 0.0
        if uniform > 0.0:
            for e in range(indptr[i], indptr[i + 1]):
                j = indices[e]
                w = data[e]
                for r in range(E):
                    net[r] += w * (Gd[i, r] - Gd[j, r])
        else:
            last = -1.0
            for e in range(indptr[i], indptr[i + 1]):
                j = indices[e]
                w = data[e]
                tau = tau_e[e]
                if tau != last:  # the agent's own exchange, once per delay
                    if tau > 0.0:
                        seek(hist, t - tau, le)
                        state_at(hist, le, i, z0, Zs, 0)
                        delay_exchange(Zs, 0, Xs, 0, PR)
                    else:
                        delay_exchange(Y, i, Xs, 0, PR)
                    last = tau
                if tau > 0.0:
                    state_at(hist, le, j, z0, Zs, 1)
                    delay_exchange(Zs, 1, Xs, 1, PR)
                else:
                    delay_exchange(Y, j, Xs, 1, PR)
                for r in range(E):
                    net[r] += w * (Xs[0, r] - Xs[1, r])
        tin = tau_in[i]
        if tin > 0.0 and shared_in:
            delay_row(Y, i, Ud, i, net, iota[i], D, PR)
            continue
        if tin > 0.0:
            if uniform_in <= 0.0 and tin != last_in:
                seek(hist, t - tin, lin)
                last_in = tin
            state_at(hist, lin, i, z0, Zs, 2)
            delay_input(Zs, 2, Us, 0, PR)
        else:
            delay_input(Y, i, Us, 0, PR)
        delay_row(Y, i, Us, 0, net, iota[i], D, PR)
