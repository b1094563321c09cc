"""The JAX engine: Dormand-Prince 5(4) in error coordinates, on a GPU when JAX sees one.

The same equations as the compiled engine (see :mod:`._numba._codegen`), written
with whole-array operations so that XLA runs them on whatever device JAX was installed for
(``pip install "scalesync[gpu]"`` gives the CPU build; JAX's CUDA build, installed as JAX
documents, gives the GPU). Rows ``W = [χ, ε(, ξ)]`` of shape ``(N, S)``::

    partial-state:  χ' = χAᵀ + σ(χKᵀ)Bᵀ + c ξ
                    ε' = εAᵀ - c ξ
                    ξ' = ξ(A - FC)ᵀ + L̄(εCᵀ)Fᵀ - c L̄ξ
    full-state:     χ' = χAᵀ + σ(χKᵀ)Bᵀ + c L̄ε
                    ε' = εAᵀ - c L̄ε

``L̄`` is applied as a segment sum over its nonzero entries (one gather of the exchanged
values per evaluation). Steps follow SciPy's RK45 exactly (error norm, step-size control,
first step), in float64; records come from the dense output, so they never shorten a
step. The integration runs in calls of a bounded number of steps, between which progress
is shown and budgets are checked.
"""

from __future__ import annotations

import hashlib
import importlib.util
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import integrate, sparse

from ..._design import Design
from ..._progress import time_bar
from .._coords import rows_to_states, to_error
from .._model import ClosedLoop
from .._options import RunOptions
from .._outcome import Outcome, Status, divergence_bound, locate, status_message
from ._base import Engine, Start

__all__ = ["JaxEngine", "available"]

Array = NDArray[np.float64]

_SAFETY, _MIN_FACTOR, _MAX_FACTOR = 0.9, 0.2, 10.0


def available() -> bool:
    """Whether JAX can be imported (the ``gpu`` extra)."""
    return importlib.util.find_spec("jax") is not None


def _require_jax() -> Any:
    if not available():
        raise ImportError(
            "engine='jax' needs JAX: pip install 'scalesync[gpu]' (CPU), or JAX's CUDA build "
            "as JAX's installation guide describes; or pass engine='numba'"
        )
    import jax

    return jax


def device() -> str:
    """The device the JAX engine runs on, in words (``"cpu"``, ``"gpu"``, ...)."""
    jax = _require_jax()
    return str(jax.devices()[0].platform)


def device_kind() -> str:
    """The model of that device as JAX reports it (``"cpu"`` on a CPU)."""
    jax = _require_jax()
    return str(jax.devices()[0].device_kind)


#: Jitted functions of the last few designs: a campaign's runs of one design trace once.
_CACHE: dict[str, dict[str, Any]] = {}
_CACHE_SIZE = 8


def _cached_functions(jax: Any, design: Design, levels: Array, partial: bool) -> dict[str, Any]:
    d = design
    parts = [d.agent.A, d.agent.B, d.agent.C, d.feedback, levels, np.array([d.coupling_gain])]
    if d.gains.F is not None:
        parts.append(d.gains.F)
    h = hashlib.sha256(str(partial).encode())
    for p in parts:
        a = np.ascontiguousarray(p, dtype=np.float64)
        h.update(str(a.shape).encode() + a.tobytes())
    key = h.hexdigest()
    if key not in _CACHE:
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = _functions(jax, design, levels, partial)
    return _CACHE[key]


