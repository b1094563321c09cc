"""Compiled kernels for the fast engine, generated per system with its matrices as constants.

The fast engine integrates the closed loop in *error coordinates*, where the network part
is linear and independent of the saturation (the separation behind the paper's proofs):

partial-state, with ``ε = x - x_r - χ`` and ``ξ = x̂ - L̄ χ``::

    χ' = A χ + B σ(feedback χ) + c ξ
    ε' = A ε - c ξ
    ξ' = (A - FC) ξ + F (L̄ C ε) - c L̄ ξ

full-state, with ``ε = x - x_r - χ``::

    χ' = A χ + B σ(feedback χ) + c L̄ ε
    ε' = A ε - c L̄ ε

Each agent's row of the state is ``[χ, ε]`` or ``[χ, ε, ξ]``; agents exchange only
``C ε`` and ``ξ`` (partial-state) or ``ε`` (full-state), and the exosystem drops out.

For one system the module below is written out as Python source, each agent's equations
unrolled (a product with a zero entry is not written at all), compiled by Numba and cached
on disk (``SCALESYNC_CACHE_DIR``, default ``~/.cache/scalesync``), so a second process
loads it in milliseconds. The numbers are entries ``PR[k]`` of a parameter vector passed
at run time (``values="runtime"``, the default: one compilation serves every gain of one
agent) or literals (``values="literal"``). The integrator is Dormand-Prince 5(4) with
SciPy's step-size control, its stages fused with the gathers over each agent's
in-neighbours.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np
from numpy.typing import NDArray
from scipy import integrate

from .._design import Design

__all__ = ["VALUES", "Kernel", "kernel_for"]

VALUES = ("literal", "runtime")


@dataclass(frozen=True, eq=False)
class Kernel:
    """A compiled kernel: its module, the layout of one agent's row and the parameter
    vector its functions take last (``PR``; one unused entry when the numbers are
    literals)."""

    module: ModuleType
    n: int
    partial: bool
    params: NDArray[np.float64]

    @property
    def width(self) -> int:
        """States per agent in error coordinates: ``2n`` or ``3n``."""
        return (3 if self.partial else 2) * self.n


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


def _source(
    design: Design,
    levels: NDArray[np.float64],
    part: str = "full",
    values: str = "runtime",
    parallel: bool = False,
) -> tuple[str, NDArray[np.float64]]:
    """Source of the kernel module and its parameter vector (empty for literals).

    ``part="full"``: rows ``[χ, ε(, ξ)]``; ``"network"``: rows ``[ε(, ξ)]`` (the linear
    network part alone) and the per-agent ``χ`` integrator of the multirate method.
    ``parallel``: the passes over the agents (stages, gathers, the per-agent ``χ``) run on
    Numba's threads (``prange``); without it ``prange`` is ``range``."""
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
    load = [f"    y{k} = Y[i, {k}]" for k in range(width)]

    # exchanged values of one agent
    if partial:
        exch = const.lin(C, eps) + xi
    else:
        exch = list(eps)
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
        + [f"            net{k} += w * G[j, {k}]" for k in range(g)]
    )
    header = (
        f"# generated by scalesync for one system; do not edit\n"
        f"WIDTH = {width}\nEXCHANGE = {g}\nN_STATE = {n}\nPARALLEL = {parallel}\n"
    )

    def indent(text: str, by: int) -> str:
        return "\n".join(" " * by + line for line in text.split("\n"))

    stages = _stages(width, load, local_rhs, gather.replace("G[j", "Gin[j"))
    body = (
        _TEMPLATE.replace("@@EXCHANGE@@", "\n".join(load + exch_lines))
        .replace("@@LOAD@@", indent("\n".join(load), 4))
        .replace("@@GATHER@@", gather)
        .replace("@@RHS@@", indent("\n".join(rhs_lines), 4))
    )
    tail = _chebyshev_stage(width, load, local_rhs, gather)
    if network:
        f_lines = [f"    y{k} = xs[{k}]" for k in range(n)]
        f_lines += u_lines
        f_lines += [f"    out[{k}] = {chi_own[k]} + fv[{k}]" for k in range(n)]
        tail += (
            "\n\n@njit(cache=True)\ndef chi_f(xs, fv, out, PR):\n"
            '    """out = A chi + B sat(feedback chi) + fv, for one agent."""\n'
            + "\n".join(f_lines)
            + "\n"
        )
    params = np.array(const.values, dtype=np.float64)
    jit = "@njit(cache=True, parallel=True)" if parallel else "@njit(cache=True)"
    return (header + body + stages + tail).replace("@@PASS@@", jit), params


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
            f"\n\n@@PASS@@\n"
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
    body = ["    " + gather.replace("G[j", "Gin[j").replace("\n", "\n    ")]
    body += [pad + line.replace("Y[i", "Yj1[i") for line in load]
    body += [pad + line for line in local_rhs]
    for q in range(width):
        body.append(
            f"{pad}    Yj[i, {q}] = w0 * Y0[i, {q}] + mu * y{q} + nu * Yj2[i, {q}]"
            f" + mut * h * d{q} + gt * h * F0[i, {q}]"
        )
    body.append(f"{pad}    exchange_row(Yj, Gout, i, PR)")
    head = (
        "\n\n@@PASS@@\n"
        "def rkc_stage(Yj1, Gin, Yj2, Y0, F0, Yj, Gout, mu, nu, mut, gt, h, indptr, indices, "
        "data, PR):\n"
        "    w0 = 1.0 - mu - nu\n"
        "    for i in prange(Y0.shape[0]):\n"
    )
    return head + "\n".join(body) + "\n"


