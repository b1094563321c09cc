"""The generated part of method ``"DDE"``: each agent's exchange and row, unrolled.

In natural coordinates ``z = [x̃, x_c]`` (``x̃ = x - x_r``) an agent of a delayed run is

    x̃' = A x̃ + B σ(F_c x_c(t - τ_i)),
    x_c' = A_c x_c + B_c σ(F_c x_c) + C_c (ι C x̃ + net_y) + D_c net_ξ,

where ``net = Σ_j a_ij (G_i - G_j)(t - τ_ij)`` gathers the *exchange* ``G = [C x̃, ξ]``,
``ξ = H_c x_c + E_c σ(F_c x_c)``, of past states (see :mod:`._delayed_rhs`). This module
writes ``delay_exchange`` (``G`` of one state), ``delay_input`` (``σ(F_c x_c)`` of one
state), the passes ``delay_gathered`` and ``delay_summed`` (every agent's derivative
from its state, its delayed input and the exchanges, or its gathered ``net`` of them);
``delay_exchange_at``, ``delay_input_at`` and ``delay_link_at`` (one link's
``a_ij (G_i - G_j)``) read their states at a place of the history, only those they
need, and the passes ``delay_links`` and ``delay_inputs`` every link's term and every
agent's input at its own delayed time, where all lie on one cubic piece of it; all with
the matrices of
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
        values = const.lin(C, z[:n]) + [_plus(h, e) for h, e in zip(hs, es, strict=True)]
        lines += [f"    g{r}{tag} = {v}" for r, v in enumerate(values)]
        return lines, [f"g{r}{tag}" for r in range(p + g)]

    names = [f"z{q}" for q in range(n + nc)]
    body, gs = exchanged("")
    stores = [f"    G[k, {r}] = {v}" for r, v in enumerate(gs)]
    exchange, exchange_at = load("Z", "i", names) + body + stores, at("i", names) + body + stores
    # one link's weighted difference of its two ends' exchanges, each end's states named
    # by its agent; the far end's exchange is the near end's renamed (its constants too)
    near = exchanged("i")[0]
    far = [re.sub(r"\b(z\d+|g\d+)i\b", r"\1j", re.sub(r"\bi([us]\d+)\b", r"j\1", line))
           for line in near]  # fmt: skip
    ends = at("i", [f"z{q}i" for q in range(n + nc)]) + near
    ends += at("j", [f"z{q}j" for q in range(n + nc)]) + far
    link = ends + [f"    out[i, {r}] += w * (g{r}i - g{r}j)" for r in range(p + g)]

    own_s = [f"s{r}" for r in range(m)]
    tail = saturated(xc, "") + [f"    U[k, {r}] = s{r}" for r in range(m)]
    held, held_at = load("Z", "i", xc, n) + tail, at("i", xc, n) + tail
    inputs_at = _used([line.replace("U[k,", "U[i,") for line in held_at])

    # one agent's row: its gathered differences in n{r}, its derivative in d{r}
    row = load("Y", "i", x + xc)
    row += [f"    ds{r} = U[i, {r}]" for r in range(m)]
    Ax, Bu = const.lin(A, x), const.lin(B, [f"ds{r}" for r in range(m)])
    row += [f"    d{r} = {_plus(a, b)}" for r, (a, b) in enumerate(zip(Ax, Bu, strict=True))]
    row += saturated(xc, "")
    row += [f"    zb{r} = iota_i * ({e}) + n{r}" for r, e in enumerate(const.lin(C, x))]
    row += [f"    zh{r} = n{p + r}" for r in range(g)]
    zb, zh = [f"zb{r}" for r in range(p)], [f"zh{r}" for r in range(g)]

    def protocol(c: Any) -> list[str]:
        parts = [const.lin(c.A_c, xc), const.lin(c.B_c, own_s), const.lin(c.C_c, zb),
                 const.lin(c.D_c, zh)]  # fmt: skip
        return [f"        d{n + r} = " + _plus(*(t[r] for t in parts)) for r in range(nc)]

    row += ["    if iota_i > 0.0:", *protocol(ctrl[1]), "    else:", *protocol(c0)]
    row += [f"    D[i, {r}] = d{r}" for r in range(n + nc)]
    width = range(p + g)
    gather = [f"    gi{r} = G[i, {r}]" for r in width] + [f"    n{r} = 0.0" for r in width]
    gather += ["    for e in range(indptr[i], indptr[i + 1]):", "        j = indices[e]",
               "        w = data[e]"]  # fmt: skip
    gather += [f"        n{r} += w * (gi{r} - G[j, {r}])" for r in width]
    own = [f"    n{r} = G[i, {r}]" for r in width]
    iota_i = ["    iota_i = iota[i]"]
    link, held_at, exchange_at = map(_used, (link, held_at, exchange_at))

    # every link's term (every agent's input) at its own delayed time, where all lie on
    # one piece of the history
    def hermite(delay: str) -> list[str]:
        return [f"    w0, h10, w2, h11 = hermite_weights((t - {delay} - t0) * ih)",
                "    w1, w3 = h10 * h, h11 * h"]  # fmt: skip

    on_piece = [f"    n{r} = 0.0" for r in width]
    on_piece += ["    for e in range(indptr[i], indptr[i + 1]):",
                 *("    " + line for line in hermite("tau_e[e]")),
                 "        j = indices[e]", "        w = weight[e]"]  # fmt: skip
    terms = _used(ends + [f"    n{r} += w * (g{r}i - g{r}j)" for r in width])
    on_piece += ["    " + line for line in terms] + [f"    out[i, {r}] = n{r}" for r in width]
    inputs_on = hermite("tau_in[i]") + inputs_at
    passes = [_pass("gathered", iota_i + gather + row), _pass("summed", iota_i + own + row),
              _pass("links", on_piece), _pass("inputs", inputs_on)]  # fmt: skip
    place = "Hy, Hf, a, b, w0, w1, w2, w3"
    return (
        f"\n\nDELAY_EXCHANGE = {p + g}\n"
        '\n\n@njit(cache=True, inline="always")\ndef delay_exchange(Z, i, G, k, PR):\n'
        '    """G[k] = [C x̃, ξ] of the state Z[i] = [x̃, x_c]."""\n' + "\n".join(exchange) + "\n"
        f'\n\n@njit(cache=True, inline="always")\ndef delay_exchange_at({place}, i, G, k, PR):\n'
        '    """G[k] = [C x̃, ξ] of agent i\'s state at a place of the history."""\n'
        + "\n".join(exchange_at)
        + "\n"
        f'\n\n@njit(cache=True, inline="always")\ndef delay_link_at({place}, i, j, w, out, PR):\n'
        '    """out[i] += w (G_i - G_j) of agents i and j at a place of the history."""\n'
        + "\n".join(link)
        + "\n"
        '\n\n@njit(cache=True, inline="always")\ndef delay_input(Z, i, U, k, PR):\n'
        '    """U[k] = σ(F_c x_c) of the state Z[i] = [x̃, x_c] (an input, once delayed)."""\n'
        + "\n".join(held)
        + "\n"
        f'\n\n@njit(cache=True, inline="always")\ndef delay_input_at({place}, i, U, k, PR):\n'
        '    """U[k] = σ(F_c x_c) of agent i\'s state at a place of the history."""\n'
        + "\n".join(held_at)
        + "\n"
        + "".join(passes)
    )


