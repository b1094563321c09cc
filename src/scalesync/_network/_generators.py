"""Seeded generators of rooted directed networks, and the paper's two example networks.

Every random generator takes ``seed`` (an int, a ``SeedSequence`` or a ``Generator``) and
is vectorised, so that networks of 10⁶ agents are built in about a second. Every
generator returns a network in the class of Definition 1 (each node reachable from the
root set). Unless stated otherwise the root set is ``{0}`` and weights are 1.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import sparse

from .._errors import NetworkError
from .._memory import require_memory
from ._network import Network

__all__ = [
    "erdos_renyi",
    "forest",
    "paper_network",
    "path",
    "random_tree",
    "ring",
    "scale_free",
    "star",
]

Seed = int | np.random.SeedSequence | np.random.Generator | None


def _rng(seed: Seed) -> np.random.Generator:
    if seed is None:
        raise ValueError("`seed` is required for a random network: pass an int, e.g. seed=0")
    return np.random.default_rng(seed)


def _count(value: Any, name: str, minimum: int = 0) -> int:
    """``value`` as an int ``>= minimum``, or an error naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise TypeError(f"`{name}` must be an integer; got {value!r}")
    if value < minimum:
        raise ValueError(f"`{name}` must be >= {minimum}; got {value}")
    return int(value)


def _size(n_agents: Any, minimum: int = 1) -> int:
    return _count(n_agents, "n_agents", minimum)


#: Bytes per node and per edge while a network is generated: edge arrays, the COO and CSR
#: copies, masks and the reachability search.
_BYTES_PER_NODE = 64
_BYTES_PER_EDGE = 96


def _require(N: int, edges: float) -> None:
    """Refuse a network whose generation cannot fit in memory, before allocating it."""
    require_memory(
        _BYTES_PER_NODE * N + _BYTES_PER_EDGE * edges,
        what=f"a network of {N} agents and about {int(edges)} edges",
        fix="use fewer agents or edges",
    )


def _build(
    N: int,
    src: NDArray[np.int64],
    dst: NDArray[np.int64],
    roots: tuple[int, ...],
    name: str,
    weights: NDArray[np.float64] | None = None,
) -> Network:
    """Assemble a network from edge arrays, dropping self-loops and merging duplicates."""
    keep = src != dst
    src, dst = src[keep], dst[keep]
    w = np.ones(src.size) if weights is None else weights[keep]
    adj = sparse.coo_array((w, (dst, src)), shape=(N, N)).tocsr()
    adj.data[:] = np.where(adj.data > 0, 1.0, 0.0) if weights is None else adj.data
    return Network(adj, roots, name)