def _functions(jax: Any, design: Design, levels: Array, partial: bool) -> dict[str, Any]:
    """The jitted right-hand side, step loop and dense output for one design."""
    jnp = jax.numpy
    lax = jax.lax
    A = jnp.asarray(design.agent.A)
    B = jnp.asarray(design.agent.B)
    C = jnp.asarray(design.agent.C)
    K = jnp.asarray(design.feedback)
    lev = jnp.asarray(levels)
    c = float(design.coupling_gain)
    n = design.agent.n
    if partial:
        F = design.gains.F
        assert F is not None
        F_ = jnp.asarray(F)
        AFC = jnp.asarray(design.agent.A - F @ design.agent.C)
    tab_a = jnp.asarray(integrate.RK45.A)
    tab_b = jnp.asarray(integrate.RK45.B)
    tab_e = jnp.asarray(integrate.RK45.E)
    tab_p = jnp.asarray(integrate.RK45.P)
    n_stages = tab_b.size

    def rhs(W, rows, cols, vals):
        N = W.shape[0]

        def lap(v):
            return jax.ops.segment_sum(
                vals[:, None] * v[cols], rows, num_segments=N, indices_are_sorted=True
            )

        chi, eps = W[:, :n], W[:, n : 2 * n]
        sat = jnp.clip(chi @ K.T, -lev, lev)
        own = chi @ A.T + sat @ B.T
        if partial:
            xi = W[:, 2 * n :]
            net = lap(jnp.hstack([eps @ C.T, xi]))
            d_xi = xi @ AFC.T + net[:, : C.shape[0]] @ F_.T - c * net[:, C.shape[0] :]
            return jnp.hstack([own + c * xi, eps @ A.T - c * xi, d_xi])
        Le = lap(eps)
        return jnp.hstack([own + c * Le, eps @ A.T - c * Le])

    def sync_error(W):
        return jnp.sqrt(jnp.max(jnp.sum((W[:, :n] + W[:, n : 2 * n]) ** 2, axis=1)))

    def dense(W, Ks, h, theta):
        powers = theta ** jnp.arange(1, tab_p.shape[1] + 1)
        weights = tab_p @ powers  # (stages + 1,)
        return W + h * jnp.tensordot(weights, Ks, axes=1)

    def step(W, f0, h, rows, cols, vals):
        """One Dormand-Prince step from W: the new point and the 7 stages (the last is
        f(new point), the next step's first)."""
        Ks = [f0]
        for s in range(1, n_stages):
            dW = sum(tab_a[s, j] * Ks[j] for j in range(s))
            Ks.append(rhs(W + h * dW, rows, cols, vals))
        W_new = W + h * sum(tab_b[j] * Ks[j] for j in range(n_stages))
        f_new = rhs(W_new, rows, cols, vals)
        Ks.append(f_new)
        Ks = jnp.stack(Ks)
        return W_new, Ks

    @jax.jit
    def advance(carry, rows, cols, vals, t_final, rtol, atol, limit, level, bound,
                rec_t, rec_W, rec_err, scale):  # fmt: skip
        """Up to ``limit`` accepted or rejected steps; stops at ``t_final``, at the event
        (``level > 0``: the relative sync error first at or below it), at a non-finite or
        too large state (code 4) or at a step-size underflow (code 3)."""

        def cond(cs):
            return (cs["code"] < 0) & (cs["iters"] < limit)

        def body(cs):
            t, h, W, f0 = cs["t"], cs["h"], cs["W"], cs["f0"]
            h_use = jnp.minimum(h, t_final - t)
            W_new, Ks = step(W, f0, h_use, rows, cols, vals)
            err_vec = h_use * jnp.tensordot(tab_e, Ks, axes=1)
            scale_v = atol + rtol * jnp.maximum(jnp.abs(W), jnp.abs(W_new))
            err = jnp.sqrt(jnp.mean((err_vec / scale_v) ** 2))
            finite = jnp.isfinite(err) & jnp.all(jnp.isfinite(W_new))
            # a step past the divergence bound is not taken: the run ends before it
            accept = (err < 1.0) & finite & ~(jnp.max(jnp.abs(W_new)) > bound)
            diverged = ~finite | ((err < 1.0) & (jnp.max(jnp.abs(W_new)) > bound))
            factor = jnp.where(
                err == 0.0,
                _MAX_FACTOR,
                jnp.clip(_SAFETY * err ** (-0.2), _MIN_FACTOR, _MAX_FACTOR),
            )
            factor = jnp.where(cs["rejected"], jnp.minimum(factor, 1.0), factor)
            t_new = jnp.where(t_final - (t + h_use) < 1e-13 * jnp.maximum(1.0, t_final),
                              t_final, t + h_use)  # fmt: skip

            # records with times in (t, t_new], from the dense output
            def record(rs):
                r, rt, rW, re = rs
                theta = (rt[r] - t) / h_use
                Wr = dense(W, Ks, h_use, theta)
                rW = lax.dynamic_update_index_in_dim(rW, Wr, r, 0)
                re = re.at[r].set(sync_error(Wr) / scale)
                return r + 1, rt, rW, re

            def more(rs):
                r, rt, _, _ = rs
                return accept & (r < rt.size) & (rt[jnp.minimum(r, rt.size - 1)] <= t_new)

            r, _, rW, re = lax.while_loop(
                more, record, (cs["r"], rec_t, cs["rec_W"], cs["rec_err"])
            )
            g = sync_error(W_new) / scale
            fired = accept & (level > 0.0) & (cs["g"] > level) & (g <= level)
            h_next = h_use * factor
            # first match wins: diverged, synchronized, finished, underflow, go on
            code = jnp.select(
                [
                    diverged,
                    fired,
                    accept & (t_new >= t_final),
                    ~accept & (h_next < 1e-14 * jnp.maximum(1.0, t)),
                ],
                [4, 1, 0, 3],
                -1,
            )
            return {
                "t": jnp.where(accept, t_new, t),
                "t_old": jnp.where(accept, t, cs["t_old"]),
                "h": h_next,
                "h_last": jnp.where(accept, h_use, cs["h_last"]),
                "W": jnp.where(accept, W_new, W),
                "W_old": jnp.where(accept, W, cs["W_old"]),
                "f0": jnp.where(accept, Ks[-1], f0),
                "Ks": jnp.where(accept, Ks, cs["Ks"]),
                "rejected": ~accept,
                "g": jnp.where(accept, g, cs["g"]),
                "code": code,
                "iters": cs["iters"] + 1,
                "n_acc": cs["n_acc"] + accept.astype(jnp.int64),
                "n_rej": cs["n_rej"] + (~accept & ~diverged).astype(jnp.int64),
                "r": r,
                "rec_W": rW,
                "rec_err": re,
            }

        cs = dict(carry, rec_W=rec_W, rec_err=rec_err, code=jnp.int64(-1), iters=jnp.int64(0))
        return lax.while_loop(cond, body, cs)

    return {
        "rhs": jax.jit(rhs),
        "advance": advance,
        "dense": jax.jit(dense),
        "sync_error": jax.jit(sync_error),
        "n_stages": n_stages,
    }