#: The generated passes over the agents' rows: their arguments, and what they compute.
_PASSES = {
    "gathered": ("Y, G, U, indptr, indices, data, iota, D, PR",
                 "D = f(Y) for every agent from each agent's exchange G, its input U and its\n"
                 "    link to the reference iota."),
    "summed": ("Y, G, U, iota, D, PR",
               "D = f(Y) for every agent from its gathered differences of exchanges G, its\n"
               "    input U and its link to the reference iota."),
    "links": ("out, Hy, Hf, a, b, t0, ih, h, t, indptr, indices, tau_e, weight, PR",
              "out[i] = Σ_j a_ij (G_i - G_j)(t - τ_ij) for every agent, the delayed times all\n"
              "    on the cubic piece ``(a, b, t0, ih, h)`` of the history (see\n"
              "    ``_history.piece``); an undelayed link must be weighted 0."),
    "inputs": ("U, Hy, Hf, a, b, t0, ih, h, t, tau_in, PR",
               "U[i] = σ(F_c x_c,i(t - τ_i)) for every agent, the delayed times all on the\n"
               "    cubic piece ``(a, b, t0, ih, h)`` of the history; an undelayed agent's is\n"
               "    wrong."),
}  # fmt: skip


def _pass(kind: str, lines: list[str]) -> str:
    """The source of ``delay_{kind}`` (see :data:`_PASSES`): ``lines`` for each agent
    ``i``, their run-time constants ``PR[k]`` read once into locals before the loop (as
    the sums and the row are locals): the rows' pass at 10⁵ agents takes 1.03 ms,
    against 1.15 ms reading them in the loop (a store to ``D`` may change ``PR`` as far
    as the compiler knows) and 1.21 ms with the sums in an array too."""
    args, doc = _PASSES[kind]
    body = "\n".join("    " + line for line in lines)
    used = sorted({int(k) for k in re.findall(r"\bPR\[(\d+)\]", body)})
    head = "".join(f"    pr{k} = PR[{k}]\n" for k in used)
    return (
        f'\n\n@njit(cache=True)\ndef delay_{kind}({args}):\n    """{doc}"""\n{head}'
        f"    for i in range({args.split(',')[0]}.shape[0]):\n"
        + re.sub(r"\bPR\[(\d+)\]", r"pr\1", body)
        + "\n"
    )


def _plus(*terms: str) -> str:
    """The sum of ``terms`` without those that are ``0.0`` (a row of zeros)."""
    kept = [t for t in terms if t != "0.0"]
    return " + ".join(kept) if kept else "0.0"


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
