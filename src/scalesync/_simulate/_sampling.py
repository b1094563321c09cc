"""``Sampling``: the agents' controllers on digital clocks, with zero-order holds.

:class:`Sampling` is the user's option (checked when it is made); :meth:`Sampling.resolve`
turns it, for one network and seed, into the per-agent offsets and jitter seeds that the
``"ZOH"`` method runs (:mod:`._engines._numba._sampled`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validation import as_positive_float

__all__ = ["ResolvedSampling", "Sampling", "check_sampling"]

Array = NDArray[np.float64]

#: The child of the run's seed that draws the clocks (offsets and jitter), so that adding
#: sampling to a run does not change its initial states.
CLOCK_STREAM = 1


@dataclass(frozen=True, eq=False)
class ResolvedSampling:
    """The clocks of one run: ``period``, each agent's ``offsets`` in ``[0, period)``,
    ``jitter`` and each agent's jitter seed (an integer in ``[1, 2^31 - 2]``)."""

    period: float
    offsets: Array
    jitter: float
    seeds: Array

    @property
    def common(self) -> bool:
        """Whether every agent samples at the same instants."""
        return self.jitter == 0.0 and bool(np.all(self.offsets == self.offsets[0]))


@dataclass(frozen=True)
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
    With a common clock a run costs one step per period. With offsets or jitter every
    distinct sample instant is a step, each ``O(N)``: about ``N`` times as many steps on
    a network of ``N`` agents with random offsets.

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

    def resolve(self, n_agents: int, seed: Any) -> ResolvedSampling:
        """The clocks of ``n_agents`` agents, drawn from ``seed`` where they are random."""
        offsets = self.offsets
        if isinstance(offsets, np.ndarray) and offsets.size != n_agents:
            raise ValueError(
                f"`sampling.offsets` has {offsets.size} entries for a network of {n_agents} "
                "agents: give one offset per agent (or one number)"
            )
        if self.random and seed is None:
            raise ValueError(
                "the sampling clocks are random (offsets='random' or jitter > 0): pass `seed=`"
            )
        if self.random:
            base = (
                seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
            )
            child = np.random.SeedSequence(base.entropy, spawn_key=(*base.spawn_key, CLOCK_STREAM))
            rng = np.random.default_rng(child)
            seeds = rng.integers(1, 2**31 - 1, size=n_agents).astype(np.float64)
        else:
            rng, seeds = None, np.ones(n_agents)
        if isinstance(offsets, str):
            assert rng is not None
            values = rng.uniform(0.0, self.period, size=n_agents)
        else:
            values = np.broadcast_to(np.asarray(offsets, dtype=np.float64), (n_agents,)).copy()
        return ResolvedSampling(self.period, values, self.jitter, seeds)

    def settings(self) -> dict[str, Any]:
        """What a result records about the clocks."""
        off = self.offsets
        return {
            "period": self.period,
            "offsets": off.tolist() if isinstance(off, np.ndarray) else off,
            "jitter": self.jitter,
        }


def check_sampling(sampling: Any) -> Sampling | None:
    """``sampling``: None or a :class:`Sampling`."""
    if sampling is None or isinstance(sampling, Sampling):
        return sampling
    raise TypeError(
        f"`sampling` must be a scalesync.Sampling; got {type(sampling).__name__}: pass "
        "sampling=ss.Sampling(period=...)"
    )
