"""What :func:`scalesync.margin` returns: one :class:`MarginRow` per family and size, in
a :class:`Margin` that draws and tabulates them."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Margin", "MarginRow"]


@dataclass(frozen=True)
class MarginRow:
    """The margin on one family at one size.

    Attributes
    ----------
    family : str
    n_agents : int
    value : float
        The largest value tried at which every run synchronized (the margin); ``nan``
        when none did down to the search's floor.
    failing : float
        The smallest value tried at which some run did not (``inf`` when every run
        synchronized up to the search's ceiling). The margin lies in ``[value, failing)``.
    beyond : str
        What the first run that failed at ``failing`` did: ``"diverged"``,
        ``"oscillates"`` (bounded, not converging), ``"stalls"`` (still converging, too
        slowly for the horizon), or ``""``.
    horizons : tuple of float
        Each seed's horizon (``HORIZON`` times its continuous loop's time to ``LEVEL``).
    runs : int
        Simulations this row took. A value stops at the first run that fails, and the
        network that failed last runs first at the next value.
    max_in_degree : float
        The largest ``ℓ̄_ii`` (weighted in-degree plus ``ι_i``) over the seeds' networks:
        what sets a sampling-period margin (see docs/deployment.md).
    linear : float
        The margin of the loop while nothing saturates, the smallest over the seeds'
        networks: :func:`scalesync.linear_sampling_margin` for the sampling period,
        :func:`scalesync.linear_delay_margin` for a delay of continuous controllers
        (``nan`` for a link failure, for sampled controllers' delays, and where a
        network's cycles join too many agents for it). ``value`` is at most about this;
        below it, the saturation sets the margin.
    """

    family: str
    n_agents: int
    value: float
    failing: float
    beyond: str
    horizons: tuple[float, ...]
    runs: int
    max_in_degree: float = float("nan")
    linear: float = float("nan")


@dataclass(frozen=True)
class Margin:
    """What :func:`margin` found: one :class:`MarginRow` per family and size.

    Attributes
    ----------
    parameter : str
    rows : tuple of MarginRow
    settings : dict
        How it was searched (seeds, tolerance, level, horizon factor).
    wall_time : float
    """

    parameter: str
    rows: tuple[MarginRow, ...]
    settings: dict[str, Any] = field(default_factory=dict)
    wall_time: float = 0.0

    def values(self, family: str) -> tuple[list[int], list[float]]:
        """Sizes and margins of one family, by size."""
        rows = sorted((r for r in self.rows if r.family == family), key=lambda r: r.n_agents)
        if not rows:
            raise KeyError(f"no family {family!r} here; it has {self.families}")
        return [r.n_agents for r in rows], [r.value for r in rows]

    @property
    def families(self) -> list[str]:
        """The families searched, in order."""
        return list(dict.fromkeys(r.family for r in self.rows))

    def flatness(self, family: str) -> float:
        """Smallest over largest margin across the sizes of ``family`` (1: flat in N)."""
        _, values = self.values(family)
        arr = np.asarray(values)
        return float(arr.min() / arr.max()) if np.all(np.isfinite(arr)) else float("nan")

    def table(self) -> str:
        """The margins as a Markdown table."""
        linear = any(not np.isnan(r.linear) for r in self.rows)
        lines = [
            f"| family | N | max ℓ̄_ii | {self.parameter} margin | fails at | past it |"
            + (" linear regime |" if linear else ""),
            "|---|---|---|---|---|---|" + ("---|" if linear else ""),
        ]
        for r in self.rows:
            lines.append(
                f"| {r.family} | {r.n_agents} | {r.max_in_degree:g} | {r.value:.4g} | "
                f"{r.failing:.4g} | {r.beyond} |" + (f" {r.linear:.4g} |" if linear else "")
            )
        return "\n".join(lines)

    def plot(self, ax: Any = None) -> Any:
        """Margin against ``N`` per family (log-log): a scale-free margin is flat. Each
        family's linear-regime margin (:attr:`MarginRow.linear`) is drawn dashed in the
        same colour, where it is known."""
        if ax is None:
            from .plotting import _pyplot

            ax = _pyplot().subplots(figsize=(6, 4))[1]
        for fam in self.families:
            sizes, values = self.values(fam)
            (line,) = ax.plot(sizes, values, "o-", label=fam)
            rows = sorted((r for r in self.rows if r.family == fam), key=lambda r: r.n_agents)
            linear = [r.linear for r in rows]
            if np.any(np.isfinite(linear)):
                ax.plot(sizes, linear, "--", color=line.get_color(),
                        label=f"{fam}, linear regime")  # fmt: skip
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("agents N")
        ax.set_ylabel(f"{self.parameter} margin")
        ax.legend()
        return ax