def _initial_step(fun: Any, W0: Any, f0: Any, rtol: float, atol: float, jnp: Any) -> float:
    """SciPy's first step for an order-5 method (``select_initial_step``)."""
    scale = atol + jnp.abs(W0) * rtol
    d0 = float(jnp.sqrt(jnp.mean((W0 / scale) ** 2)))
    d1 = float(jnp.sqrt(jnp.mean((f0 / scale) ** 2)))
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    f1 = fun(W0 + h0 * f0)
    d2 = float(jnp.sqrt(jnp.mean(((f1 - f0) / scale) ** 2))) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 5.0)
    return min(100 * h0, h1)


class JaxEngine(Engine):
    """Dormand-Prince 5(4) in error coordinates with JAX (the ``gpu`` extra)."""

    name = "jax"

    def available(self) -> bool:
        return available()

    def require(self) -> None:
        _require_jax()

    def run(self, loop: ClosedLoop, start: Start, options: RunOptions) -> Outcome:
        jax = _require_jax()
        Lbar = loop.network.expanded_laplacian()
        W0 = to_error(start.x0, start.controller0, start.xr0, Lbar, loop.partial)
        with jax.enable_x64(True):
            t, rows, status, message, n_acc, n_rej, t_event = _integrate(
                jax, loop.design, loop.saturation, Lbar, W0, start.sync_error, options
            )
        return Outcome(
            t=t,
            z=rows_to_states(loop, Lbar, t, rows, start.xr0),
            status=status,
            message=message,
            n_steps=n_acc,
            n_rejected=n_rej,
            nfev=2 + 6 * (n_acc + n_rej),
            t_event=t_event,
        )