# The driver: the same for every system, written once; @@...@@ are filled in per system.
_TEMPLATE = '''
import math
import numpy as np
from numba import njit, prange


@njit(cache=True, inline="always")
def exchange_row(Y, G, i, PR):
@@EXCHANGE@@


@@PASS@@
def exchange(Y, G, PR):
    for i in prange(Y.shape[0]):
        exchange_row(Y, G, i, PR)


@@PASS@@
def derivative(Y, G, indptr, indices, data, D, PR):
    """D = f(Y), with G holding the exchanged values of Y."""
    for i in prange(Y.shape[0]):
@@GATHER@@
@@LOAD@@
@@RHS@@


@@PASS@@
def first(W, K, slot, a10, h, Y, G, PR):
    """Y = W + h a10 K[slot[0]] and its exchange."""
    N, S = W.shape
    D = K[slot[0]]
    for i in prange(N):
        for q in range(S):
            Y[i, q] = W[i, q] + h * a10 * D[i, q]
        exchange_row(Y, G, i, PR)


@njit(cache=True)
def dense(W, K, slot, P, x, h, out, lo, hi):
    """Dormand-Prince dense output at fraction x of the last step, rows lo..hi-1."""
    ns, order = P.shape
    wts = np.zeros(ns)
    for j in range(ns):
        acc = 0.0
        xp = 1.0
        for r in range(order):
            xp *= x
            acc += P[j, r] * xp
        wts[j] = acc
    S = W.shape[1]
    for i in range(lo, hi):
        for q in range(S):
            acc = 0.0
            for j in range(ns):
                acc += wts[j] * K[slot[j], i, q]
            out[i, q] = W[i, q] + h * acc


@njit(cache=True)
def sync_error(Y, gstart, out):
    """out[b] = max over the agents of group b of ||chi_i + eps_i||."""
    n = N_STATE
    for b in range(gstart.size - 1):
        worst = 0.0
        for i in range(gstart[b], gstart[b + 1]):
            acc = 0.0
            for k in range(n):
                v = Y[i, k] + Y[i, n + k]
                acc += v * v
            if acc > worst:
                worst = acc
        out[b] = math.sqrt(worst)


@njit(cache=True)
def _group_error(W, K, slot, P, h, x, lo, hi, buf):
    n = N_STATE
    dense(W, K, slot, P, x, h, buf, lo, hi)
    worst = 0.0
    for i in range(lo, hi):
        acc = 0.0
        for k in range(n):
            v = buf[i, k] + buf[i, n + k]
            acc += v * v
        if acc > worst:
            worst = acc
    return math.sqrt(worst)


@njit(cache=True)
def locate(W, K, slot, P, h, lo, hi, target, buf):
    """Fraction x of the last step where the group's error crosses `target` (Illinois)."""
    a, b = 0.0, 1.0
    fa = _group_error(W, K, slot, P, h, a, lo, hi, buf) - target
    fb = _group_error(W, K, slot, P, h, b, lo, hi, buf) - target
    side = 0
    for _ in range(60):
        if fa == fb:
            break
        x = b - fb * (b - a) / (fb - fa)
        fx = _group_error(W, K, slot, P, h, x, lo, hi, buf) - target
        if fx > 0:
            a, fa = x, fx
            if side == -1:
                fb *= 0.5
            side = -1
        else:
            b, fb = x, fx
            if side == 1:
                fa *= 0.5
            side = 1
        if b - a < 1e-12:
            break
    return b


@njit(cache=True)
def _thin(rec_t, rec_err, rec_states, rec_next, state):
    """Keep the first and every other record, and the last; double the spacing."""
    cnt = rec_next[0]
    smallest = np.inf
    for r in range(1, cnt):
        smallest = min(smallest, rec_t[r] - rec_t[r - 1])
    k = 0
    for r in range(0, cnt - 1, 2):
        rec_t[k] = rec_t[r]
        rec_err[:, k] = rec_err[:, r]
        if rec_states.shape[0] > 0:
            rec_states[k] = rec_states[r]
        k += 1
    rec_t[k] = rec_t[cnt - 1]
    rec_err[:, k] = rec_err[:, cnt - 1]
    if rec_states.shape[0] > 0:
        rec_states[k] = rec_states[cnt - 1]
    rec_next[0] = k + 1
    state[6] = 2.0 * max(state[6], smallest)


@njit(cache=True)
def _record(Z, t, r, gstart, scale, rec_t, rec_err, rec_states, g_new):
    rec_t[r] = t
    sync_error(Z, gstart, g_new)
    for b in range(gstart.size - 1):
        rec_err[b, r] = g_new[b] / scale[b]
    if rec_states.shape[0] > 0:
        rec_states[r, :, :] = Z


@njit(cache=True)
def _record_step(Z, t, t_final, gstart, scale, rec_t, rec_err, rec_states, rec_next, state,
                 g_new):
    """Record the end of an accepted step at least state[6] after the last record (and
    the horizon); thin by halves when the record is full."""
    if t - rec_t[rec_next[0] - 1] >= state[6] or t >= t_final:
        _record(Z, t, rec_next[0], gstart, scale, rec_t, rec_err, rec_states, g_new)
        rec_next[0] += 1
        if rec_next[0] == rec_t.size:
            _thin(rec_t, rec_err, rec_states, rec_next, state)


@njit(cache=True)
def _stop_code(t, h, t_final, steps, max_steps):
    """Why a driver stops before its next step: 0 t_final reached, 2 max_steps taken,
    3 step size underflow; -1: go on."""
    if t >= t_final:
        return 0
    if steps >= max_steps:
        return 2
    if h < 10.0 * abs(np.nextafter(t, np.inf) - t):
        return 3
    return -1


@njit(cache=True)
def _grow(err, rejected):
    """SciPy's step factor after an accepted Dormand-Prince step (error norm err < 1)."""
    factor = 10.0 if err == 0.0 else min(10.0, 0.9 * err ** -0.2)
    return min(1.0, factor) if rejected else factor


@njit(cache=True)
def _shrink(err):
    """SciPy's step factor after a rejected Dormand-Prince step (error norm err >= 1)."""
    return max(0.2, 0.9 * err ** -0.2)


@njit(cache=True)
def _fsal(slot, ns):
    """After an accepted step the last stage is the next step's first: swap their slots."""
    k0 = slot[0]
    slot[0] = slot[ns]
    slot[ns] = k0


@njit(cache=True)
def dp_step(W, Y, K, slot, G, a10, h, indptr, indices, data, atol, rtol, gstart, errsq,
            status, PR):
    """One Dormand-Prince step from W: Y becomes the new point, K[slot[0..6]] its stages,
    errsq each group's squared error norm (status: max |Y|, non-finite)."""
    first(W, K, slot, a10, h, Y, G[1], PR)
    k0, k1, k2, k3 = K[slot[0]], K[slot[1]], K[slot[2]], K[slot[3]]
    k4, k5, k6 = K[slot[4]], K[slot[5]], K[slot[6]]
    G0, G1 = G[0], G[1]
    csr = (indptr, indices, data, atol, rtol, gstart, errsq, status, PR)
    stage1(Y, G1, G0, W, k0, k1, h, *csr)
    stage2(Y, G0, G1, W, k0, k1, k2, h, *csr)
    stage3(Y, G1, G0, W, k0, k1, k2, k3, h, *csr)
    stage4(Y, G0, G1, W, k0, k1, k2, k3, k4, h, *csr)
    # Y becomes the new point; then its derivative and the error estimate
    stage5(Y, G1, G0, W, k0, k1, k2, k3, k4, k5, h, *csr)
    stage6(Y, G0, G1, W, k0, k1, k2, k3, k4, k5, k6, h, *csr)


@njit(cache=True)
def advance(W_io, Y_io, K, slot, G, indptr, indices, data, gstart, atol, rtol,
            tab_a, tab_b, tab_e, tab_p,
            state, t_final, max_steps, adaptive,
            scale, level, g_now, t_event, done, stop_all,
            rec_t, rec_err, rec_states, rec_next, buf, PR):
    """Dormand-Prince steps from t = state[0] with step state[1] until t_final, the event
    or max_steps. K[slot[0]] holds f(W) on entry (FSAL); slot is updated in place.

    Returns 0 (t_final reached), 1 (the event fired for the only group, or for every
    group with stop_all), 2 (max_steps taken), 3 (step size underflow) or 4 (non-finite
    state). state = [t, h, n_accepted, n_rejected, -, max |W|, record spacing]."""
    N, S = W_io.shape
    W = W_io
    Y = Y_io
    swapped = False
    nB = gstart.size - 1
    t = state[0]
    h = state[1]
    steps = 0
    rejected = False
    ns = tab_b.size
    errsq = np.zeros(nB)
    g_new = np.empty(nB)
    status = np.zeros(2)
    code = 0
    while True:
        code = _stop_code(t, h, t_final, steps, max_steps)
        if code >= 0:
            break
        h_use = min(h, t_final - t)
        dp_step(W, Y, K, slot, G, tab_a[1, 0], h_use, indptr, indices, data, atol, rtol, gstart,
                errsq, status, PR)
        if status[1] != 0.0:
            code = 4
            break
        err = 0.0
        for b in range(nB):
            if not (errsq[b] <= err):
                err = errsq[b]
        err = math.sqrt(err)
        if not (err < 1e300):
            code = 4
            break
        if err < 1.0:
            factor = _grow(err, rejected)
            t_old = t
            t = t + h_use
            if t_final - t < 1e-13 * max(1.0, abs(t_final)):
                t = t_final
            # records: every step (thinned by halves when full), or on the dense output
            if adaptive:
                _record_step(Y, t, t_final, gstart, scale, rec_t, rec_err, rec_states, rec_next,
                             state, g_new)
            while not adaptive and rec_next[0] < rec_t.size and rec_t[rec_next[0]] <= t:
                x = (rec_t[rec_next[0]] - t_old) / h_use
                dense(W, K, slot, tab_p, x, h_use, buf, 0, N)
                _record(buf, rec_t[rec_next[0]], rec_next[0], gstart, scale, rec_t, rec_err,
                        rec_states, g_new)
                rec_next[0] += 1
            # the event, per group
            fired = False
            x_event = 1.0
            if level > 0.0:
                sync_error(Y, gstart, g_new)
                for b in range(nB):
                    gn = g_new[b] / scale[b] - level
                    if done[b] == 0 and g_now[b] > 0.0 >= gn:
                        x = locate(W, K, slot, tab_p, h_use, gstart[b], gstart[b + 1],
                                   level * scale[b], buf)
                        t_event[b] = t_old + x * h_use
                        done[b] = 1
                        fired = True
                        x_event = x
                    g_now[b] = gn
            state[2] += 1
            state[5] = status[0]
            steps += 1
            if fired and nB == 1:
                # stop at the event: the state there, on the dense output
                dense(W, K, slot, tab_p, x_event, h_use, Y, 0, N)
                t = t_old + x_event * h_use
            # accept: the new point becomes W, the last stage the first (FSAL)
            W, Y = Y, W
            swapped = not swapped
            _fsal(slot, ns)
            h = h_use * factor
            rejected = False
            if fired:
                if nB == 1:
                    code = 1
                    break
                alldone = True
                for b in range(nB):
                    if done[b] == 0:
                        alldone = False
                if stop_all and alldone:
                    code = 1
                    break
        else:
            h = h_use * _shrink(err)
            rejected = True
            state[3] += 1
    if swapped:
        W_io[:, :] = W
    state[0] = t
    state[1] = h
    return code


@njit(cache=True)
def initial_step(W, f0, G, Y, f1, indptr, indices, data, rtol, atol, PR):
    """SciPy's starting step for order 5 (Hairer, Norsett & Wanner, II.4)."""
    N, S = W.shape
    d0 = 0.0
    d1 = 0.0
    for i in range(N):
        for q in range(S):
            sc = atol + abs(W[i, q]) * rtol
            d0 += (W[i, q] / sc) ** 2
            d1 += (f0[i, q] / sc) ** 2
    d0 = math.sqrt(d0 / (N * S))
    d1 = math.sqrt(d1 / (N * S))
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    for i in range(N):
        for q in range(S):
            Y[i, q] = W[i, q] + h0 * f0[i, q]
    exchange(Y, G, PR)
    derivative(Y, G, indptr, indices, data, f1, PR)
    d2 = 0.0
    for i in range(N):
        for q in range(S):
            sc = atol + abs(W[i, q]) * rtol
            d2 += ((f1[i, q] - f0[i, q]) / sc) ** 2
    d2 = math.sqrt(d2 / (N * S)) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** 0.2
    return min(100.0 * h0, h1)


@njit(cache=True)
def advance_each(W_all, gstart, indptr, indices, data, atol, rtol,
                 tab_a, tab_b, tab_e, tab_p, t_final, max_steps,
                 scale, level, rec_t, rec_err, codes, t_end, t_event, steps, PR):
    """Integrate every group (an independent network) on its own, with its own steps.

    Group b's rows W_all[gstart[b]:gstart[b+1]] hold its state (overwritten with the
    final one); its CSR rows index its own agents from 0. rec_err[b] gets its relative
    errors at rec_t (NaN after it stopped). codes, t_end, t_event, steps: per group.
    """
    S = W_all.shape[1]
    nB = gstart.size - 1
    T = rec_t.size
    slot = np.arange(7)
    one = np.zeros(2, dtype=np.int64)
    state = np.zeros(7)
    sc = np.ones(1)
    g_now = np.zeros(1)
    t_ev = np.zeros(1)
    done = np.zeros(1, dtype=np.int64)
    rec_next = np.zeros(1, dtype=np.int64)
    rec_row = np.empty((1, T))
    for b in range(nB):
        lo, hi = gstart[b], gstart[b + 1]
        n_b = hi - lo
        W = np.empty((n_b, S))
        Y = np.empty((n_b, S))
        buf = np.empty((n_b, S))
        K = np.empty((7, n_b, S))
        G = np.empty((2, n_b, EXCHANGE))
        empty_states = np.empty((0, n_b, S))
        W[:, :] = W_all[lo:hi]
        ip = indptr[lo:hi + 1] - indptr[lo]
        ix = indices[indptr[lo]:indptr[hi]].copy()
        dt = data[indptr[lo]:indptr[hi]].copy()
        one[1] = n_b
        for j in range(7):
            slot[j] = j
        exchange(W, G[0], PR)
        derivative(W, G[0], ip, ix, dt, K[0], PR)
        h = initial_step(W, K[0], G[0], Y, K[1], ip, ix, dt, rtol, atol, PR)
        state[:] = 0.0
        state[1] = min(h, t_final)
        sc[0] = scale[b]
        sync_error(W, one, g_now)
        rec_row[0, :] = np.nan
        rec_next[0] = 0
        while rec_next[0] < T and rec_t[rec_next[0]] <= 0.0:
            rec_row[0, rec_next[0]] = g_now[0] / sc[0]
            rec_next[0] += 1
        g_now[0] = g_now[0] / sc[0] - level
        t_ev[0] = np.nan
        done[0] = 0
        code = advance(W, Y, K, slot, G, ip, ix, dt, one, atol, rtol,
                       tab_a, tab_b, tab_e, tab_p, state, t_final, max_steps, False,
                       sc, level, g_now, t_ev, done, True,
                       rec_t, rec_row, empty_states, rec_next, buf, PR)
        W_all[lo:hi] = W
        rec_err[b, :] = rec_row[0]
        codes[b] = code
        t_end[b] = state[0]
        t_event[b] = t_ev[0]
        steps[b] = state[2] + state[3]


@njit(cache=True)
def hermite(W, F0, Z, F1, h, x, out):
    """Cubic Hermite interpolant of a step from (W, F0) to (Z, F1) at fraction x."""
    N, S = W.shape
    for i in range(N):
        for q in range(S):
            d = Z[i, q] - W[i, q]
            out[i, q] = (W[i, q] + x * d + x * (x - 1.0) * ((1.0 - 2.0 * x) * d
                         + (x - 1.0) * h * F0[i, q] + x * h * F1[i, q]))


@njit(cache=True)
def advance_rkc(W, F0, Ybuf, F1, G, indptr, indices, data, atol, rtol, rho,
                state, t_final, max_steps, adaptive, scale, level, g_now, t_event,
                rec_t, rec_err, rec_states, rec_next, buf, PR):
    """Damped second-order Runge-Kutta-Chebyshev steps (Sommeijer, Shampine & Verwer
    1997) for one network: s stages for a stability interval of about 0.65 s**2, chosen
    each step from `rho`, a bound on the spectral radius of the Jacobian. Same codes and
    state layout as `advance` (state[4]: function evaluations; state[7]: most stages)."""
    N, S = W.shape
    gstart = np.array([0, N])
    t = state[0]
    h = state[1]
    steps = 0
    g_new = np.empty(1)
    code = 0
    eps = 2.0 / 13.0
    while True:
        code = _stop_code(t, h, t_final, steps, max_steps)
        if code >= 0:
            break
        h_use = min(h, t_final - t)
        s = max(2, 1 + int(math.sqrt(1.0 + 1.54 * h_use * rho)))
        w0 = 1.0 + eps / (s * s)
        T = np.zeros(s + 1)
        dT = np.zeros(s + 1)
        ddT = np.zeros(s + 1)
        T[0], T[1], dT[1] = 1.0, w0, 1.0
        for j in range(2, s + 1):
            T[j] = 2.0 * w0 * T[j - 1] - T[j - 2]
            dT[j] = 2.0 * T[j - 1] + 2.0 * w0 * dT[j - 1] - dT[j - 2]
            ddT[j] = 4.0 * dT[j - 1] + 2.0 * w0 * ddT[j - 1] - ddT[j - 2]
        w1 = dT[s] / ddT[s]
        b = np.zeros(s + 1)
        for j in range(2, s + 1):
            b[j] = ddT[j] / (dT[j] * dT[j])
        b[0] = b[2]
        b[1] = b[2]
        # stage 1
        Y1 = Ybuf[0]
        mut1 = b[1] * w1
        for i in range(N):
            for q in range(S):
                Y1[i, q] = W[i, q] + mut1 * h_use * F0[i, q]
        exchange(Y1, G[0], PR)
        p2 = -1  # index of Y_{j-2} in Ybuf; -1: W
        p1 = 0
        g_in = 0
        for j in range(2, s + 1):
            mu = 2.0 * b[j] * w0 / b[j - 1]
            nu = -b[j] / b[j - 2]
            mut = 2.0 * b[j] * w1 / b[j - 1]
            gt = -(1.0 - b[j - 1] * T[j - 1]) * mut
            o = 0
            while o == p1 or o == p2:
                o += 1
            Yj2 = W if p2 < 0 else Ybuf[p2]
            rkc_stage(Ybuf[p1], G[g_in], Yj2, W, F0, Ybuf[o], G[1 - g_in], mu, nu, mut, gt,
                      h_use, indptr, indices, data, PR)
            g_in = 1 - g_in
            p2, p1 = p1, o
        Z = Ybuf[p1]
        derivative(Z, G[g_in], indptr, indices, data, F1, PR)
        state[4] += s + 1
        if s > state[7]:
            state[7] = s
        acc = 0.0
        big = 0.0
        for i in range(N):
            for q in range(S):
                e = (12.0 * (W[i, q] - Z[i, q]) + 6.0 * h_use * (F0[i, q] + F1[i, q])) / 15.0
                wn = abs(Z[i, q])
                if not (wn <= big):
                    big = wn
                r = e / (atol + rtol * max(abs(W[i, q]), wn))
                acc += r * r
        if not (big < 1e300):
            code = 4
            break
        err = math.sqrt(acc / (N * S))
        if err <= 1.0:
            t_old = t
            t = t + h_use
            if t_final - t < 1e-13 * max(1.0, abs(t_final)):
                t = t_final
            if adaptive:
                _record_step(Z, t, t_final, gstart, scale, rec_t, rec_err, rec_states, rec_next,
                             state, g_new)
            while not adaptive and rec_next[0] < rec_t.size and rec_t[rec_next[0]] <= t:
                hermite(W, F0, Z, F1, h_use, (rec_t[rec_next[0]] - t_old) / h_use, buf)
                _record(buf, rec_t[rec_next[0]], rec_next[0], gstart, scale, rec_t, rec_err,
                        rec_states, g_new)
                rec_next[0] += 1
            fired = False
            if level > 0.0:
                sync_error(Z, gstart, g_new)
                gn = g_new[0] / scale[0] - level
                if g_now[0] > 0.0 >= gn:
                    lo, hi = 0.0, 1.0
                    for _ in range(50):
                        mid = 0.5 * (lo + hi)
                        hermite(W, F0, Z, F1, h_use, mid, buf)
                        sync_error(buf, gstart, g_new)
                        if g_new[0] / scale[0] > level:
                            lo = mid
                        else:
                            hi = mid
                    hermite(W, F0, Z, F1, h_use, hi, buf)
                    t_event[0] = t_old + hi * h_use
                    t = t_event[0]
                    fired = True
                g_now[0] = gn
            state[2] += 1
            state[5] = big
            steps += 1
            if fired:
                W[:, :] = buf
                code = 1
                break
            W[:, :] = Z
            F0[:, :] = F1
            h = h_use * min(10.0, max(0.1, 0.8 * max(err, 1e-10) ** (-1.0 / 3.0)))
        else:
            h = h_use * max(0.1, 0.8 * err ** (-1.0 / 3.0))
            state[3] += 1
    state[0] = t
    state[1] = h
    return code


@njit(cache=True)
def _force(fc, x, fv):
    """fv = the forcing polynomial fc (n, 5) at fraction x of the global step."""
    for k in range(fc.shape[0]):
        fv[k] = fc[k, 0] + x * (fc[k, 1] + x * (fc[k, 2] + x * (fc[k, 3] + x * fc[k, 4])))


@njit(cache=True)
def _forcing(WE, K, slot, P, h, i, Amat, cgain, partial, fc, ec):
    """The forcing of agent i's chi over the last global step, as a polynomial in the
    fraction x of the step: c xi(x) (partial-state) or A eps(x) - eps'(x) (full-state,
    = c (L eps)_i), from the step's Dormand-Prince dense output."""
    n = fc.shape[0]
    ns, order = P.shape
    off = n if partial else 0
    for k in range(n):
        ec[k, 0] = WE[i, off + k]
        for r in range(order):
            acc = 0.0
            for j in range(ns):
                acc += P[j, r] * K[slot[j], i, off + k]
            ec[k, r + 1] = h * acc
    if partial:
        for k in range(n):
            for r in range(order + 1):
                fc[k, r] = cgain * ec[k, r]
        return
    for k in range(n):
        for r in range(order + 1):
            acc = 0.0
            for l in range(n):
                acc += Amat[k, l] * ec[l, r]
            if r < order:
                acc -= (r + 1) * ec[k, r + 1] / h
            fc[k, r] = acc


@njit(cache=True)
def chi_agent(X, i, fc, h, t_end, delta, rtol, atol, tab_a, tab_b, tab_c, tab_e,
              kk, xs, ys, fv, PR):
    """Agent i's chi over [0, t_end] of the global step (length h), Dormand-Prince with
    its own steps (delta[i] on entry: the proposed step; on exit: the next proposal)."""
    n = X.shape[1]
    ns = tab_b.size
    for k in range(n):
        xs[k] = X[i, k]
    tau = 0.0
    d = delta[i]
    _force(fc, 0.0, fv)
    chi_f(xs, fv, kk[0], PR)
    rejected = False
    prop = d
    while t_end - tau > 1e-13 * max(1.0, h):
        if not rejected:
            prop = d
        d = min(d, t_end - tau)
        for st in range(1, ns):
            for k in range(n):
                acc = 0.0
                for j in range(st):
                    acc += tab_a[st, j] * kk[j, k]
                ys[k] = xs[k] + d * acc
            _force(fc, (tau + tab_c[st] * d) / h, fv)
            chi_f(ys, fv, kk[st], PR)
        for k in range(n):
            acc = 0.0
            for j in range(ns):
                acc += tab_b[j] * kk[j, k]
            ys[k] = xs[k] + d * acc
        _force(fc, (tau + d) / h, fv)
        chi_f(ys, fv, kk[ns], PR)
        err = 0.0
        for k in range(n):
            e = 0.0
            for j in range(ns + 1):
                e += tab_e[j] * kk[j, k]
            r = d * e / (atol + rtol * max(abs(xs[k]), abs(ys[k])))
            err += r * r
        err = math.sqrt(err / n)
        if err < 1.0:
            factor = _grow(err, rejected)
            clipped = d < prop
            tau += d
            for k in range(n):
                xs[k] = ys[k]
                kk[0, k] = kk[ns, k]
            d = prop if clipped else d * factor
            rejected = False
        else:
            d = d * _shrink(err)
            rejected = True
    for k in range(n):
        X[i, k] = xs[k]
    delta[i] = d


@@PASS@@
def _all_chi(X, WE, K, slot, P, h, t_end, delta, Amat, cgain, partial, rtol, atol,
             tab_a, tab_b, tab_c, tab_e, fc, ec, kk, xs, ys, fv, PR):
    """Every agent's chi over the step, in blocks of agents that each have their own
    scratch arrays (the blocks run on Numba's threads in the parallel kernel)."""
    N = X.shape[0]
    for blk in prange((N + 4095) // 4096):
        fcb, ecb, kkb = np.empty_like(fc), np.empty_like(ec), np.empty_like(kk)
        xsb, ysb, fvb = np.empty_like(xs), np.empty_like(ys), np.empty_like(fv)
        for i in range(blk * 4096, min(N, (blk + 1) * 4096)):
            _forcing(WE, K, slot, P, h, i, Amat, cgain, partial, fcb, ecb)
            chi_agent(X, i, fcb, h, t_end, delta, rtol, atol, tab_a, tab_b, tab_c, tab_e,
                      kkb, xsb, ysb, fvb, PR)


@njit(cache=True)
def _mr_error(X, Z):
    """max_i ||chi_i + eps_i|| with the network rows Z = [eps, ...]."""
    n = X.shape[1]
    worst = 0.0
    for i in range(X.shape[0]):
        acc = 0.0
        for k in range(n):
            v = X[i, k] + Z[i, k]
            acc += v * v
        if acc > worst:
            worst = acc
    return math.sqrt(worst)


@njit(cache=True)
def _mr_record(X, Z, t, r, scale, rec_t, rec_err, rec_states):
    rec_t[r] = t
    rec_err[0, r] = _mr_error(X, Z) / scale[0]
    if rec_states.shape[0] > 0:
        n = X.shape[1]
        for i in range(X.shape[0]):
            for k in range(n):
                rec_states[r, i, k] = X[i, k]
            for k in range(Z.shape[1]):
                rec_states[r, i, n + k] = Z[i, k]


@njit(cache=True)
def advance_mr(W_io, Y_io, K, slot, G, X, Xold, delta, dold, indptr, indices, data,
               atol, rtol, tab_a, tab_b, tab_c, tab_e, tab_p, Amat, cgain, partial,
               state, t_final, max_steps, adaptive, scale, level, g_now, t_event,
               rec_t, rec_err, rec_states, rec_next, buf, PR):
    """Multirate Dormand-Prince for one network: global steps on the linear network rows
    W = [eps(, xi)] (error-controlled on them alone; they never see the saturation), and
    after each accepted step every agent's chi integrated on its own steps, driven by the
    step's dense output. Same codes and state layout as `advance`."""
    N, S = W_io.shape
    n = X.shape[1]
    W = W_io
    Y = Y_io
    swapped = False
    gstart = np.array([0, N])
    t = state[0]
    h = state[1]
    steps = 0
    rejected = False
    ns = tab_b.size
    errsq = np.zeros(1)
    status = np.zeros(2)
    fc = np.zeros((n, tab_p.shape[1] + 1))
    ec = np.zeros((n, tab_p.shape[1] + 1))
    kk = np.zeros((ns + 1, n))
    xs = np.zeros(n)
    ys = np.zeros(n)
    fv = np.zeros(n)
    code = 0
    while True:
        code = _stop_code(t, h, t_final, steps, max_steps)
        if code >= 0:
            break
        h_use = min(h, t_final - t)
        if not adaptive and rec_next[0] < rec_t.size:
            h_use = min(h_use, rec_t[rec_next[0]] - t)  # land on the next record time
        clipped = h_use < h
        dp_step(W, Y, K, slot, G, tab_a[1, 0], h_use, indptr, indices, data, atol, rtol, gstart,
                errsq, status, PR)
        if status[1] != 0.0:
            code = 4
            break
        err = math.sqrt(errsq[0])
        if not (err < 1e300):
            code = 4
            break
        if err < 1.0:
            factor = _grow(err, rejected)
            t_old = t
            t = t + h_use
            if t_final - t < 1e-13 * max(1.0, abs(t_final)):
                t = t_final
            # every agent's chi over the step
            if level > 0.0:
                Xold[:, :] = X
                dold[:] = delta
            _all_chi(X, W, K, slot, tab_p, h_use, h_use, delta, Amat, cgain, partial, rtol,
                     atol, tab_a, tab_b, tab_c, tab_e, fc, ec, kk, xs, ys, fv, PR)
            big = 0.0
            for i in range(N):
                for k in range(n):
                    if not (abs(X[i, k]) <= big):
                        big = abs(X[i, k])
            if not (big < 1e300):
                code = 4
                break
            state[5] = max(status[0], big)
            if adaptive:
                if t - rec_t[rec_next[0] - 1] >= state[6] or t >= t_final:
                    _mr_record(X, Y, t, rec_next[0], scale, rec_t, rec_err, rec_states)
                    rec_next[0] += 1
                    if rec_next[0] == rec_t.size:
                        _thin(rec_t, rec_err, rec_states, rec_next, state)
            elif rec_next[0] < rec_t.size and rec_t[rec_next[0]] <= t:
                _mr_record(X, Y, rec_t[rec_next[0]], rec_next[0], scale, rec_t, rec_err,
                           rec_states)
                rec_next[0] += 1
            fired = False
            if level > 0.0:
                gn = _mr_error(X, Y) / scale[0] - level
                if g_now[0] > 0.0 >= gn:
                    lo, hi = 0.0, 1.0
                    for _ in range(40):
                        mid = 0.5 * (lo + hi)
                        X[:, :] = Xold
                        delta[:] = dold
                        _all_chi(X, W, K, slot, tab_p, h_use, mid * h_use, delta, Amat, cgain,
                                 partial, rtol, atol, tab_a, tab_b, tab_c, tab_e, fc, ec, kk,
                                 xs, ys, fv, PR)
                        dense(W, K, slot, tab_p, mid, h_use, buf, 0, N)
                        if _mr_error(X, buf) / scale[0] > level:
                            lo = mid
                        else:
                            hi = mid
                    X[:, :] = Xold
                    delta[:] = dold
                    _all_chi(X, W, K, slot, tab_p, h_use, hi * h_use, delta, Amat, cgain,
                             partial, rtol, atol, tab_a, tab_b, tab_c, tab_e, fc, ec, kk,
                             xs, ys, fv, PR)
                    dense(W, K, slot, tab_p, hi, h_use, Y, 0, N)
                    t = t_old + hi * h_use
                    t_event[0] = t
                    fired = True
                g_now[0] = gn
            state[2] += 1
            steps += 1
            W, Y = Y, W
            swapped = not swapped
            _fsal(slot, ns)
            h = max(h, h_use * factor) if clipped else h_use * factor
            rejected = False
            if fired:
                code = 1
                break
        else:
            h = h_use * _shrink(err)
            rejected = True
            state[3] += 1
    if swapped:
        W_io[:, :] = W
    state[0] = t
    state[1] = h
    return code
'''

