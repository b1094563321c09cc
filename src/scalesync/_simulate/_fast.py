"""The fast engine: compiled Dormand-Prince 5(4) in error coordinates (see ``_kernel``).

One integration may hold several independent networks (a block-diagonal ``L̄``, the
agents of network ``b`` in rows ``gstart[b]:gstart[b+1]``): the error norm is the worst
network's RMS norm, so every network is integrated to the tolerance it would get alone,
and each network has its own ``until`` event.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import integrate, sparse

from .._design import Design
from .._progress import time_bar
from ._kernel import Kernel, kernel_for

__all__ = [
    "CODES",
    "EachOutcome",
    "FastOutcome",
    "from_error",
    "integrate_each",
    "integrate_fast",
    "to_error",
]

Array = NDArray[np.float64]

#: Statuses of the compiled drivers' return codes.
CODES = {0: "finished", 1: "synchronized", 2: "budget", 3: "failed", 4: "diverged"}


def to_error(x: Array, xc: Array, xr: Array, Lbar: sparse.csr_array, partial: bool) -> Array:
    """Rows ``[χ, ε]`` or ``[χ, ε, ξ]`` from agents ``(N, n)``, controllers and ``x_r``.

    ``xr`` is ``(n,)`` or one row per agent ``(N, n)`` (batches of networks).
    """
    n = x.shape[1]
    chi = xc[:, -n:]
    eps = x - xr - chi
    if not partial:
        return np.ascontiguousarray(np.hstack([chi, eps]))
    xi = xc[:, :n] - Lbar @ chi
    return np.ascontiguousarray(np.hstack([chi, eps, xi]))


def from_error(W: Array, xr: Array, Lbar: sparse.csr_array, partial: bool) -> tuple[Array, Array]:
    """Agents ``x`` and controllers from rows ``W`` (inverse of :func:`to_error`)."""
    n = xr.shape[-1]
    chi, eps = W[:, :n], W[:, n : 2 * n]
    x = xr + chi + eps
    if not partial:
        return x, chi.copy()
    xhat = W[:, 2 * n :] + Lbar @ chi
    return x, np.hstack([xhat, chi])


@dataclass(frozen=True)
class FastOutcome:
    """Raw result of :func:`integrate_fast`."""

    t: Array  # (T,) recorded times
    W: Array | None  # (T, N, S) recorded rows, or None
    error: Array  # (B, T) relative sync error of each network at the recorded times
    final: Array  # (N, S) rows at the end (the event for a single synchronized network)
    t_end: float
    t_event: Array  # (B,) first time each network's error reached `until` (nan: never)
    status: str
    message: str
    n_steps: int
    n_rejected: int
    nfev: int


#: Networks from this size on are renumbered for memory locality before integration.
REORDER_MIN = 200_000


def _permuted(csr: sparse.csr_array, perm: NDArray[np.int64] | None) -> sparse.csr_array:
    out = csr if perm is None else sparse.csr_array(csr[perm][:, perm])
    out.sort_indices()
    return out


def locality_order(kernel: Kernel, Lbar: sparse.csr_array, W: Array) -> NDArray[np.int64] | None:
    """A renumbering of the agents under which one right-hand side runs faster.

    Every stage gathers each agent's in-neighbours' values; on a large network these
    scattered reads miss the caches. The candidate is reverse Cuthill-McKee on the
    symmetrised graph (neighbours become close in memory); it is kept if one evaluation at
    ``W`` runs at least 10 % faster than in the given order (``None``: the given order).
    Breadth-first order from the roots was measured as well and was never faster than
    reverse Cuthill-McKee (10⁶ agents: 35.5 against 35.3 ms on a scale-free network, 43.9
    against 39.8 ms on a random tree), at twice the cost of finding it. The choice
    changes only the order of floating-point sums.
    """
    from scipy.sparse import csgraph

    N = Lbar.shape[0]
    csr = sparse.csr_array(Lbar)
    sym = sparse.csr_array(csr + csr.T)  # off-diagonal entries are all <= 0: no cancelling
    rcm = csgraph.reverse_cuthill_mckee(sym, symmetric_mode=True).astype(np.int64)
    mod = kernel.module
    G = np.empty((N, mod.EXCHANGE))
    D = np.empty_like(W)
    best, best_time = None, np.inf
    for perm in (None, rcm):
        P = _permuted(csr, perm)
        Wp = W if perm is None else np.ascontiguousarray(W[perm])
        args = (P.indptr.astype(np.int64), P.indices.astype(np.int64), P.data)
        mod.exchange(Wp, G, kernel.params)
        spent = np.inf
        for _ in range(2):
            t0 = time.perf_counter()
            mod.derivative(Wp, G, *args, D, kernel.params)
            spent = min(spent, time.perf_counter() - t0)
        if spent < 0.9 * best_time:
            best, best_time = perm, spent
    return best


def integrate_fast(
    design: Design,
    Lbar: sparse.csr_array,
    W0: Array,
    *,
    gstart: NDArray[np.int64],
    scale: Array,
    reorder: bool = False,
    method: str = "RK45",
    rho: float = 0.0,
    t_final: float,
    rtol: float,
    atol: float,
    saturation: Array,
    records: Array | None,
    max_points: int,
    record_states: bool,
    until: float | None,
    stop_all: bool = True,
    max_steps: int | None = None,
    max_wall_time: float | None = None,
    divergence: float = 1e12,
    progress: bool = False,
    values: str = "runtime",
    threads: int = 1,
) -> FastOutcome:
    """Integrate rows ``W0`` (error coordinates) from 0 to ``t_final``.

    ``records`` are the times at which the relative errors (and, with ``record_states``,
    the rows) are recorded on the dense output; ``None`` records every accepted step,
    thinned by halves beyond ``max_points``. ``scale[b]`` is network ``b``'s initial
    synchronization error. ``method`` is ``"RK45"`` (Dormand-Prince 5(4)) or ``"RKC"``
    (Runge-Kutta-Chebyshev, for one network; ``rho`` bounds the Jacobian's spectral
    radius). ``reorder``: renumber one large network for memory locality
    (:func:`locality_order`; from ``REORDER_MIN`` agents on). ``threads > 1``: the passes
    over the agents run on that many of Numba's threads (the parallel kernel).
    """
    if method in ("RKC", "MR") and gstart.size != 2:
        raise ValueError(f"method {method!r} integrates one network at a time")
    multirate = method == "MR"
    kernel = kernel_for(
        design,
        saturation,
        "network" if multirate else "full",
        values=values,
        parallel=threads > 1,
    )
    mod, PR = kernel.module, kernel.params
    n = design.agent.n
    csr = sparse.csr_array(Lbar)
    perm = None
    if reorder and gstart.size == 2 and csr.shape[0] >= REORDER_MIN:
        perm = locality_order(kernel, csr, np.ascontiguousarray(W0, dtype=np.float64))
    if perm is not None:
        W0 = W0[perm]
    csr = _permuted(csr, perm)
    indptr = csr.indptr.astype(np.int64)
    indices = csr.indices.astype(np.int64)
    data = csr.data.astype(np.float64)
    N, S = W0.shape
    B = gstart.size - 1
    W = np.ascontiguousarray(W0, dtype=np.float64).copy()
    if multirate:  # W: the network rows [eps(, xi)]; X: chi, integrated agent by agent
        X = np.ascontiguousarray(W[:, :n])
        W = np.ascontiguousarray(W[:, n:])
    Y = np.empty_like(W)
    K = np.empty((7, N, W.shape[1]))
    slot = np.arange(7, dtype=np.int64)
    G = np.empty((2, N, mod.EXCHANGE))
    buf = np.empty_like(W)
    mod.exchange(W, G[0], PR)
    mod.derivative(W, G[0], indptr, indices, data, K[0], PR)
    nfev = 1
    h = min(
        mod.initial_step(W, K[0], G[0], Y, K[1], indptr, indices, data, rtol, atol, PR), t_final
    )
    nfev += 1
    adaptive = records is None
    if adaptive:
        rec_t = np.zeros(max(2, max_points) + 1)
    else:
        rec_t = np.asarray(records, dtype=np.float64).copy()
    T = rec_t.size
    rec_err = np.full((B, T), np.nan)
    rec_states = np.empty((T, N, S)) if record_states else np.empty((0, N, S))
    rec_next = np.zeros(1, dtype=np.int64)
    rows0 = np.hstack([X, W]) if multirate else W
    g_now = _sync_errors(rows0, n, gstart)
    safe = np.where(scale > 0, scale, 1.0)
    level = -1.0 if until is None else float(until)
    # record what lies at t = 0
    while rec_next[0] < T and rec_t[rec_next[0]] <= 0.0:
        if adaptive and rec_next[0] == 1:
            break
        rec_err[:, rec_next[0]] = g_now / safe
        if record_states:
            rec_states[rec_next[0]] = rows0
        rec_next[0] += 1
    g_now = g_now / safe - level
    t_event = np.full(B, np.nan)
    done = np.zeros(B, dtype=np.int64)
    state = np.array([0.0, h, 0.0, 0.0, 0.0, float(np.abs(W).max()), 0.0, 0.0])
    if method == "RKC":
        Ybuf, F1 = np.empty((3, N, S)), np.empty_like(W)
        F0 = np.ascontiguousarray(K[0])
    if multirate:
        Xold, delta = np.empty_like(X), np.full(N, h)
        dold = np.empty_like(delta)
        A_mat = np.ascontiguousarray(design.agent.A, dtype=np.float64)
        c_gain, partial = float(design.coupling_gain), design.coupling == "partial"
    bound = divergence * (1.0 + float(np.abs(W0).max()))
    tab = (integrate.RK45.A, integrate.RK45.B, integrate.RK45.E, integrate.RK45.P)
    start = time.perf_counter()
    bar = time_bar(t_final) if progress else None
    chunk = 8
    code = 0
    status, message = "finished", f"reached t_final = {t_final:g}"
    threads_before = _set_threads(threads) if threads > 1 else None
    try:
        while True:
            limit = chunk
            if max_steps is not None:
                limit = min(limit, max_steps - int(state[2]))
            t_before, c0 = state[0], time.perf_counter()
            if multirate:
                code = int(
                    mod.advance_mr(
                        W, Y, K, slot, G, X, Xold, delta, dold, indptr, indices, data,
                        atol, rtol, integrate.RK45.A, integrate.RK45.B, integrate.RK45.C,
                        integrate.RK45.E, integrate.RK45.P, A_mat, c_gain, partial,
                        state, t_final, limit, adaptive, safe, level, g_now, t_event,
                        rec_t, rec_err, rec_states, rec_next, buf, PR,
                    )
                )  # fmt: skip
            elif method == "RKC":
                code = int(
                    mod.advance_rkc(
                        W, F0, Ybuf, F1, G, indptr, indices, data, atol, rtol, rho,
                        state, t_final, limit, adaptive, safe, level, g_now, t_event,
                        rec_t, rec_err, rec_states, rec_next, buf, PR,
                    )
                )  # fmt: skip
            else:
                code = int(
                    mod.advance(
                        W, Y, K, slot, G, indptr, indices, data, gstart, atol, rtol,
                        *tab, state, t_final, limit, adaptive,
                        safe, level, g_now, t_event, done, stop_all,
                        rec_t, rec_err, rec_states, rec_next, buf, PR,
                    )
                )  # fmt: skip
            elapsed = time.perf_counter() - c0
            if bar is not None:
                bar.update(state[0] - t_before)
            if state[5] > bound:
                code = 4
            if code == 2 and max_steps is not None and state[2] >= max_steps:
                status = "budget"
                message = f"step budget of {max_steps} steps exhausted at t = {state[0]:.6g}"
                break
            if code != 2:
                break
            if max_wall_time is not None and time.perf_counter() - start > max_wall_time:
                status = "budget"
                message = (
                    f"wall-time budget of {max_wall_time:g} s exhausted at t = {state[0]:.6g}"
                )
                break
            # calls of about a quarter of a second: progress and budgets stay responsive
            per_step = elapsed / max(1, limit)
            chunk = int(min(100_000, max(8, 0.25 / max(per_step, 1e-9))))
    finally:
        _set_threads(threads_before)
        if bar is not None:
            bar.close()
    final = np.hstack([X, W]) if multirate else W
    t_end = float(state[0])
    if code == 1:
        status = "synchronized"
        if B == 1:  # `advance` stopped at the event itself
            message = f"synchronized at t = {t_event[0]:.6g}"
        else:
            message = f"every network synchronized by t = {np.nanmax(t_event):.6g}"
    elif code == 0:
        if until is not None and B > 1:
            message += f"; {int(done.sum())} of {B} networks synchronized"
    elif code == 3:
        status, message = "failed", f"step size underflow at t = {state[0]:.6g}"
    elif code == 4:
        status = "diverged"
        message = f"the state became NaN, infinite or larger than {bound:.3g} near t = {t_end:.6g}"
    n_acc, n_rej = int(state[2]), int(state[3])
    got = int(rec_next[0])
    t_rec, err_rec = rec_t[:got].copy(), rec_err[:, :got]
    states = rec_states[:got] if record_states else None
    if status == "synchronized" and B == 1:
        # the last record is the event itself
        g_fin = _sync_errors(final, n, gstart)
        keep = t_rec < t_end
        t_rec = np.append(t_rec[keep], t_end)
        err_rec = np.hstack([err_rec[:, keep], (g_fin / safe)[:, None]])
        if states is not None:
            states = np.concatenate([states[keep], final[None]], axis=0)
    elif status != "finished" and t_rec.size and t_rec[-1] < t_end and status != "diverged":
        # stopped early by a budget: the last reached state closes the record
        g_fin = _sync_errors(final, n, gstart)
        t_rec = np.append(t_rec, t_end)
        err_rec = np.hstack([err_rec, (g_fin / safe)[:, None]])
        if states is not None:
            states = np.concatenate([states, final[None]], axis=0)
    if perm is not None:  # back to the caller's numbering
        final = _unpermute(final, perm)
        if states is not None:
            states = _unpermute(states, perm, axis=1)
    return FastOutcome(
        t=t_rec,
        W=states,
        error=err_rec,
        final=np.array(final),
        t_end=t_end,
        t_event=t_event,
        status=status,
        message=message,
        n_steps=n_acc,
        n_rejected=n_rej,
        nfev=nfev + (int(state[4]) if method == "RKC" else 6 * (n_acc + n_rej)),
    )


@dataclass(frozen=True)
class EachOutcome:
    """Raw result of :func:`integrate_each`: one entry per network."""

    final: Array  # (N_total, S) each network's rows at its end
    error: Array  # (B, T) relative sync errors at the record times (NaN once stopped)
    codes: NDArray[np.int64]  # (B,) as `advance`: 0 horizon, 1 event, 2 budget, 3, 4
    t_end: Array  # (B,)
    t_event: Array  # (B,)
    steps: NDArray[np.int64]  # (B,) steps tried (accepted and rejected)


def integrate_each(
    design: Design,
    Lbar: sparse.csr_array,
    W0: Array,
    *,
    gstart: NDArray[np.int64],
    scale: Array,
    t_final: float,
    rtol: float,
    atol: float,
    saturation: Array,
    records: Array,
    until: float | None,
    max_steps: int = 10**9,
    values: str = "runtime",
) -> EachOutcome:
    """Integrate each network (a diagonal block of ``Lbar``, rows ``gstart[b]:gstart[b+1]``)
    on its own, with its own step sizes, in one compiled call."""
    kernel = kernel_for(design, saturation, values=values)
    csr = sparse.csr_array(Lbar)
    csr.sort_indices()
    row_group = np.repeat(np.arange(gstart.size - 1), np.diff(gstart))
    owner = np.repeat(row_group, np.diff(csr.indptr))
    local = csr.indices.astype(np.int64) - gstart[owner]
    if np.any(local < 0) or np.any(local >= np.diff(gstart)[owner]):
        raise ValueError("`Lbar` couples different networks: it must be block diagonal")
    W = np.ascontiguousarray(W0, dtype=np.float64).copy()
    B = gstart.size - 1
    rec_t = np.asarray(records, dtype=np.float64)
    rec_err = np.full((B, rec_t.size), np.nan)
    codes = np.zeros(B, dtype=np.int64)
    t_end, t_event = np.zeros(B), np.full(B, np.nan)
    steps = np.zeros(B)
    tab = (integrate.RK45.A, integrate.RK45.B, integrate.RK45.E, integrate.RK45.P)
    kernel.module.advance_each(
        W, gstart.astype(np.int64), csr.indptr.astype(np.int64), local, csr.data, atol, rtol,
        *tab, t_final, max_steps, np.where(scale > 0, scale, 1.0),
        -1.0 if until is None else float(until), rec_t, rec_err, codes, t_end, t_event, steps,
        kernel.params,
    )  # fmt: skip
    return EachOutcome(W, rec_err, codes, t_end, t_event, steps.astype(np.int64))


def _set_threads(threads: int | None) -> int | None:
    """Set the number of threads Numba's parallel kernels run on (``None``: leave it);
    returns the number before."""
    if threads is None:
        return None
    import numba

    before = int(numba.get_num_threads())
    numba.set_num_threads(threads)
    return before


def _sync_errors(rows: Array, n: int, gstart: NDArray[np.int64]) -> Array:
    """Each group's ``max_i ||χ_i + ε_i||`` from full rows ``[χ, ε, ...]``."""
    norms = np.linalg.norm(rows[:, :n] + rows[:, n : 2 * n], axis=1)
    return np.maximum.reduceat(norms, gstart[:-1]).astype(np.float64)


def _unpermute(rows: Array, perm: NDArray[np.int64], axis: int = 0) -> Array:
    out = np.empty_like(rows)
    if axis == 0:
        out[perm] = rows
    else:
        out[:, perm] = rows
    return out
