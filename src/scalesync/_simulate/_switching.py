"""``Switching``: the network the agents read changes over time, or loses links.

A schedule of graphs on the same agents (periodic with a dwell time, or at given switching
times) and random link failures at each sample. The root set is the run's network's: it
says which agents see the exosystem, which does not switch. Each graph need not satisfy
Definition 1 on its own; :meth:`Switching.report` says which do, and whether their union
over the schedule does (an agent the union never reaches cannot synchronize).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import sparse
from scipy.sparse import csgraph

from .._network import Network
from .._validation import as_positive_float

__all__ = ["Switching"]


def _adjacency(graph: Any, k: int) -> sparse.csr_array:
    """Graph ``k`` of a schedule as a checked adjacency matrix (a_ij: i receives from j)."""
    if isinstance(graph, Network):
        return graph.adjacency
    try:
        adj = sparse.csr_array(graph, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"`networks[{k}]` must be a scalesync.Network or an adjacency matrix; got "
            f"{type(graph).__name__}"
        ) from exc
    if adj.ndim != 2 or adj.shape[0] != adj.shape[1]:
        raise ValueError(f"`networks[{k}]` must be a square adjacency matrix; got {adj.shape}")
    if adj.data.size and not (np.all(np.isfinite(adj.data)) and adj.data.min() >= 0):
        raise ValueError(f"`networks[{k}]` has a negative, NaN or infinite weight")
    if np.any(adj.diagonal() != 0):
        raise ValueError(f"`networks[{k}]` has a self-loop (a_ii != 0)")
    adj.eliminate_zeros()
    adj.sort_indices()
    return adj


def _unreached(adj: sparse.csr_array, roots: Sequence[int]) -> NDArray[np.int64]:
    """Agents no directed path reaches from ``roots`` (edges j -> i where a_ij > 0)."""
    N = adj.shape[0]
    order = csgraph.breadth_first_order(adj.T.tocsr(), roots[0], directed=True)[0]
    seen = np.zeros(N, dtype=bool)
    seen[order] = True
    for r in roots[1:]:
        if not seen[r]:
            seen[csgraph.breadth_first_order(adj.T.tocsr(), r, directed=True)[0]] = True
    return np.nonzero(~seen)[0].astype(np.int64)


@dataclass(frozen=True, eq=False)
class Switching:
    """The graphs the agents read over time, and links that fail at random.

    Parameters
    ----------
    networks : sequence of Network or adjacency matrices, optional
        The graphs of the schedule, on the run's agents. None: the run's network alone
        (for ``link_failure``).
    dwell : float, optional
        Periodic schedule: each graph in turn for ``dwell`` time units, cycling.
    times : sequence of float, optional
        Switching times instead: graph ``k`` from ``times[k - 1]`` to ``times[k]``
        (``len(networks) - 1`` increasing positive times; the last graph stays).
    link_failure : float, default 0
        Probability that a link is down at a sample, independently for every link and
        sample of every agent (drawn from the run's seed); in ``[0, 1)``.

    Notes
    -----
    Switching needs ``sampling=``: an agent reads its neighbours at its samples, from the
    graph active at that instant.
    """

    networks: Sequence[Any] | None = None
    dwell: float | None = None
    times: Sequence[float] | None = None
    link_failure: float = 0.0
    graphs: tuple[sparse.csr_array, ...] = field(init=False, repr=False, default=())

    def __post_init__(self) -> None:
        p = self.link_failure
        if isinstance(p, str | bool | np.bool_) or not isinstance(p, int | float | np.number):
            raise ValueError(f"`link_failure` must be a probability in [0, 1); got {p!r}")
        if not (np.isfinite(p) and 0.0 <= float(p) < 1.0):
            raise ValueError(f"`link_failure` must be a probability in [0, 1); got {p!r}")
        object.__setattr__(self, "link_failure", float(p))
        if self.networks is None:
            if self.dwell is not None or self.times is not None:
                raise ValueError("`dwell` and `times` schedule `networks`: give the networks")
            return
        if isinstance(self.networks, Network) or not isinstance(self.networks, Sequence):
            raise TypeError("`networks` must be a list of networks (or adjacency matrices)")
        graphs = tuple(_adjacency(g, k) for k, g in enumerate(self.networks))
        if not graphs:
            raise ValueError("`networks` is empty: give at least one graph")
        sizes = {g.shape[0] for g in graphs}
        if len(sizes) > 1:
            raise ValueError(
                f"the schedule's networks differ in size ({sorted(sizes)} agents): every "
                "graph must be on the same agents"
            )
        roots = {tuple(g.roots) for g in self.networks if isinstance(g, Network)}
        if len(roots) > 1:
            raise ValueError(
                f"the schedule's networks have different root sets {sorted(roots)}: the root "
                "set (who sees the exosystem) does not switch"
            )
        if (self.dwell is None) == (self.times is None) and len(graphs) > 1:
            raise ValueError("give either `dwell` (periodic) or `times` (switching times)")
        if self.dwell is not None:
            object.__setattr__(self, "dwell", as_positive_float(self.dwell, "dwell"))
        if self.times is not None:
            t = np.asarray(self.times, dtype=np.float64)
            if t.ndim != 1 or t.size != len(graphs) - 1:
                raise ValueError(
                    f"`times` must hold len(networks) - 1 = {len(graphs) - 1} switching times; "
                    f"got {t.size}"
                )
            if not np.all(np.isfinite(t)) or np.any(t <= 0) or np.any(np.diff(t) <= 0):
                raise ValueError(f"`times` must be positive and increasing; got {self.times!r}")
            object.__setattr__(self, "times", tuple(float(v) for v in t))
        object.__setattr__(self, "graphs", graphs)

    def schedule(
        self, network: Network
    ) -> tuple[tuple[sparse.csr_array, ...], NDArray[np.float64], float]:
        """The graphs for the run on ``network``, the start time of each piece and the
        schedule's period (0: not periodic)."""
        N = network.n_agents
        graphs = self.graphs or (network.adjacency,)
        if graphs[0].shape[0] != N:
            raise ValueError(
                f"the schedule's networks have {graphs[0].shape[0]} agents and the run's network "
                f"{N}: they must be the same agents"
            )
        for g in self.networks or ():
            if isinstance(g, Network) and tuple(g.roots) != tuple(network.roots):
                raise ValueError(
                    f"the schedule's root set {list(g.roots)} is not the run's network's "
                    f"{list(network.roots)}: the root set does not switch"
                )
        K = len(graphs)
        if self.dwell is not None:
            return graphs, np.arange(K, dtype=np.float64) * self.dwell, K * self.dwell
        starts = np.concatenate([[0.0], np.asarray(self.times or (), dtype=np.float64)])
        return graphs, starts, 0.0

    def report(self, network: Network) -> dict[str, Any]:
        """Which graphs satisfy Definition 1 with the run's root set, and whether their
        union does: ``{"each": [unreached agents per graph], "union": unreached agents}``.
        """
        graphs, _, _ = self.schedule(network)
        roots = network.roots
        each = [_unreached(g, roots).tolist() for g in graphs]
        union = sparse.csr_array(sum(graphs[1:], graphs[0]))
        return {"each": each, "union": _unreached(union, roots).tolist()}

    def settings(self) -> dict[str, Any]:
        """What a result records about the schedule."""
        return {
            "networks": len(self.graphs) or 1,
            "dwell": self.dwell,
            "times": list(self.times) if self.times is not None else None,
            "link_failure": self.link_failure,
        }