def _integrate(jax: Any, design: Design, saturation: Array, Lbar: sparse.csr_array, W0: Array,
               scale: float, o: RunOptions) -> tuple[Any, ...]:  # fmt: skip
    """Integrate rows ``W0`` of one network: records at ``o.t_eval`` (or at ``max_points``
    evenly spaced times) from the dense output, the event located on it."""
    jnp = jax.numpy
    t_final, rtol, atol, max_steps, max_wall_time = (
        o.t_final,
        o.rtol,
        o.atol,
        o.max_steps,
        o.max_wall_time,
    )
    partial = design.coupling == "partial"
    fns = _cached_functions(jax, design, np.asarray(saturation, dtype=np.float64), partial)
    coo = sparse.coo_array(Lbar)
    order = np.lexsort((coo.col, coo.row))
    rows = jnp.asarray(coo.row[order].astype(np.int64))
    cols = jnp.asarray(coo.col[order].astype(np.int64))
    vals = jnp.asarray(coo.data[order].astype(np.float64))
    W = jnp.asarray(W0)
    f0 = fns["rhs"](W, rows, cols, vals)
    h = _initial_step(lambda V: fns["rhs"](V, rows, cols, vals), W, f0, rtol, atol, jnp)
    h = min(h, t_final)
    rec_t = (
        np.linspace(0.0, t_final, max(2, o.max_points))
        if o.t_eval is None
        else np.asarray(o.t_eval, dtype=np.float64)
    )
    rec_t = np.unique(np.clip(rec_t, 0.0, t_final))
    R = rec_t.size
    N, S = W0.shape
    rec_W = jnp.zeros((R, N, S))
    rec_err = jnp.zeros(R)
    g0 = float(fns["sync_error"](W)) / scale
    r0 = 0
    if rec_t[0] <= 0.0:  # the start is recorded as it is
        rec_W = rec_W.at[0].set(W)
        rec_err = rec_err.at[0].set(g0)
        r0 = 1
    Ks0 = jnp.zeros((fns["n_stages"] + 1, N, S))
    carry = {
        "t": jnp.float64(0.0), "t_old": jnp.float64(0.0), "h": jnp.float64(h),
        "h_last": jnp.float64(0.0), "W": W, "W_old": W, "f0": f0, "Ks": Ks0,
        "rejected": jnp.bool_(False), "g": jnp.float64(g0), "n_acc": jnp.int64(0),
        "n_rej": jnp.int64(0), "r": jnp.int64(r0),
    }  # fmt: skip
    level = 0.0 if o.until is None else float(o.until)
    bound = divergence_bound(W0)
    rec_t_j = jnp.asarray(rec_t)
    keys = tuple(carry)
    bar = time_bar(t_final) if o.progress else None
    start = time.perf_counter()
    chunk, code, wall = 8, 2, False
    try:
        while True:
            limit = chunk
            if max_steps is not None:
                limit = min(limit, max_steps - int(carry["n_acc"]))
            t_before, c0 = float(carry["t"]), time.perf_counter()
            out = fns["advance"](carry, rows, cols, vals, t_final, rtol, atol, limit, level,
                                 bound, rec_t_j, rec_W, rec_err, scale)  # fmt: skip
            code = int(out["code"])
            rec_W, rec_err = out["rec_W"], out["rec_err"]
            carry = {k: out[k] for k in keys}
            elapsed = time.perf_counter() - c0
            if bar is not None:
                bar.update(float(carry["t"]) - t_before)
            if code >= 0:
                break
            if max_steps is not None and int(carry["n_acc"]) >= max_steps:
                code = Status.BUDGET.code
                break
            if max_wall_time is not None and time.perf_counter() - start > max_wall_time:
                code, wall = Status.BUDGET.code, True
                break
            per_step = elapsed / max(1, int(out["iters"]))
            chunk = int(min(100_000, max(8, 0.25 / max(per_step, 1e-9))))
    finally:
        if bar is not None:
            bar.close()
    t_end = float(carry["t"])
    final = carry["W"]
    got = int(carry["r"])
    status = Status.from_code(code)
    t_event = None
    if status is Status.SYNCHRONIZED:
        # the event inside the last step, located on its dense output
        W_old, Ks, h_last = carry["W_old"], carry["Ks"], float(carry["h_last"])

        def gap(x: float) -> float:
            return float(fns["sync_error"](fns["dense"](W_old, Ks, h_last, x))) / scale - level

        x = locate(gap)
        t_end = t_event = float(carry["t_old"]) + x * h_last
        final = fns["dense"](W_old, Ks, h_last, x)
        got = int(np.searchsorted(rec_t, t_end, side="left"))
    message = status_message(
        status, t=t_end, t_final=t_final, bound=bound, max_steps=max_steps,
        max_wall_time=max_wall_time if wall else None,
    )  # fmt: skip
    states = np.asarray(rec_W[:got])
    t_rec = rec_t[:got].copy()
    final_np = np.asarray(final)
    if status not in (Status.FINISHED, Status.DIVERGED) and (t_rec.size == 0 or t_rec[-1] < t_end):
        # an event, a budget or a failure closes the record with the state it stopped at
        t_rec = np.append(t_rec, t_end)
        states = np.concatenate([states, final_np[None]], axis=0)
    return t_rec, states, status, message, int(carry["n_acc"]), int(carry["n_rej"]), t_event
