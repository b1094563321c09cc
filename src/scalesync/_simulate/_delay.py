"""``Delay``: the agents hear their neighbours late, and act late.

Two constant delays, each uniform, per agent or (communication) per edge:

- the **input delay** ``τ_i``: agent ``i`` receives ``σ(u_i(t - τ_i))``; its protocol runs
  undelayed (it does not know its actuator's delay);
- the **communication delay** ``τ_ij``: what agent ``i`` measures and hears over the link
  from ``j`` is ``τ_ij`` old, ``Σ_j a_ij (y_i - y_j)(t - τ_ij)`` and
  ``Σ_j a_ij (ξ_i - ξ_j)(t - τ_ij)``; a root agent's own ``ι_i (y_i - y_r)`` is current.

What the delayed terms read before ``t = 0`` is the *history*: by default every state
holds its initial value; ``"zero"``: nothing was applied or sent before the start (the
delayed inputs and messages are zero); or a function of time for the agents' (and their
controllers') past. :meth:`Delay.resolve` turns the option into per-agent and per-edge
arrays, and a history into sampled past states, for one run.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import interpolate, linalg, sparse

from .._network import Network

__all__ = ["Delay", "ResolvedDelay"]

Array = NDArray[np.float64]

HISTORIES = ("constant", "zero")
#: A given history is sampled at most this many times on ``[-largest delay, 0]`` (fewer
#: when its samples would pass :data:`PAST_BYTES`), and read by cubic Hermite interpolation
#: of a cubic spline through the samples.
PAST_POINTS = 64
PAST_BYTES = 64 * 2**20


def _delays(value: Any, name: str) -> Any:
    """A delay: a number, an array or a sparse matrix, every entry finite and >= 0."""
    if isinstance(value, str | bool | np.bool_):
        raise ValueError(f"`{name}` must be a delay >= 0 (a number or an array); got {value!r}")
    if sparse.issparse(value):
        data = sparse.csr_array(value, dtype=np.float64)
        arr = data.data
    else:
        try:
            data = np.array(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"`{name}` must be a delay >= 0 (a number or an array); got {value!r}"
            ) from exc
        arr = data
    if arr.size and not (np.all(np.isfinite(arr)) and arr.min() >= 0.0):
        raise ValueError(f"`{name}` must be finite and >= 0 (delays); got {value!r}")
    if isinstance(data, np.ndarray) and data.ndim == 0:
        return float(data)
    return data


#: Where steps land (:meth:`ResolvedDelay.breaks`), a point closer than this fraction of
#: its time to the one before joins that one's cluster.
CLUSTER = 1e-2


@dataclass(frozen=True, eq=False)
class ResolvedDelay:
    """The delays of one run: per agent (input) and per edge of the network's adjacency
    in CSR order (communication)."""

    input: Array  # (N,)
    communication: Array  # (nnz,), aligned with adjacency's CSR entries
    adjacency: Any = None  # the network's adjacency (CSR, sorted indices)
    history: str = "constant"  # "constant", "zero" or "given"
    #: a given history: times (M,) from -largest to 0, natural states [x - x_r, x_c] and
    #: their derivatives (M, N, S)
    past: tuple[Array, Array, Array] | None = None

    def permuted(self, perm: NDArray[np.int64]) -> ResolvedDelay:
        """The same, with the agents renumbered: new agent ``k`` is old agent ``perm[k]``."""
        adj = sparse.csr_array(self.adjacency)
        shifted = sparse.csr_array((self.communication + 1.0, adj.indices, adj.indptr),
                                   shape=adj.shape)  # fmt: skip
        new_adj = sparse.csr_array(adj[perm][:, perm])
        new_tau = sparse.csr_array(shifted[perm][:, perm])
        new_adj.sort_indices()
        new_tau.sort_indices()
        past = None
        if self.past is not None:
            times, Z, F = self.past
            past = (times, np.ascontiguousarray(Z[:, perm]), np.ascontiguousarray(F[:, perm]))
        return ResolvedDelay(self.input[perm], new_tau.data - 1.0, new_adj, self.history, past)

    @property
    def largest(self) -> float:
        return float(max(self.input.max(initial=0.0), self.communication.max(initial=0.0)))

    @property
    def smallest(self) -> float:
        """The smallest positive delay (inf when there is none)."""
        both = np.concatenate([self.input, self.communication])
        pos = both[both > 0]
        return float(pos.min()) if pos.size else float("inf")

    def breaks(self, t_final: float, *, order: int = 5, most: int = 4096) -> Array:
        """Where the solution's derivatives jump: multiples ``k d`` (``k <= order``) of
        each distinct delay ``d`` (the constant history's derivative jumps at 0), the first
        ``most`` of them. A point within :data:`CLUSTER` of its time of the one before
        joins that one's cluster (delays, each a link's or an agent's, that hardly
        differ; relative to the time, as the multiples ``k d`` of a crowd of delays lie
        ``k`` times as far apart): only a cluster's first and last points are kept (its
        first, where they are that close), the jumps between, each a small share of the
        coupling, left to the step-size control. A step landing on each would cost a
        step and gain nothing."""
        both = np.unique(np.concatenate([self.input, self.communication]))
        both = both[both > 0]
        pts = np.unique((both[:, None] * np.arange(1, order + 1)[None, :]).ravel())
        pts = pts[(pts > 0) & (pts < t_final)]
        if pts.size > 1:  # each cluster's first point, and its last where they differ
            gap = CLUSTER * pts
            first = np.flatnonzero(np.diff(pts, prepend=-np.inf) > gap)
            last = np.append(first[1:] - 1, pts.size - 1)
            wide = last[pts[last] - pts[first] > gap[last]]
            pts = pts[np.union1d(first, wide)]
        return np.ascontiguousarray(pts[:most], dtype=np.float64)


@dataclass(frozen=True, eq=False)  # array fields: compared by identity
class Delay:
    """Constant input and communication delays (see the module for what each delays).

    Parameters
    ----------
    input : float or array of shape (N,), default 0
        Each agent's input delay ``τ_i >= 0``.
    communication : float, array of shape (N,) or sparse (N, N) matrix, default 0
        Each link's delay ``τ_ij >= 0``: one number for every link, one per receiving
        agent, or a matrix with the network's pattern (entry ``(i, j)`` for the link
        ``j -> i``).
    history : {"constant", "zero"} or callable, default "constant"
        What the delayed terms read before ``t = 0``. ``"constant"``: every state holds
        its initial value. ``"zero"``: nothing was applied or sent before the start
        (delayed inputs, relative outputs and messages read 0). A callable
        ``history(t)``, called for ``t`` in ``[-τ_max, 0]``, returns the agents' states
        ``x`` of shape ``(N, n)``, or a pair ``(x, controller)`` with the controllers'
        states of shape ``(N, n_c)`` (as ``simulate``'s ``x0`` and ``controller0``;
        without them the controllers hold their initial states); the exosystem's past is
        its own, ``x_r(t) = e^{A t} x_r(0)``. The state at ``t = 0`` is the run's initial
        state, which may differ from ``history(0)``.

    Notes
    -----
    The run uses method ``"DDE"`` (Dormand-Prince on a history buffer, by the method of
    steps); with ``simulate(sampling=...)``, method ``"ZOHD"``, where the delays act on
    the sampled signals (history ``"constant"`` or ``"zero"``). A callable history is
    sampled at up to 64 points of ``[-τ_max, 0]`` and interpolated by a cubic spline:
    give a smooth one (a kink between samples is smoothed).

    Examples
    --------
    >>> import scalesync as ss
    >>> ss.Delay(input=0.02, communication=0.05)
    Delay(input=0.02, communication=0.05)
    """

    input: Any = 0.0
    communication: Any = 0.0
    history: Any = "constant"

    def __post_init__(self) -> None:
        if not (callable(self.history) or (isinstance(self.history, str)
                                           and self.history in HISTORIES)):  # fmt: skip
            raise ValueError(
                f"`history` must be one of {HISTORIES} or a function of time returning the "
                f"agents' past states; got {self.history!r}"
            )
        object.__setattr__(self, "input", _delays(self.input, "input"))
        object.__setattr__(self, "communication", _delays(self.communication, "communication"))
        if sparse.issparse(self.input) or (
            isinstance(self.input, np.ndarray) and self.input.ndim != 1
        ):
            raise ValueError("`input` must be one delay or one per agent (a 1-D array)")

    def __repr__(self) -> str:
        def show(v: Any) -> str:
            return repr(v) if isinstance(v, float) else f"array of {np.size(v)}"

        kind = self.history if isinstance(self.history, str) else "given"
        more = "" if kind == "constant" else f", history={kind!r}"
        return f"Delay(input={show(self.input)}, communication={show(self.communication)}{more})"

    def resolve(self, network: Network, start: Any = None, A: Any = None) -> ResolvedDelay:
        """The per-agent and per-edge delays on ``network``; for a callable history also
        its samples, from the run's initial states ``start`` (x0, controller0, xr0) and
        the agent's ``A``."""
        N = network.n_agents
        adj = network.adjacency
        if isinstance(self.input, np.ndarray) and self.input.size != N:
            raise ValueError(
                f"`delay.input` has {self.input.size} entries for {N} agents: give one per agent"
            )
        inp = np.broadcast_to(np.asarray(self.input, dtype=np.float64), (N,)).copy()
        comm = self.communication
        if isinstance(comm, float):
            edges = np.full(adj.nnz, comm)
        elif sparse.issparse(comm):
            mat = sparse.csr_array(comm)
            if mat.shape != (N, N):
                raise ValueError(
                    f"`delay.communication` has shape {mat.shape} for {N} agents: give an "
                    f"({N}, {N}) matrix with the network's pattern"
                )
            rows = np.repeat(np.arange(N), np.diff(adj.indptr))
            missing = np.asarray(mat[rows, adj.indices]).ravel() if adj.nnz else np.zeros(0)
            pattern = sparse.csr_array((np.ones(adj.nnz), adj.indices, adj.indptr), shape=(N, N))
            extra = mat.copy()
            extra.data = np.ones_like(extra.data)
            if (extra - extra.multiply(pattern)).nnz:
                raise ValueError(
                    "`delay.communication` has an entry where the network has no link: give "
                    "delays on the network's links only"
                )
            edges = missing
        else:
            if comm.ndim != 1 or comm.size != N:
                raise ValueError(
                    f"`delay.communication` must be one number, one per receiving agent ({N}) "
                    f"or a sparse ({N}, {N}) matrix; got shape {comm.shape}"
                )
            edges = np.repeat(comm, np.diff(adj.indptr))
        kind = self.history if isinstance(self.history, str) else "given"
        out = ResolvedDelay(
            np.ascontiguousarray(inp), np.ascontiguousarray(edges, dtype=float), adj, kind
        )
        if kind == "given" and out.largest > 0:
            if start is None or A is None:
                raise ValueError("a callable `history` needs the run's initial states")
            out = ResolvedDelay(out.input, out.communication, adj, kind,
                                self._past(out.largest, start, np.asarray(A)))  # fmt: skip
        return out

    def _past(self, largest: float, start: Any, A: Array) -> tuple[Array, Array, Array]:
        """The history sampled on ``[-largest, 0]`` in natural coordinates, with the
        derivatives of a cubic spline through the samples."""
        x0, c0, xr0 = (np.asarray(v, dtype=np.float64) for v in
                       (start.x0, start.controller0, start.xr0))  # fmt: skip
        N, n = x0.shape
        S = n + c0.shape[1]
        points = int(max(8, min(PAST_POINTS, PAST_BYTES // (16 * N * S))))
        times = np.linspace(-largest, 0.0, points)
        Z = np.empty((points, N, S))
        for k, t in enumerate(times):
            Z[k] = self._state(float(t), x0, c0, xr0, A)
        F = interpolate.CubicSpline(times, Z, axis=0)(times, 1)
        return times, Z, np.ascontiguousarray(F)

    def _state(self, t: float, x0: Array, c0: Array, xr0: Array, A: Array) -> Array:
        """``[x - x_r, controller]`` at ``t <= 0`` from the callable history, checked."""
        N, n = x0.shape
        try:
            got = self.history(t)
        except Exception as exc:
            raise ValueError(f"`delay.history({t:g})` raised {exc!r}") from exc
        pair = isinstance(got, tuple)
        if pair and len(got) != 2:
            raise ValueError(
                f"`delay.history(t)` must return x of shape ({N}, {n}) or a pair (x, "
                f"controller); got a tuple of {len(got)}"
            )
        x = np.asarray(got[0] if pair else got, dtype=np.float64)
        c = np.asarray(got[1], dtype=np.float64) if pair else c0
        for name, value, shape in (("x", x, x0.shape), ("controller", c, c0.shape)):
            if value.shape != shape:
                raise ValueError(
                    f"`delay.history({t:g})` gave {name} of shape {value.shape}; it must "
                    f"be {shape} (one row per agent)"
                )
            if not np.all(np.isfinite(value)):
                raise ValueError(f"`delay.history({t:g})` gave a non-finite {name}")
        xr = linalg.expm(A * t) @ xr0
        return np.hstack([x - xr, c])

    def settings(self) -> dict[str, Any]:
        """What a result records about the delays."""

        def show(v: Any) -> Any:
            if isinstance(v, float):
                return v
            arr = v.data if sparse.issparse(v) else np.asarray(v)
            if arr.size == 0:
                return {"min": 0.0, "max": 0.0}
            return {"min": float(arr.min()), "max": float(arr.max())}

        kind = self.history if isinstance(self.history, str) else "given"
        return {
            "input": show(self.input),
            "communication": show(self.communication),
            "history": kind,
        }
