"""Directed weighted communication networks with a root set (Definition 1).

Convention (as in the paper): ``a_ij > 0`` means agent ``i`` receives from agent ``j``
(edge ``j -> i``); ``ℓ_ii = Σ_k a_ik`` is the weighted in-degree and ``ℓ_ij = -a_ij``.
The expanded Laplacian is ``L̄ = L + diag(ι)`` with ``ι_i = 1`` exactly on the root set.
Everything is sparse: no N×N dense array is ever formed.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import sparse
from scipy.sparse import csgraph

from .._errors import DimensionError, NetworkError

__all__ = ["Network"]


#: Largest edge weight accepted (beyond it, products with states overflow float64).
_LARGEST_WEIGHT = 1e150


def _roots(roots: Any) -> Any:
    """``roots`` as a tuple when it is a sequence; anything else goes to the check."""
    return tuple(roots) if isinstance(roots, Iterable) and not isinstance(roots, str) else roots


def _as_int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise TypeError(f"`{name}` must be an integer; got {value!r}")
    return int(value)


@dataclass(frozen=True, eq=False)
class Network:
    """A directed weighted network of ``N`` agents with a root set.

    Build one with :meth:`from_edges`, :meth:`from_adjacency`, :meth:`from_networkx` or a
    generator (:func:`scalesync.networks.ring` and others). Construction checks Definition 1:
    every node must be reachable from the root set.

    Attributes
    ----------
    adjacency : scipy.sparse.csr_array, shape (N, N)
        ``adjacency[i, j] = a_ij``, the weight with which ``i`` receives from ``j``.
    roots : tuple of int
        The root set 𝒞 (0-based node indices), sorted.
    name : str
        A label (generators set it, e.g. ``"ring(10)"``).
    labels : tuple or None
        Original node labels when built from NetworkX.
    """

    adjacency: sparse.csr_array = field(repr=False)
    roots: tuple[int, ...]
    name: str = ""
    labels: tuple[Hashable, ...] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        adj = self.adjacency
        if not sparse.issparse(adj):
            raise TypeError("`adjacency` must be a scipy.sparse matrix or array")
        adj = sparse.csr_array(adj, dtype=np.float64)
        if adj.ndim != 2 or adj.shape[0] != adj.shape[1]:
            raise DimensionError(f"the adjacency matrix must be square; got shape {adj.shape}")
        adj.sum_duplicates()
        data = adj.data
        if data.size and not np.all(np.isfinite(data)):
            raise NetworkError("edge weights must be finite; found NaN or inf")
        if data.size and np.abs(data).max() > _LARGEST_WEIGHT:
            raise NetworkError(
                f"an edge weight of {np.abs(data).max():.3g} is beyond {_LARGEST_WEIGHT:g}: "
                "the Laplacian's products overflow float64; rescale the weights"
            )
        if data.size and data.min() < 0:
            i, j = _first(adj, adj.data < 0)
            raise NetworkError(
                f"edge weights must be non-negative; a_{i}{j} = {adj[i, j]:g} (edge {j} -> {i})"
            )
        adj.eliminate_zeros()
        diag = adj.diagonal()
        if np.any(diag != 0):
            k = int(np.nonzero(diag)[0][0])
            raise NetworkError(
                f"self-loops are not allowed (a_ii = 0); node {k} has a_{k}{k} = {diag[k]:g}"
            )
        adj.sort_indices()
        adj.data.flags.writeable = False
        object.__setattr__(self, "adjacency", adj)
        N = adj.shape[0]
        if isinstance(self.roots, str) or not isinstance(self.roots, Iterable):
            raise TypeError(f"`roots` must be a sequence of agents, e.g. [0]; got {self.roots!r}")
        roots = tuple(sorted({_as_int(r, "roots") for r in self.roots}))
        if not roots:
            raise NetworkError(
                "the root set is empty: at least one agent must see the exosystem; pass "
                "`roots=[...]`"
            )
        bad = [r for r in roots if not 0 <= r < N]
        if bad:
            raise NetworkError(f"root(s) {bad} are not nodes of a network with N={N} (0..{N - 1})")
        object.__setattr__(self, "roots", roots)
        unreachable = self.unreachable()
        if unreachable.size:
            shown = ", ".join(str(int(k)) for k in unreachable[:10])
            more = f" and {unreachable.size - 10} more" if unreachable.size > 10 else ""
            raise NetworkError(
                f"{unreachable.size} node(s) are not reachable from the root set "
                f"{set(roots)}: {shown}{more}. Every node must be in a directed tree rooted in "
                "the root set (Definition 1): add an edge into each of them from a reachable "
                "node, or add them to `roots`",
                unreachable=tuple(int(k) for k in unreachable),
            )

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_edges(
        cls,
        n_agents: int,
        edges: Iterable[Sequence[float]] | NDArray[Any],
        *,
        roots: Iterable[int],
        name: str = "",
    ) -> Network:
        """Build from edges ``(j, i, w)``: ``j`` sends to ``i`` with weight ``a_ij = w``.

        Parameters
        ----------
        n_agents : int
            Number of agents N; nodes are ``0 .. N-1``.
        edges : iterable of (j, i) or (j, i, w), or an array of shape (E, 2) or (E, 3)
            Missing weights are 1. A repeated edge is an error.
        roots : iterable of int
            The root set.

        Examples
        --------
        >>> import scalesync as ss
        >>> net = ss.Network.from_edges(3, [(0, 1, 1.0), (1, 2, 2.0)], roots=[0])
        >>> net.expanded_laplacian().toarray().tolist()
        [[1.0, 0.0, 0.0], [-1.0, 1.0, 0.0], [0.0, -2.0, 2.0]]
        """
        N = _as_int(n_agents, "n_agents")
        if N < 1:
            raise ValueError(f"`n_agents` must be >= 1; got {N}")
        try:
            raw = np.asarray(edges if isinstance(edges, np.ndarray) else list(edges))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"`edges` must be rows (j, i) or (j, i, w): {exc}") from exc
        if raw.size and raw.dtype.kind not in "iuf":
            raise ValueError(
                f"`edges` must be numbers (node indices and weights); got entries of type "
                f"{raw.dtype}"
            )
        if raw.size and raw.dtype.kind in "iu" and np.abs(raw).max() > 2**53:
            raise NetworkError("`edges` names a node beyond 2**53: node indices are 0..N-1")
        arr = raw.astype(np.float64)
        if arr.size == 0:
            arr = arr.reshape(0, 3)
        if arr.ndim != 2 or arr.shape[1] not in (2, 3):
            raise DimensionError(
                f"`edges` must be (j, i) or (j, i, w) rows; got an array of shape {arr.shape}"
            )
        src, dst = arr[:, 0], arr[:, 1]
        w = arr[:, 2] if arr.shape[1] == 3 else np.ones(arr.shape[0])
        if not (np.all(src == np.round(src)) and np.all(dst == np.round(dst))):
            raise ValueError("edge endpoints must be integers")
        src_i, dst_i = src.astype(np.int64), dst.astype(np.int64)
        out = (src_i < 0) | (src_i >= N) | (dst_i < 0) | (dst_i >= N)
        if np.any(out):
            k = int(np.nonzero(out)[0][0])
            raise NetworkError(
                f"edge {k} ({src_i[k]} -> {dst_i[k]}) names a node outside 0..{N - 1}"
            )
        if np.any(~np.isfinite(w)):
            k = int(np.nonzero(~np.isfinite(w))[0][0])
            raise NetworkError(
                f"edge {k} ({src_i[k]} -> {dst_i[k]}) has weight {w[k]}; weights must be finite"
            )
        if np.any(w < 0):
            k = int(np.nonzero(w < 0)[0][0])
            raise NetworkError(f"edge {k} ({src_i[k]} -> {dst_i[k]}) has negative weight {w[k]:g}")
        if np.any(src_i == dst_i):
            k = int(np.nonzero(src_i == dst_i)[0][0])
            raise NetworkError(f"edge {k} is a self-loop at node {src_i[k]}; remove it")
        key = dst_i * N + src_i
        uniq, counts = np.unique(key, return_counts=True)
        if np.any(counts > 1):
            dup = int(uniq[np.nonzero(counts > 1)[0][0]])
            raise NetworkError(
                f"edge {dup % N} -> {dup // N} appears more than once; give each edge once "
                "with the combined weight"
            )
        adj = sparse.csr_array((w, (dst_i, src_i)), shape=(N, N))
        return cls(adj, _roots(roots), name)

    @classmethod
    def from_adjacency(
        cls, adjacency: ArrayLike, *, roots: Iterable[int], name: str = ""
    ) -> Network:
        """Build from a (dense or sparse) adjacency matrix with ``adjacency[i, j] = a_ij``."""
        if sparse.issparse(adjacency):
            adj = sparse.csr_array(adjacency, dtype=np.float64)
        else:
            arr = np.asarray(adjacency)
            if np.iscomplexobj(arr):
                raise ValueError("`adjacency` must be real; got complex entries")
            arr = arr.astype(np.float64)
            if arr.ndim != 2 or arr.shape[0] != arr.shape[1]:
                raise DimensionError(f"`adjacency` must be a square matrix; got shape {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise NetworkError("`adjacency` has NaN or inf entries; weights must be finite")
            adj = sparse.csr_array(arr)
        return cls(adj, _roots(roots), name)

    @classmethod
    def from_networkx(
        cls, graph: Any, *, roots: Iterable[Hashable], weight: str | None = "weight"
    ) -> Network:
        """Build from a NetworkX graph: an edge ``u -> v`` means ``v`` receives from ``u``.

        Nodes are numbered in the order of ``graph.nodes``; ``roots`` are node labels.
        Undirected graphs give both directions. Missing weights are 1.
        """
        import networkx as nx

        nodes = list(graph.nodes)
        index = {v: k for k, v in enumerate(nodes)}
        missing = [r for r in roots if r not in index]
        if missing:
            raise NetworkError(f"root(s) {missing} are not nodes of the graph")
        mat = nx.to_scipy_sparse_array(graph, nodelist=nodes, weight=weight, format="csr")
        # NetworkX: mat[u, v] is the weight of u -> v; ours: a_vu.
        adj = sparse.csr_array(mat.T, dtype=np.float64)
        return cls(
            adj, tuple(index[r] for r in roots), getattr(graph, "name", "") or "", tuple(nodes)
        )

    # ------------------------------------------------------------------ properties
    @property
    def n_agents(self) -> int:
        """Number of agents N."""
        return int(self.adjacency.shape[0])

    @property
    def n_edges(self) -> int:
        """Number of edges (non-zero ``a_ij``)."""
        return int(self.adjacency.nnz)

    @property
    def iota(self) -> NDArray[np.float64]:
        """``ι``: 1 on the root set, 0 elsewhere."""
        out = np.zeros(self.n_agents)
        out[list(self.roots)] = 1.0
        return out

    @property
    def in_degree(self) -> NDArray[np.float64]:
        """Weighted in-degree ``ℓ_ii = Σ_j a_ij`` of every agent."""
        return np.asarray(self.adjacency.sum(axis=1)).ravel()

    @property
    def out_degree(self) -> NDArray[np.float64]:
        """Weighted out-degree ``Σ_i a_ij`` of every agent ``j`` (what it sends)."""
        return np.asarray(self.adjacency.sum(axis=0)).ravel()

    def spectral_radius_bound(self) -> float:
        """An upper bound on the spectral radius of ``L̄`` (Gershgorin).

        The smaller of the row bound ``max_i (2 ℓ_ii + ι_i)`` and the column bound
        ``max_j (ℓ_jj + ι_j + Σ_i a_ij)``: a hub that receives from many agents but sends
        to few has ``ρ(L̄) ≈`` its in-degree, which the column bound sees and the row
        bound overstates by a factor of about 2. Weights are taken in absolute value.
        """
        if self.n_agents == 0:
            return 0.0
        a = abs(self.adjacency)
        inn = np.asarray(a.sum(axis=1)).ravel()
        out = np.asarray(a.sum(axis=0)).ravel()
        diag = inn + self.iota
        return float(min((diag + inn).max(), (diag + out).max()))

    def edges(self) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
        """Arrays ``(src, dst, weight)``: ``dst`` receives from ``src`` (``a_dst,src``)."""
        coo = self.adjacency.tocoo()
        return coo.col.astype(np.int64), coo.row.astype(np.int64), coo.data.copy()

    def laplacian(self) -> sparse.csr_array:
        """The Laplacian ``L`` (rows sum to zero), sparse."""
        return sparse.csr_array(sparse.diags_array(self.in_degree) - self.adjacency)

    def expanded_laplacian(self) -> sparse.csr_array:
        """The expanded Laplacian ``L̄ = L + diag(ι)``, sparse."""
        return sparse.csr_array(sparse.diags_array(self.in_degree + self.iota) - self.adjacency)

    def unreachable(self) -> NDArray[np.int64]:
        """Nodes with no directed path from the root set (empty for a valid network)."""
        N = self.n_agents
        # Graph whose row j lists the nodes j sends to (the transpose of the adjacency),
        # plus a virtual node N that sends to every root.
        src, dst, _ = self.edges()
        roots = np.asarray(self.roots, dtype=np.int64)
        rows = np.concatenate([src, np.full(roots.size, N)])
        cols = np.concatenate([dst, roots])
        g = sparse.csr_array((np.ones(rows.size), (rows, cols)), shape=(N + 1, N + 1))
        order = csgraph.breadth_first_order(g, N, directed=True, return_predecessors=False)
        seen = np.zeros(N + 1, dtype=bool)
        seen[order] = True
        return np.nonzero(~seen[:N])[0].astype(np.int64)

    def eigenvalues(self) -> NDArray[np.complex128]:
        """Eigenvalues of ``L̄`` (dense; for networks up to a few thousand agents)."""
        if self.n_agents > 5000:
            raise ValueError(
                f"eigenvalues() forms a dense matrix; N = {self.n_agents} is too large. Use "
                "scipy.sparse.linalg.eigs on expanded_laplacian() for a few of them"
            )
        return np.linalg.eigvals(self.expanded_laplacian().toarray())

    def settling_floor(self, tol: float = 1e-3) -> float | None:
        """``ln(1/tol) / min Re λ(L̄)``: a settling time no protocol gain can beat.

        The estimation error ``e = x̃ - χ`` obeys ``ė = (I⊗A - L̄⊗I) e (+ ē)`` whatever the
        gains, so it decays no faster than ``min Re λ(L̄)`` allows (with a coupling gain
        ``c``, divide by ``c``). ``None`` when the eigenvalue cannot be computed cheaply
        (N > 2000 and ARPACK does not converge).
        """
        if not 0 < tol < 1:
            raise ValueError(f"`tol` must lie in (0, 1); got {tol!r}")
        if self.n_agents <= 2000:
            lam = float(self.eigenvalues().real.min())
        else:
            from scipy.sparse.linalg import ArpackNoConvergence, eigs

            try:
                vals = eigs(
                    self.expanded_laplacian(),
                    k=1,
                    which="SR",
                    return_eigenvectors=False,
                    maxiter=5000,
                )
            except ArpackNoConvergence:
                return None
            lam = float(np.real(vals).min())
        return float(np.log(1.0 / tol) / lam)

    def to_networkx(self) -> Any:
        """A ``networkx.DiGraph`` with edges ``j -> i`` carrying ``weight = a_ij``."""
        import networkx as nx

        g = nx.DiGraph(name=self.name)
        g.add_nodes_from(range(self.n_agents))
        src, dst, w = self.edges()
        g.add_weighted_edges_from(zip(src.tolist(), dst.tolist(), w.tolist(), strict=True))
        for r in self.roots:
            g.nodes[r]["root"] = True
        return g

    def __repr__(self) -> str:
        label = f"{self.name!r}, " if self.name else ""
        roots = list(self.roots)[:5]
        return f"Network({label}N={self.n_agents}, edges={self.n_edges}, roots={roots})"


def _first(adj: sparse.csr_array, mask: NDArray[np.bool_]) -> tuple[int, int]:
    coo = adj.tocoo()
    k = int(np.nonzero(mask)[0][0])
    return int(coo.row[k]), int(coo.col[k])
