"""``linear_sampling_margin``: the sampling period at which the linear-regime loop is lost.

While no input saturates, the sampled-data loop (every agent on a common clock of period
``h``, zero-order hold, the exact discretization of its controller) is linear over one
period: ``z[k + 1] = M(h) z[k]`` with ``z_i = (x_i - x_r, x_c,i)``. It synchronizes from
small disagreements exactly when the spectral radius of ``M(h)`` is below 1.

Agent ``i``'s rows of ``M(h)`` reach agent ``j`` only over a link ``j → i``. Ordered by
the network's strongly connected components, in an order of its condensation, ``M(h)``
is block triangular, and its eigenvalues are those of its diagonal blocks: one block of
``w = n + n_c`` rows per agent outside every cycle, fixed by that agent's ``ι_i`` and
weighted in-degree ``Σ_j a_ij`` alone, and one block per cycle-carrying component. So on
a network without cycles (paths, trees, the scale-free family whose hubs send) the
linear margin depends on which in-degrees occur and not on ``N``, and it costs a few
``w × w`` eigenvalue problems at any size. It also avoids the full matrix's eigenvalues,
which a long path makes ill-conditioned (its Jordan blocks have one entry per agent).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import linalg, optimize
from scipy.sparse import csgraph

from ._design import Design
from ._network import Network
from ._validation import as_positive_float

__all__ = ["LinearMargin", "linear_sampling_margin"]

#: A component with cycles is a dense block of its agents' rows; larger ones are refused
#: (about a second an eigenvalue problem on this size, and some 40 of them a search).
MAX_BLOCK_ROWS = 4000
#: The first crossing is looked for on a geometric grid of this ratio, then refined.
GRID_RATIO = 1.25
#: The grid starts at a hundredth of the loop's fastest time scale (its agents' fastest
#: eigenvalue times the largest in-degree), halved while the radius is not below 1, down
#: to this period.
SHORTEST = 1e-9
#: The longest period searched, and the relative accuracy of the margin, by default.
CEILING, RTOL = 100.0, 1e-9


@dataclass(frozen=True, eq=False)
class _Block:
    """One diagonal block of ``M(h)``: the agents it stands for, and the links among them
    (its own agents' ``ι`` and in-degrees, and the adjacency inside it)."""

    agents: tuple[int, ...]
    iota: NDArray[np.float64]
    in_degree: NDArray[np.float64]
    inside: NDArray[np.float64]  # a_ij between its agents, (k, k)


def diagonal_blocks(network: Network) -> list[_Block]:
    """The distinct diagonal blocks: one per ``(ι_i, in-degree)`` among the agents outside
    every cycle, and one per strongly connected component of more than one agent."""
    adj = network.adjacency.tocsr()
    iota = np.asarray(network.iota, dtype=np.float64)
    degree = np.asarray(adj.sum(axis=1)).ravel()
    _, label = csgraph.connected_components(adj, directed=True, connection="strong")
    sizes = np.bincount(label)
    blocks: list[_Block] = []
    single: dict[tuple[float, float], list[int]] = {}
    for comp in np.flatnonzero(sizes > 1):
        agents = np.flatnonzero(label == comp)
        inside = adj[agents][:, agents].toarray()
        blocks.append(_Block(tuple(int(a) for a in agents), iota[agents], degree[agents], inside))
    for i in np.flatnonzero(sizes[label] == 1):
        single.setdefault((float(iota[i]), float(degree[i])), []).append(int(i))
    for (io, deg), members in single.items():
        blocks.append(_Block(tuple(members), np.array([io]), np.array([deg]), np.zeros((1, 1))))
    return blocks


def check_pair(design: Any, network: Any) -> None:
    """Refuse a ``design`` that is not a :class:`Design` or a ``network`` that is not a
    :class:`Network`, by name."""
    if not isinstance(design, Design):
        raise TypeError(f"`design` must be a scalesync.Design; got {type(design).__name__}")
    if not isinstance(network, Network):
        raise TypeError(f"`network` must be a scalesync.Network; got {type(network).__name__}")


def too_large(
    design: Design,
    blocks: Sequence[_Block],
    *,
    limit: int = MAX_BLOCK_ROWS,
    cost: str = "each a dense eigenvalue problem",
) -> str:
    """Why the largest of ``blocks`` has more than ``limit`` rows (``""`` when none has);
    ``cost`` says what a block costs."""
    w = design.agent.A.shape[0] + design.controller().n_c
    largest = max(len(b.iota) for b in blocks)
    if largest * w <= limit:
        return ""
    return (
        f"`network` has a strongly connected component of {largest} agents: its block of "
        f"the loop's matrix has {largest * w} rows, above {limit} ({cost}); use a network "
        "whose cycles join fewer agents"
    )


def assemble(
    plant: NDArray[np.float64], rows: tuple[Any, ...], block: _Block, late: str = ""
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A block of the linear-regime loop from its agents' parts: ``plant`` acting on
    ``x - x_r``, and per controller (non-root, root) the products ``(feed, CC, own, DX)``
    that take ``x_c`` to the plant, ``C x`` into ``ζ̄``, ``x_c`` into its own derivative
    or update, and ``ξ`` into ``ζ̂``. Returns ``(now, delayed)``: with ``late`` empty one
    matrix twice, the whole block; with ``"input"`` the feed, with ``"communication"``
    the network's terms (``Σ_j a_ij (·_i - ·_j)``, not ``ι_i``'s) are in ``delayed``."""
    n = plant.shape[0]
    w = n + rows[0][2].shape[0]
    k = len(block.iota)
    now = np.zeros((k * w, k * w), dtype=np.result_type(block.in_degree, np.float64))
    delayed = np.zeros_like(now) if late else now
    feed = delayed if late == "input" else now
    net = delayed if late == "communication" else now
    for a in range(k):
        ff, CC, own, DX = rows[int(block.iota[a] > 0.0)]
        r, rc = slice(a * w, a * w + n), slice(a * w + n, (a + 1) * w)
        now[r, r] = plant
        feed[r, rc] += ff
        now[rc, r] += block.iota[a] * CC
        net[rc, r] += block.in_degree[a] * CC
        now[rc, rc] += own
        net[rc, rc] += block.in_degree[a] * DX
        for b in np.flatnonzero(block.inside[a]):
            weight = block.inside[a, b]
            net[rc, b * w : b * w + n] -= weight * CC
            net[rc, b * w + n : (b + 1) * w] -= weight * DX
    return now, delayed


def _parts(design: Design, period: float) -> tuple[Any, ...]:
    """What every block of ``M(period)`` is made of: the plant's hold maps ``exp(A h)``
    and ``∫ exp(A s) ds B``, and for each discrete controller (non-root, root) the
    products an agent's rows take: ``Γ F_c``, ``C_d C``, ``A_d + B_d F_c`` and
    ``D_d (H_c + E_c F_c)`` (``ξ`` while nothing saturates)."""
    A, B, C = design.agent.A, design.agent.B, design.agent.C
    n, m = B.shape
    held = np.zeros((n + m, n + m))
    held[:n, :n], held[:n, n:] = A, B
    E = linalg.expm(held * period)
    P, G = E[:n, :n], E[:n, n:]
    rows = []
    for root in (False, True):
        c = design.controller(root=root).discretize(period)
        rows.append((G @ c.F_c, c.C_d @ C, c.A_d + c.B_d @ c.F_c,
                     c.D_d @ (c.H_c + c.E_c @ c.F_c)))  # fmt: skip
    return P, tuple(rows)


def _matrix(parts: tuple[Any, ...], block: _Block) -> NDArray[np.float64]:
    """The block of ``M(h)``: its agents' ``(x - x_r, x_c)`` over one period (an agent
    outside every cycle stands for all agents of its ``ι`` and in-degree)."""
    return assemble(parts[0], parts[1], block)[0]


def _radii(design: Design, blocks: Sequence[_Block], period: float) -> NDArray[np.float64]:
    """Each block's spectral radius over one ``period``."""
    parts = _parts(design, period)
    return np.array([np.abs(linalg.eigvals(_matrix(parts, b))).max() for b in blocks])


