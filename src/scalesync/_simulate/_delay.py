"""``Delay``: the agents hear their neighbours late, and act late.

Two constant delays, each uniform, per agent or (communication) per edge:

- the **input delay** ``τ_i``: agent ``i`` receives ``σ(u_i(t - τ_i))``; its protocol runs
  undelayed (it does not know its actuator's delay);
- the **communication delay** ``τ_ij``: what agent ``i`` measures and hears over the link
  from ``j`` is ``τ_ij`` old, ``Σ_j a_ij (y_i - y_j)(t - τ_ij)`` and
  ``Σ_j a_ij (ξ_i - ξ_j)(t - τ_ij)``; a root agent's own ``ι_i (y_i - y_r)`` is current.

Before ``t = 0`` every state holds its initial value (a constant history).
:meth:`Delay.resolve` turns the option into per-agent and per-edge arrays for a network.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import sparse

from .._network import Network

__all__ = ["Delay", "ResolvedDelay"]

Array = NDArray[np.float64]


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


@dataclass(frozen=True, eq=False)
class ResolvedDelay:
    """The delays of one run: per agent (input) and per edge of the network's adjacency
    in CSR order (communication)."""

    input: Array  # (N,)
    communication: Array  # (nnz,), aligned with adjacency's CSR entries
    adjacency: Any = None  # the network's adjacency (CSR, sorted indices)

    def permuted(self, perm: NDArray[np.int64]) -> ResolvedDelay:
        """The same, with the agents renumbered: new agent ``k`` is old agent ``perm[k]``."""
        adj = sparse.csr_array(self.adjacency)
        shifted = sparse.csr_array((self.communication + 1.0, adj.indices, adj.indptr),
                                   shape=adj.shape)  # fmt: skip
        new_adj = sparse.csr_array(adj[perm][:, perm])
        new_tau = sparse.csr_array(shifted[perm][:, perm])
        new_adj.sort_indices()
        new_tau.sort_indices()
        return ResolvedDelay(self.input[perm], new_tau.data - 1.0, new_adj)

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
        each distinct delay ``d`` (the constant history's derivative jumps at 0)."""
        both = np.unique(np.concatenate([self.input, self.communication]))
        both = both[both > 0][:64]
        pts = np.unique((both[:, None] * np.arange(1, order + 1)[None, :]).ravel())
        pts = pts[(pts > 0) & (pts < t_final)]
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

    Notes
    -----
    Before ``t = 0`` every state holds its initial value. The run uses method ``"DDE"``
    (Dormand-Prince on a history buffer, by the method of steps).

    Examples
    --------
    >>> import scalesync as ss
    >>> ss.Delay(input=0.02, communication=0.05)
    Delay(input=0.02, communication=0.05)
    """

    input: Any = 0.0
    communication: Any = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "input", _delays(self.input, "input"))
        object.__setattr__(self, "communication", _delays(self.communication, "communication"))
        if sparse.issparse(self.input) or (
            isinstance(self.input, np.ndarray) and self.input.ndim != 1
        ):
            raise ValueError("`input` must be one delay or one per agent (a 1-D array)")

    def __repr__(self) -> str:
        def show(v: Any) -> str:
            return repr(v) if isinstance(v, float) else f"array of {np.size(v)}"

        return f"Delay(input={show(self.input)}, communication={show(self.communication)})"

    def resolve(self, network: Network) -> ResolvedDelay:
        """The per-agent and per-edge delays on ``network``."""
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
        return ResolvedDelay(
            np.ascontiguousarray(inp), np.ascontiguousarray(edges, dtype=float), adj
        )

    def settings(self) -> dict[str, Any]:
        """What a result records about the delays."""

        def show(v: Any) -> Any:
            if isinstance(v, float):
                return v
            arr = v.data if sparse.issparse(v) else np.asarray(v)
            if arr.size == 0:
                return {"min": 0.0, "max": 0.0}
            return {"min": float(arr.min()), "max": float(arr.max())}

        return {"input": show(self.input), "communication": show(self.communication)}
