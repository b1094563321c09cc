"""The generated part of a compiled kernel: what depends on the system, and nothing else.

The compiled engine integrates the closed loop in *error coordinates*, where the network
part is linear and independent of the saturation (the separation behind the paper's
proofs):

partial-state, with ``ε = x - x_r - χ`` and ``ξ = x̂ - L̄ χ``::

    χ' = A χ + B σ(feedback χ) + c ξ
    ε' = A ε - c ξ
    ξ' = (A - FC) ξ + F (L̄ C ε) - c L̄ ξ

full-state, with ``ε = x - x_r - χ``::

    χ' = A χ + B σ(feedback χ) + c L̄ ε
    ε' = A ε - c L̄ ε

Each agent's row of the state is ``[χ, ε]`` or ``[χ, ε, ξ]``; agents exchange only
``C ε`` and ``ξ`` (partial-state) or ``ε`` (full-state), and the exosystem drops out.

For one system this module writes, as Python source, each agent's exchange, its row of the
right-hand side with the gathers over its in-neighbours, and the stages that fuse them
with a method's arithmetic, each agent's equations unrolled (a product with a zero entry is
not written at all). The numbers are entries ``PR[k]`` of a parameter vector passed at run
time (``values="runtime"``, the default: one compilation serves every gain of one agent)
or literals (``values="literal"``). Everything else is fixed code (:mod:`._loop` and the
method modules), which :mod:`._cache` appends.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import integrate

from ...._design import Design
from ..._outcome import Status

__all__ = ["VALUES", "generated_source"]

VALUES = ("literal", "runtime")
#: The decorator of a pass over the agents (``prange`` runs on threads when PARALLEL).
_PASS = "@njit(cache=True, parallel=PARALLEL)"


class _Constants:
    """How the generated source writes the system's numbers: as literals
    (``values="literal"``) or as entries ``PR[k]`` of a run-time parameter vector
    (``values="runtime"``: the source, and so the compiled code, depends only on the
    dimensions and the pattern of nonzero entries, and serves every design that shares
    them)."""

    def __init__(self, values: str) -> None:
        if values not in VALUES:
            raise ValueError(f"`values` must be one of {VALUES}, got {values!r}")
        self.literal = values == "literal"
        self.values: list[float] = []

    def __call__(self, v: float) -> str:
        v = float(v)
        if self.literal:
            return f"({v!r})"
        self.values.append(v)
        return f"PR[{len(self.values) - 1}]"

    def lin(self, M: NDArray[np.float64], names: list[str]) -> list[str]:
        """``M @ names`` as one expression per row; zero entries are left out."""
        rows = []
        for r in range(M.shape[0]):
            terms = [f"{self(M[r, c])}*{names[c]}" for c in range(M.shape[1]) if M[r, c]]
            rows.append(" + ".join(terms) if terms else "0.0")
        return rows


def generated_source(
    design: Design,
    levels: NDArray[np.float64],
    *,
    part: str,
    pieces: tuple[str, ...],
    values: str = "runtime",
    parallel: bool = False,
) -> tuple[str, NDArray[np.float64]]:
    """The generated part of a kernel module, and its parameter vector (empty for literals).

    ``part="full"``: rows ``[χ, ε(, ξ)]``; ``"network"``: rows ``[ε(, ξ)]`` (the linear
    network part alone). Always ``exchange_row`` and ``derivative``; ``pieces`` adds
    ``"stages"`` (``stage1`` ... ``stage6``), ``"rkc_stage"`` and ``"chi_f"`` (the
    per-agent ``χ`` of the multirate method, ``part="network"`` only). ``parallel``: the
    passes over the agents run on Numba's threads (``prange``).
    """
    A, B, C = design.agent.A, design.agent.B, design.agent.C
    n, m, p = design.agent.n, design.agent.m, design.agent.p
    K = design.feedback
    partial = design.coupling == "partial"
    network = part == "network"
    const = _Constants(values)
    c = const(design.coupling_gain)
    off = 0 if network else n
    chi = [f"y{k}" for k in range(n)]
    eps = [f"y{off + k}" for k in range(n)]
    xi = [f"y{off + n + k}" for k in range(n)] if partial else []
    width = (0 if network else len(chi)) + len(eps) + len(xi)

    def loads(array: str) -> list[str]:
        return [f"    y{k} = {array}[i, {k}]" for k in range(width)]

    load = loads("Y")

    # exchanged values of one agent
    exch = const.lin(C, eps) + xi if partial else list(eps)
    g = len(exch)
    exch_lines = [f"    G[i, {k}] = {e}" for k, e in enumerate(exch)]

    # right-hand side of one agent, the network sums `net{k}` already gathered
    s_names = [f"s{k}" for k in range(m)]
    lines = [f"    u{r} = {e}" for r, e in enumerate(const.lin(K, chi))]
    for r in range(m):
        lev = const(levels[r])
        lines.append(f"    s{r} = min(max(u{r}, -{lev}), {lev})")
    u_lines = list(lines)
    net = [f"net{k}" for k in range(g)]
    Bs = const.lin(B, s_names)
    Ax = const.lin(A, chi)
    Ae = const.lin(A, eps)
    chi_own = [f"{Ax[k]} + {Bs[k]}" for k in range(n)]  # all of χ' but the coupling
    couple = [f"{c}*{xi[k]}" for k in range(n)] if partial else [f"{c}*{net[k]}" for k in range(n)]
    out = [f"{chi_own[k]} + {couple[k]}" for k in range(n)]
    if partial:
        F = design.gains.F
        assert F is not None
        AFC = const.lin(A - F @ C, xi)
        Fz = const.lin(F, net[:p])
        out += [f"{Ae[k]} - {c}*{xi[k]}" for k in range(n)]
        out += [f"{AFC[k]} + {Fz[k]} - {c}*{net[p + k]}" for k in range(n)]
    else:
        out += [f"{Ae[k]} - {c}*{net[k]}" for k in range(n)]
    if network:  # the network part does not see χ
        out, lines = out[n:], []
    rhs_lines = lines + [f"    D[i, {k}] = {e}" for k, e in enumerate(out)]
    local_rhs = lines + [f"    d{k} = {e}" for k, e in enumerate(out)]
    gather = "\n".join(
        [f"        net{k} = 0.0" for k in range(g)]
        + ["        for q in range(indptr[i], indptr[i + 1]):"]
        + ["            j = indices[q]", "            w = data[q]"]
        + [f"            net{k} += w * {{G}}[j, {k}]" for k in range(g)]
    )
    header = (
        "# generated by scalesync for one system and method; do not edit\n"
        "from __future__ import annotations\n\nimport math\n\n"
        "import numpy as np\nfrom numba import njit, prange\n\n"
        f"WIDTH = {width}\nEXCHANGE = {g}\nN_STATE = {n}\nPARALLEL = {parallel}\n"
        + "".join(f"{s.name} = {s.code}\n" for s in Status)
        + "GO_ON = -1\n"
    )

    def indent(text: str, by: int) -> str:
        return "\n".join(" " * by + line for line in text.split("\n"))

    chunks = [
        header,
        '\n\n@njit(cache=True, inline="always")\ndef exchange_row(Y, G, i, PR):\n'
        + "\n".join(load + exch_lines)
        + "\n",
        f"\n\n{_PASS}\ndef derivative(Y, G, indptr, indices, data, D, PR):\n"
        '    """D = f(Y), with G holding the exchanged values of Y."""\n'
        "    for i in prange(Y.shape[0]):\n"
        + gather.format(G="G")
        + "\n"
        + indent("\n".join(load), 4)
        + "\n"
        + indent("\n".join(rhs_lines), 4)
        + "\n",
    ]
    if "stages" in pieces:
        chunks.append(_stages(width, load, local_rhs, gather.format(G="Gin")))
    if "rkc_stage" in pieces:
        chunks.append(_chebyshev_stage(width, loads("Yj1"), local_rhs, gather.format(G="Gin")))
    if "chi_f" in pieces:
        if not network:
            raise ValueError("`chi_f` is generated for the network part only")
        f_lines = [f"    y{k} = xs[{k}]" for k in range(n)]
        f_lines += u_lines
        f_lines += [f"    out[{k}] = {chi_own[k]} + fv[{k}]" for k in range(n)]
        chunks.append(
            "\n\n@njit(cache=True)\ndef chi_f(xs, fv, out, PR):\n"
            '    """out = A chi + B sat(feedback chi) + fv, for one agent."""\n'
            + "\n".join(f_lines)
            + "\n"
        )
    params = np.array(const.values, dtype=np.float64)
    return "".join(chunks), params


def _stages(width: int, load: list[str], local_rhs: list[str], gather: str) -> str:
    """``stage1`` ... ``stage6``: one Dormand-Prince stage each, fused with what follows.

    ``stage{s}`` sets ``k{s} = f(Y)`` and then, row by row, the next stage point
    ``Y = W + h Σ a k`` with its exchange (the new point for ``s = 5``), or, for ``s = 6``,
    the error estimate summed per group. The coefficients are literals.
    """
    tab_a, tab_b, tab_e = integrate.RK45.A, integrate.RK45.B, integrate.RK45.E
    ns = tab_b.size
    S = range(width)
    pad = " " * 8
    chunks = []
    for s in range(1, ns + 1):
        ks = ", ".join(f"k{j}" for j in range(s + 1))
        head = (
            f"\n\n{_PASS}\n"
            f"def stage{s}(Y, Gin, Gout, W, {ks}, h, indptr, indices, data, atol, rtol, "
            f"gstart, errsq, status, PR):\n"
            f"    big = 0.0\n"
            f"    for b in range(gstart.size - 1):\n"
            f"        acc_b = 0.0\n"
            f"        for i in prange(gstart[b], gstart[b + 1]):\n"
        )
        body = ["    " + gather.replace("\n", "\n    ")]
        body += [pad + line for line in load]
        body += [pad + line for line in local_rhs]
        body += [f"{pad}    k{s}[i, {q}] = d{q}" for q in S]
        if s < ns:
            coef = tab_a[s + 1, : s + 1] if s < ns - 1 else tab_b
            for q in S:
                terms = [f"({float(coef[j])!r})*k{j}[i, {q}]" for j in range(s) if coef[j]]
                if coef[s]:
                    terms.append(f"({float(coef[s])!r})*d{q}")
                body.append(f"{pad}    Y[i, {q}] = W[i, {q}] + h*({' + '.join(terms) or '0.0'})")
            body.append(f"{pad}    exchange_row(Y, Gout, i, PR)")
        else:  # the error estimate: each agent's share, then the reductions
            body += [f"{pad}    acc_i = 0.0", f"{pad}    big_i = 0.0"]
            for q in S:
                terms = [f"({float(tab_e[j])!r})*k{j}[i, {q}]" for j in range(s) if tab_e[j]]
                terms.append(f"({float(tab_e[s])!r})*d{q}")
                body += [
                    f"{pad}    e = {' + '.join(terms)}",
                    f"{pad}    wo = abs(W[i, {q}])",
                    f"{pad}    wn = abs(y{q})",
                    f"{pad}    if not (wn <= big_i):",
                    f"{pad}        big_i = wn",
                    f"{pad}    r = h * e / (atol + rtol * max(wo, wn))",
                    f"{pad}    acc_i += r * r",
                ]
            body += [f"{pad}    acc_b += acc_i", f"{pad}    big = max(big, big_i)"]
        tail = (
            [f"        errsq[b] = acc_b / ((gstart[b + 1] - gstart[b]) * {width})"]
            if s == ns
            else []
        )
        tail += ["    status[0] = big", "    status[1] = 0.0 if big < 1e300 else 1.0"]
        chunks.append(head + "\n".join(body) + "\n" + "\n".join(tail) + "\n")
    return "".join(chunks)


def _chebyshev_stage(width: int, load: list[str], local_rhs: list[str], gather: str) -> str:
    """``rkc_stage``: one stage of Runge-Kutta-Chebyshev, fused with its derivative.

    ``Yj = (1 - mu - nu) Y0 + mu Yj1 + nu Yj2 + mut h f(Yj1) + gt h F0`` row by row, with
    ``f(Yj1)`` gathered from ``Gin`` and the exchange of ``Yj`` written to ``Gout``.
    """
    pad = " " * 8
    body = ["    " + gather.replace("\n", "\n    ")]
    body += [pad + line for line in load]
    body += [pad + line for line in local_rhs]
    for q in range(width):
        body.append(
            f"{pad}    Yj[i, {q}] = w0 * Y0[i, {q}] + mu * y{q} + nu * Yj2[i, {q}]"
            f" + mut * h * d{q} + gt * h * F0[i, {q}]"
        )
    body.append(f"{pad}    exchange_row(Yj, Gout, i, PR)")
    head = (
        f"\n\n{_PASS}\n"
        "def rkc_stage(Yj1, Gin, Yj2, Y0, F0, Yj, Gout, mu, nu, mut, gt, h, indptr, indices, "
        "data, PR):\n"
        "    w0 = 1.0 - mu - nu\n"
        "    for i in prange(Y0.shape[0]):\n"
    )
    return head + "\n".join(body) + "\n"