@dataclass(frozen=True, eq=False)
class LinearMargin:
    """The linear-regime sampling margin of one design on one network.

    Attributes
    ----------
    period : float
        ``h*``: the smallest period at which the spectral radius of the sampled loop's
        one-period matrix reaches 1 (``inf`` when it stays below 1 up to ``ceiling``; 0
        when it is not below 1 even at 1e-9). Below it, small disagreements die out; the
        saturated loop may need a shorter period from large ones (see
        :func:`scalesync.margin`).
    agents : tuple of int
        The agents whose diagonal block reaches 1 first (every agent of that ``ι`` and
        in-degree, or of that strongly connected component); empty when ``period`` is
        ``inf``.
    in_degree : float
        Their largest ``ℓ̄_ii = ι_i + Σ_j a_ij`` (``nan`` when ``period`` is ``inf``).
    blocks : int
        How many distinct diagonal blocks were computed.
    ceiling : float
        The longest period searched.
    """

    period: float
    agents: tuple[int, ...]
    in_degree: float
    blocks: int
    ceiling: float
    _design: Design = field(repr=False)
    _blocks: tuple[_Block, ...] = field(repr=False)

    def radius(self, period: float) -> float:
        """The spectral radius of the linear-regime loop's matrix over one ``period``."""
        h = as_positive_float(period, "period")
        return float(_radii(self._design, self._blocks, h).max())