def _extra_edges(
    rng: np.random.Generator, N: int, count: int
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    src = rng.integers(0, N, size=count)
    dst = rng.integers(0, N, size=count)
    return src, dst


def path(n_agents: int) -> Network:
    """The directed path ``0 -> 1 -> … -> N-1``, root 0."""
    N = _size(n_agents)
    _require(N, N)
    k = np.arange(N - 1)
    return _build(N, k, k + 1, (0,), f"path({N})")


def ring(n_agents: int) -> Network:
    """The directed ring ``0 -> 1 -> … -> N-1 -> 0``, root 0 (N >= 2)."""
    N = _size(n_agents, 2)
    _require(N, N)
    k = np.arange(N)
    return _build(N, k, (k + 1) % N, (0,), f"ring({N})")


def star(n_agents: int, *, direction: str = "out") -> Network:
    """A star around node 0, the root.

    ``direction="out"``: the hub sends to every leaf. ``"both"``: leaves also send back to
    the hub (the hub then has in-degree N-1, a stiff case).
    """
    N = _size(n_agents, 2)
    _require(N, 2 * N)
    leaves = np.arange(1, N)
    hub = np.zeros(N - 1, dtype=np.int64)
    if direction == "out":
        return _build(N, hub, leaves, (0,), f"star({N})")
    if direction == "both":
        return _build(
            N,
            np.concatenate([hub, leaves]),
            np.concatenate([leaves, hub]),
            (0,),
            f"star({N}, both)",
        )
    raise ValueError(f"`direction` must be 'out' or 'both'; got {direction!r}")


def random_tree(n_agents: int, *, extra_edges: int = 0, seed: Seed = None) -> Network:
    """A uniform random recursive tree rooted at 0 plus ``extra_edges`` random edges.

    Node ``i > 0`` receives from a node drawn uniformly from ``0 .. i-1``; extra edges join
    uniformly random distinct pairs (duplicates of existing edges are merged).
    """
    N = _size(n_agents)
    extra_edges = _count(extra_edges, "extra_edges")
    _require(N, N + extra_edges)
    rng = _rng(seed)
    return _recursive_forest(
        N, 1, rng, extra_edges, f"random_tree({N}, extra_edges={extra_edges})"
    )


def forest(n_agents: int, *, n_roots: int, extra_edges: int = 0, seed: Seed = None) -> Network:
    """A random forest with roots ``0`` to ``n_roots - 1`` (no spanning tree when ``n_roots > 1``).

    Node ``i >= n_roots`` receives from a node drawn uniformly from ``0 .. i-1``; plus
    ``extra_edges`` random edges that never point into a root (so the trees stay
    separate).
    """
    N = _size(n_agents)
    n_roots = _count(n_roots, "n_roots", 1)
    if not 1 <= n_roots <= N:
        raise ValueError(f"`n_roots` must be in 1..{N}; got {n_roots}")
    extra_edges = _count(extra_edges, "extra_edges")
    _require(N, N + extra_edges)
    rng = _rng(seed)
    return _recursive_forest(
        N, n_roots, rng, extra_edges, f"forest({N}, n_roots={n_roots})", protect_roots=True
    )


def _recursive_forest(
    N: int,
    n_roots: int,
    rng: np.random.Generator,
    extra_edges: int,
    name: str,
    *,
    protect_roots: bool = False,
) -> Network:
    if extra_edges < 0:
        raise ValueError(f"`extra_edges` must be >= 0; got {extra_edges}")
    child = np.arange(n_roots, N, dtype=np.int64)
    parent = np.floor(rng.random(child.size) * child).astype(np.int64)
    src, dst = _extra_edges(rng, N, extra_edges)
    if protect_roots:
        dst = np.where(dst < n_roots, n_roots + (dst % max(N - n_roots, 1)), dst)
        ok = dst < N
        src, dst = src[ok], dst[ok]
    return _build(
        N,
        np.concatenate([parent, src]),
        np.concatenate([child, dst]),
        tuple(range(n_roots)),
        name,
    )


def scale_free(n_agents: int, *, m: int = 2, hubs: str = "send", seed: Seed = None) -> Network:
    """A directed scale-free network by linear preferential attachment, root 0.

    Each new node ``t`` attaches ``m`` edges to earlier nodes chosen with probability
    proportional to their degree (repeated choices merge, so some nodes get fewer).

    Parameters
    ----------
    hubs : {"send", "receive"}
        ``"send"``: edges point from the old node to the new one, so hubs send to many.
        ``"receive"``: the preferential edges are reversed (hubs listen to many; the
        weighted in-degree of a hub grows like sqrt(N), a stiff case), and each node also
        receives from one uniformly drawn older node so every agent still hears the root.
    """
    N = _size(n_agents, 2)
    m = _count(m, "m", 1)
    _require(N, 2 * (N - 1) * m + N)
    if hubs not in ("send", "receive"):
        raise ValueError(f"`hubs` must be 'send' or 'receive'; got {hubs!r}")
    rng = _rng(seed)
    # Edge k belongs to new node t = k // m + 1 and picks an endpoint of an earlier edge
    # uniformly (the Barabási-Albert list trick): with probability 1/2 the new end of edge
    # k' (a known node), else the old end of edge k' (resolved by pointer jumping).
    E = (N - 1) * m
    k = np.arange(E, dtype=np.int64)
    new = k // m + 1
    first_of_node = (new - 1) * m
    earlier = np.floor(rng.random(E) * first_of_node).astype(np.int64)
    take_new = rng.random(E) < 0.5
    old = np.where(first_of_node == 0, 0, -1).astype(np.int64)
    direct = (first_of_node > 0) & take_new
    old[direct] = earlier[direct] // m + 1
    pointer = np.where((first_of_node > 0) & ~take_new, earlier, -1)
    pending = np.nonzero(pointer >= 0)[0]
    while pending.size:
        target = pointer[pending]
        resolved = old[target] >= 0
        done = pending[resolved]
        old[done] = old[target[resolved]]
        left = pending[~resolved]
        pointer[left] = pointer[pointer[left]]
        pending = left
    if hubs == "send":
        return _build(N, old, new, (0,), f"scale_free({N}, m={m})")
    child = np.arange(1, N, dtype=np.int64)
    parent = np.floor(rng.random(N - 1) * child).astype(np.int64)
    return _build(
        N,
        np.concatenate([new, parent]),
        np.concatenate([old, child]),
        (0,),
        f"scale_free({N}, m={m}, hubs='receive')",
    )


def erdos_renyi(
    n_agents: int,
    p: float,
    *,
    roots: tuple[int, ...] = (0,),
    seed: Seed = None,
    max_tries: int = 100,
) -> Network:
    """A directed Erdős–Rényi graph G(N, p) conditioned on Definition 1 (by rejection).

    Raises
    ------
    NetworkError
        If ``max_tries`` draws all leave a node unreachable (increase ``p``).
    """
    N = _size(n_agents, 1)
    if (
        isinstance(p, bool)
        or not isinstance(p, int | float | np.floating | np.integer)
        or not (0 <= p <= 1)
    ):
        raise ValueError(f"`p` must be a number in [0, 1]; got {p!r}")
    max_tries = _count(max_tries, "max_tries", 1)
    # rejection draws an index array of all N(N-1) pairs for small networks
    _require(N, p * N * (N - 1) + (N * (N - 1) if N * (N - 1) <= 10**7 else 0))
    rng = _rng(seed)
    pairs = N * (N - 1)
    for _ in range(max_tries):
        count = rng.binomial(pairs, p)
        flat = (
            rng.choice(pairs, size=count, replace=False)
            if pairs <= 10**7
            else np.unique(rng.integers(0, pairs, size=count))
        )
        src = flat // (N - 1)
        off = flat % (N - 1)
        dst = off + (off >= src)
        try:
            return _build(N, src, dst, tuple(roots), f"erdos_renyi({N}, p={p:g})")
        except NetworkError as exc:
            if not exc.unreachable:
                raise
    raise NetworkError(
        f"no draw of G({N}, {p:g}) in {max_tries} tries had every node reachable from "
        f"{set(roots)}; increase `p` (about ln(N)/N = {np.log(max(N, 2)) / N:.3g} or more)"
    )


def paper_network(number: int) -> Network:
    """The paper's example networks (its figures are blank; these are our documented choice).

    ``1``: 3 agents, root {0}: edges 0->1, 1->2, 2->0.
    ``2``: 10 agents, root {0}: the ring 0->1->...->9->0 plus 0->5, 2->7, 4->1, 8->3, 6->9.
    (The paper numbers agents from 1; these are the same graphs numbered from 0.)
    """
    if number == 1:
        return Network.from_edges(3, [(0, 1), (1, 2), (2, 0)], roots=[0], name="paper network 1")
    if number == 2:
        ring_edges = [(k, (k + 1) % 10) for k in range(10)]
        extra = [(0, 5), (2, 7), (4, 1), (8, 3), (6, 9)]
        return Network.from_edges(10, ring_edges + extra, roots=[0], name="paper network 2")
    raise ValueError(f"the paper has networks 1 and 2; got {number!r}")
