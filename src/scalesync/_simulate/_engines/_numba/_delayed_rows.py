"""The generated part of method ``"DDE"``: each agent's exchange and row, unrolled.

In natural coordinates ``z = [x̃, x_c]`` (``x̃ = x - x_r``) an agent of a delayed run is

    x̃' = A x̃ + B σ(F_c x_c(t - τ_i)),
    x_c' = A_c x_c + B_c σ(F_c x_c) + C_c (ι C x̃ + net_y) + D_c net_ξ,

where ``net = Σ_j a_ij (G_i - G_j)(t - τ_ij)`` gathers the *exchange* ``G = [C x̃, ξ]``,
``ξ = H_c x_c + E_c σ(F_c x_c)``, of past states (see :mod:`._delayed_rhs`). This module
writes ``delay_exchange`` (``G`` of one state), ``delay_input`` (``σ(F_c x_c)`` of one
state) and ``delay_row`` (one agent's derivative from its state, its delayed input and
its gathered ``net``); ``delay_input_at`` and ``delay_link_at`` (one link's
``a_ij (G_i - G_j)``) read their states at a place of the history, only those they
need; all with the matrices of
:meth:`scalesync.Design.controller` unrolled (root agents' own ``A_c, B_c, C_c, D_c``
behind a branch) and their numbers written by the caller's constants (see
:mod:`._codegen`).
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...._design import Design

__all__ = ["delayed_source"]


def delayed_source(design: Design, levels: NDArray[np.float64], const: Any) -> str:
    """The source of ``delay_exchange``, ``delay_input`` and ``delay_row`` for ``design``;
    ``const`` writes each number (a literal or a run-time parameter, see
    :class:`._codegen._Constants`)."""
    A, B, C = design.agent.A, design.agent.B, design.agent.C
    n = A.shape[0]
    ctrl = [design.controller(root=r) for r in (False, True)]
    c0 = ctrl[0]
    nc = c0.A_c.shape[0]
    p, g, m = C.shape[0], c0.H_c.shape[0], c0.F_c.shape[0]
    x = [f"z{q}" for q in range(n)]
    xc = [f"z{n + q}" for q in range(nc)]

    def saturated(state: list[str], prefix: str) -> list[str]:
        out = [f"    {prefix}u{r} = {e}" for r, e in enumerate(const.lin(c0.F_c, state))]
        for r in range(m):
            lev = const(levels[r])
            out.append(f"    {prefix}s{r} = min(max({prefix}u{r}, -{lev}), {lev})")
        return out

    def load(array: str, row: str, names: list[str], start: int = 0) -> list[str]:
        return [f"    {v} = {array}[{row}, {start + q}]" for q, v in enumerate(names)]

    def at(agent: str, names: list[str], start: int = 0) -> list[str]:
        """``names`` read at the place ``(a, b, w0, w1, w2, w3)`` of the history."""
        return [f"    {v} = w0 * Hy[a, {agent}, {start + q}] + w1 * Hf[a, {agent}, {start + q}]"
                f" + w2 * Hy[b, {agent}, {start + q}] + w3 * Hf[b, {agent}, {start + q}]"
                for q, v in enumerate(names)]  # fmt: skip

    def exchanged(tag: str) -> tuple[list[str], list[str]]:
        """The lines of the exchange ``[C x̃, ξ]`` of the state in ``z{q}{tag}``, and its
        values' names ``g{r}{tag}``."""
        z = [f"z{q}{tag}" for q in range(n + nc)]
        lines = saturated(z[n:], tag)
        own = [f"{tag}s{r}" for r in range(m)]
        hs, es = const.lin(c0.H_c, z[n:]), const.lin(c0.E_c, own)
        values = const.lin(C, z[:n]) + [f"{h} + {e}" for h, e in zip(hs, es, strict=True)]
        lines += [f"    g{r}{tag} = {v}" for r, v in enumerate(values)]
        return lines, [f"g{r}{tag}" for r in range(p + g)]

    names = [f"z{q}" for q in range(n + nc)]
    body, gs = exchanged("")
    exchange = load("Z", "i", names) + body + [f"    G[k, {r}] = {v}" for r, v in enumerate(gs)]
    ends = []  # one link's weighted difference of its two ends' exchanges
    for end in ("i", "j"):  # each end's states are named by its agent
        ends += at(end, [f"z{q}{end}" for q in range(n + nc)])
        ends += exchanged(end)[0]
    ends += [f"    out[i, {r}] += w * (g{r}i - g{r}j)" for r in range(p + g)]

    own_s = [f"s{r}" for r in range(m)]
    tail = saturated(xc, "") + [f"    U[k, {r}] = s{r}" for r in range(m)]
    held, held_at = load("Z", "i", xc, n) + tail, at("i", xc, n) + tail

    row = load("Y", "i", x + xc)
    row += [f"    ds{r} = U[iu, {r}]" for r in range(m)]
    Ax, Bu = const.lin(A, x), const.lin(B, [f"ds{r}" for r in range(m)])
    row += [f"    D[i, {r}] = {a} + {b}" for r, (a, b) in enumerate(zip(Ax, Bu, strict=True))]
    row += saturated(xc, "")
    row += [f"    zb{r} = iota_i * ({e}) + net[{r}]" for r, e in enumerate(const.lin(C, x))]
    row += [f"    zh{r} = net[{p + r}]" for r in range(g)]
    zb, zh = [f"zb{r}" for r in range(p)], [f"zh{r}" for r in range(g)]

    def protocol(c: Any) -> list[str]:
        parts = [const.lin(c.A_c, xc), const.lin(c.B_c, own_s), const.lin(c.C_c, zb),
                 const.lin(c.D_c, zh)]  # fmt: skip
        return [f"        D[i, {n + r}] = " + " + ".join(t[r] for t in parts) for r in range(nc)]

    row += ["    if iota_i > 0.0:", *protocol(ctrl[1]), "    else:", *protocol(c0)]
    ends, held_at = map(_used, (ends, held_at))
    place = "Hy, Hf, a, b, w0, w1, w2, w3"
    return (
        f"\n\nDELAY_EXCHANGE = {p + g}\n"
        '\n\n@njit(cache=True, inline="always")\ndef delay_exchange(Z, i, G, k, PR):\n'
        '    """G[k] = [C x̃, ξ] of the state Z[i] = [x̃, x_c]."""\n' + "\n".join(exchange) + "\n"
        f'\n\n@njit(cache=True, inline="always")\ndef delay_link_at({place}, i, j, w, out, PR):\n'
        '    """out[i] += w (G_i - G_j) of agents i and j at a place of the history."""\n'
        + "\n".join(ends)
        + "\n"
        '\n\n@njit(cache=True, inline="always")\ndef delay_input(Z, i, U, k, PR):\n'
        '    """U[k] = σ(F_c x_c) of the state Z[i] = [x̃, x_c] (an input, once delayed)."""\n'
        + "\n".join(held)
        + "\n"
        f'\n\n@njit(cache=True, inline="always")\ndef delay_input_at({place}, i, U, k, PR):\n'
        '    """U[k] = σ(F_c x_c) of agent i\'s state at a place of the history."""\n'
        + "\n".join(held_at)
        + "\n"
        '\n\n@njit(cache=True, inline="always")\n'
        "def delay_row(Y, i, U, iu, net, iota_i, D, PR):\n"
        '    """D[i] = f for agent i: its input U[iu], net its gathered differences of\n'
        '    exchanges, iota_i its link to the reference."""\n' + "\n".join(row) + "\n"
    )


def _used(lines: list[str]) -> list[str]:
    """``lines`` without the assignments to names that no later line reads (a read of the
    history that the exchange or input does not need)."""
    keep = list(lines)
    while True:
        for k, line in enumerate(keep):
            target = line.split("=")[0].strip()
            if target.isidentifier() and not any(
                re.search(rf"\b{target}\b", later) for later in keep[k + 1 :]
            ):
                del keep[k]
                break
        else:
            return keep
