"""``Sampling``: the agents' controllers on digital clocks, with zero-order holds.

:class:`Sampling` is the user's option (checked when it is made); :meth:`Sampling.resolve`
turns it, for one network and seed, into the per-agent offsets and jitter seeds that the
``"ZOH"`` method runs (:mod:`._engines._numba._sampled`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import sparse

from .._network import Network
from .._validation import as_positive_float
from ._noise import Noise
from ._switching import Switching

__all__ = ["ResolvedSampling", "Sampling"]

Array = NDArray[np.float64]

#: The child of the run's seed that draws the clocks (offsets and jitter), so that adding
#: sampling to a run does not change its initial states.
CLOCK_STREAM = 1


@dataclass(frozen=True, eq=False)
class ResolvedSampling:
    """What the agents of one sampled run do: ``period``, each agent's ``offsets`` in
    ``[0, period)``, ``jitter``, each agent's seeds for its jitter, noise and links
    (``(N, 3)`` integers in ``[1, 2^31 - 2]``), the measurement ``noise`` and ``process``
    noise, the
    ``link_failure`` probability, and the schedule: its ``graphs`` (adjacency matrices),
    the time each piece ``starts`` and its ``cycle`` (0: not periodic)."""

    period: float
    offsets: Array
    jitter: float
    seeds: Array
    noise: float = 0.0
    link_failure: float = 0.0
    process: float = 0.0
    graphs: tuple[Any, ...] = ()
    starts: Array = field(default_factory=lambda: np.zeros(1))
    cycle: float = 0.0

    def permuted(self, perm: NDArray[np.int64]) -> ResolvedSampling:
        """The same, with the agents renumbered: new agent ``k`` is old agent ``perm[k]``."""
        graphs = tuple(sparse.csr_array(sparse.csr_array(g)[perm][:, perm]) for g in self.graphs)
        return replace(self, offsets=self.offsets[perm], seeds=self.seeds[perm], graphs=graphs)


@dataclass(frozen=True, eq=False)  # array fields: compared by identity
class Sampling:
    """Each agent's controller runs on a digital clock and holds its input between samples.

    At each of its samples an agent publishes its message ``ξ[k]``, applies ``σ(u[k])``
    until its next sample (a zero-order hold), reads ``ζ̄`` and ``ζ̂`` and updates its
    controller by the exact discretization of its protocol
    (:meth:`scalesync.Controller.discretize`). Agents that sample at the same instant all
    publish before any of them reads; a neighbour's message is the last one it published.
    The simulation is exact: between samples every agent is linear with a held input.

    Parameters
    ----------
    period : float
        The sampling period ``h > 0`` of every agent's clock.
    offsets : float, "random" or array of shape (N,), default 0
        When each agent's clock starts, in ``[0, period)``: agent ``i`` samples at
        ``offsets[i] + k h`` (plus its jitter). One number: the same for every agent (a
        common clock); ``"random"``: drawn uniformly from the run's ``seed``.
    jitter : float, default 0
        Each sample is late by a uniform random amount in ``[0, jitter)``, drawn anew for
        every sample of every agent from the run's ``seed``; ``0 <= jitter < period``.
        The controllers still use the nominal period (they cannot know their jitter).

    Notes
    -----
    A run costs one step per period (per period less the jitter), each ``O(N)``,
    whatever the offsets: each agent is advanced exactly to its own sample.

    Examples
    --------
    >>> import scalesync as ss
    >>> ss.Sampling(period=0.05, offsets="random", jitter=0.005)
    Sampling(period=0.05, offsets='random', jitter=0.005)
    """

    period: float
    offsets: float | str | Any = 0.0
    jitter: float = 0.0

    def __post_init__(self) -> None:
        period = as_positive_float(self.period, "period")
        object.__setattr__(self, "period", period)
        if isinstance(self.jitter, str | bool | np.bool_):
            raise ValueError(f"`jitter` must be a number in [0, period); got {self.jitter!r}")
        try:
            jitter = float(self.jitter)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"`jitter` must be a number in [0, period); got {self.jitter!r}"
            ) from exc
        if not (np.isfinite(jitter) and 0.0 <= jitter < period):
            raise ValueError(
                f"`jitter` must lie in [0, period) = [0, {period:g}) so that an agent's samples "
                f"stay in order; got {self.jitter!r}"
            )
        object.__setattr__(self, "jitter", jitter)
        offsets = self.offsets
        if isinstance(offsets, str):
            if offsets != "random":
                raise ValueError(
                    f"`offsets` must be a number, 'random' or an array of N numbers; got "
                    f"{offsets!r}"
                )
            return
        if isinstance(offsets, bool | np.bool_):
            raise ValueError(f"`offsets` must be a number, 'random' or an array; got {offsets!r}")
        try:
            arr = np.array(offsets, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"`offsets` must be a number, 'random' or an array of N numbers; got {offsets!r}"
            ) from exc
        if arr.ndim > 1:
            raise ValueError(
                f"`offsets` must be one number or one per agent; got shape {arr.shape}"
            )
        if not np.all(np.isfinite(arr)) or np.any(arr < 0) or np.any(arr >= period):
            raise ValueError(
                f"`offsets` must lie in [0, period) = [0, {period:g}); got {offsets!r}"
            )
        if arr.ndim == 0:
            object.__setattr__(self, "offsets", float(arr))
        else:
            arr.flags.writeable = False
            object.__setattr__(self, "offsets", arr)

    def __repr__(self) -> str:
        off = self.offsets
        shown = f"array of {off.size}" if isinstance(off, np.ndarray) else repr(off)
        return f"Sampling(period={self.period!r}, offsets={shown}, jitter={self.jitter!r})"

    @property
    def random(self) -> bool:
        """Whether the clocks need random numbers (random offsets or jitter)."""
        return isinstance(self.offsets, str) or self.jitter > 0.0

    def resolve(
        self, network: Network, seed: Any, *, noise: Noise | None = None,
        switching: Switching | None = None,
    ) -> ResolvedSampling:  # fmt: skip
        """The clocks of the agents of ``network`` (with ``noise`` and ``switching``),
        drawn from ``seed`` where they are random."""
        n_agents = network.n_agents
        level = 0.0 if noise is None else noise.measurement
        process = 0.0 if noise is None else noise.process
        failing = 0.0 if switching is None else switching.link_failure
        if switching is None:
            graphs, starts, cycle = (network.adjacency,), np.zeros(1), 0.0
        else:
            graphs, starts, cycle = switching.schedule(network)
        offsets = self.offsets
        if isinstance(offsets, np.ndarray) and offsets.size != n_agents:
            raise ValueError(
                f"`sampling.offsets` has {offsets.size} entries for a network of {n_agents} "
                "agents: give one offset per agent (or one number)"
            )
        random = self.random or level > 0 or process > 0 or failing > 0
        if random and seed is None:
            raise ValueError(
                "the sampling clocks are random (offsets='random' or jitter > 0), or the "
                "noise or the link failures are: pass `seed=`"
            )
        if random:
            base = (
                seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
            )
            child = np.random.SeedSequence(base.entropy, spawn_key=(*base.spawn_key, CLOCK_STREAM))
            rng = np.random.default_rng(child)
            seeds = rng.integers(1, 2**31 - 1, size=(n_agents, 3)).astype(np.float64)
        else:
            rng, seeds = None, np.ones((n_agents, 3))
        if isinstance(offsets, str):
            assert rng is not None
            values = rng.uniform(0.0, self.period, size=n_agents)
        else:
            values = np.broadcast_to(np.asarray(offsets, dtype=np.float64), (n_agents,)).copy()
        return ResolvedSampling(
            self.period, values, self.jitter, seeds, noise=level, link_failure=failing,
            graphs=tuple(graphs), starts=np.asarray(starts, dtype=np.float64), cycle=cycle,
            process=process,
        )  # fmt: skip

    def settings(self) -> dict[str, Any]:
        """What a result records about the clocks."""
        off = self.offsets
        return {
            "period": self.period,
            "offsets": off.tolist() if isinstance(off, np.ndarray) else off,
            "jitter": self.jitter,
        }