_lock = threading.Lock()
_loaded: dict[str, ModuleType] = {}


def _cache_dir() -> Path:
    root = os.environ.get("SCALESYNC_CACHE_DIR")
    base = Path(root) if root else Path.home() / ".cache" / "scalesync"
    path = base / "kernels"
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".probe-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError:
        path = Path(tempfile.gettempdir()) / "scalesync-kernels"
        path.mkdir(parents=True, exist_ok=True)
    return path


def kernel_for(
    design: Design,
    saturation: NDArray[np.float64],
    part: str = "full",
    *,
    values: str = "runtime",
    parallel: bool = False,
) -> Kernel:
    """The compiled kernel of ``design`` with saturation levels ``saturation`` (cached);
    ``part="network"``: the multirate method's (see :func:`_source`). ``parallel``: its
    passes over the agents run on Numba's threads (a separate module, compiled on first
    use; on one thread it is slower than the serial one).

    ``values="literal"`` compiles the numbers into the code (fastest; one compilation per
    system). ``values="runtime"`` passes them in ``Kernel.params``: one compilation serves
    every design with the same dimensions and pattern of nonzero entries, as when a tuner
    or a campaign tries many gains of one agent.
    """
    source, params = _source(
        design, np.asarray(saturation, dtype=np.float64), part, values, parallel
    )
    key = hashlib.sha256(source.encode()).hexdigest()[:20]
    with _lock:
        if key not in _loaded:
            path = _cache_dir() / f"scalesync_kernel_{key}.py"
            if not path.exists() or path.read_text() != source:
                tmp = path.with_suffix(f".{os.getpid()}.tmp")
                tmp.write_text(source)
                os.replace(tmp, path)
            name = f"scalesync_kernel_{key}"
            spec = importlib.util.spec_from_file_location(name, path)
            assert spec is not None and spec.loader is not None
            module = importlib.util.module_from_spec(spec)
            sys.modules[name] = module
            spec.loader.exec_module(module)
            _loaded[key] = module
    # an empty parameter vector still needs its type: one float64 entry
    return Kernel(
        module=_loaded[key],
        n=design.agent.n,
        partial=design.coupling == "partial",
        params=params if params.size else np.zeros(1),
    )