def linear_sampling_margin(
    design: Design, network: Network, *, ceiling: float = CEILING, rtol: float = RTOL
) -> LinearMargin:
    """The longest common sampling period at which the linear-regime loop still
    synchronizes: where the spectral radius of its one-period matrix first reaches 1.

    Exact, from the diagonal blocks of the one-period matrix (see the module notes): on a
    network without cycles it needs one small eigenvalue problem per distinct
    ``(ι_i, in-degree)``, whatever ``N``. It bounds :func:`scalesync.margin` from above
    for initial states that never saturate; from larger ones the saturated loop may need
    a shorter period.

    Parameters
    ----------
    design : Design
    network : Network
    ceiling : float, default 100
        The longest period searched.
    rtol : float, default 1e-9
        Relative accuracy of ``period``.

    Returns
    -------
    LinearMargin

    Raises
    ------
    ValueError
        For a non-positive ``ceiling`` or ``rtol``, or when a strongly connected
        component of the network has more than ``MAX_BLOCK_ROWS`` rows (its agents times
        ``n + n_c``): its block is a dense eigenvalue problem.

    Notes
    -----
    The crossing is the first one on a geometric grid of ratio 1.25, refined by Brent's
    method. The grid starts at a hundredth of the loop's fastest time scale (the largest
    ``|λ|`` of :attr:`Design.linear_loop_eigenvalues` times the largest in-degree),
    halved until the radius is below 1. An excursion of the radius above 1 narrower than
    the grid's spacing can be missed.

    Examples
    --------
    >>> import scalesync as ss
    >>> d = ss.design(ss.example(1).agent)
    >>> round(ss.linear_sampling_margin(d, ss.networks.paper_network(1)).period, 4)
    0.5266
    """
    check_pair(design, network)
    ceiling = as_positive_float(ceiling, "ceiling")
    rtol = as_positive_float(rtol, "rtol")
    blocks = diagonal_blocks(network)
    why = too_large(design, blocks)
    if why:
        raise ValueError(why)
    return _first_crossing(design, blocks, ceiling, rtol)


def _first_crossing(
    design: Design, blocks: list[_Block], ceiling: float, rtol: float
) -> LinearMargin:
    """:func:`linear_sampling_margin` on the diagonal blocks of a network."""
    fastest = float(np.abs(design.linear_loop_eigenvalues).max())
    degree = max(float(np.max(b.iota + b.in_degree)) for b in blocks)
    h = min(1e-2 / max(1.0, fastest * max(1.0, degree)), ceiling)

    def result(period: float, block: _Block | None) -> LinearMargin:
        if block is None:
            return LinearMargin(np.inf, (), np.nan, len(blocks), ceiling, design, tuple(blocks))
        top = float(np.max(block.iota + block.in_degree))
        return LinearMargin(period, block.agents, top, len(blocks), ceiling, design,
                            tuple(blocks))  # fmt: skip

    over = np.flatnonzero(_radii(design, blocks, h) >= 1.0)
    while over.size and h > SHORTEST:  # a stable loop is stable at short enough periods
        h /= 2.0
        over = np.flatnonzero(_radii(design, blocks, h) >= 1.0)
    if over.size:  # not stable even at the shortest period searched
        return result(0.0, blocks[over[0]])
    while h < ceiling:
        nxt = min(h * GRID_RATIO, ceiling)
        over = np.flatnonzero(_radii(design, blocks, nxt) >= 1.0)
        if over.size:

            def excess(period: float, block: _Block) -> float:
                return float(_radii(design, [block], period)[0]) - 1.0

            found = [(optimize.brentq(excess, h, nxt, args=(blocks[i],), rtol=rtol), i)
                     for i in over]  # fmt: skip
            period, i = min(found)
            return result(float(period), blocks[i])
        h = nxt
    return result(np.inf, None)


def smallest_linear_margin(design: Design, networks: Sequence[Network]) -> float:
    """The smallest :func:`linear_sampling_margin` over ``networks`` (``nan`` when one's
    cycles join too many agents for it: see :func:`too_large`)."""
    each = [diagonal_blocks(net) for net in networks]
    if any(too_large(design, blocks) for blocks in each):
        return math.nan
    return min(_first_crossing(design, blocks, CEILING, RTOL).period for blocks in each)
