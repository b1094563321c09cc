"""Figures of a simulation, drawn as the paper draws them (Matplotlib, imported lazily).

``plot_states``: every state component of every agent against the exosystem's, over time.
``plot_sync_error``: the relative synchronization error on a log scale.
``plot_inputs``: the saturated inputs ``σ(u_i)``.
``save_figures``: all three as PNG files.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ._files import atomic_path
from ._simulate import Simulation

__all__ = ["plot_inputs", "plot_states", "plot_sync_error", "save_figures"]


def _pyplot() -> Any:
    try:
        import matplotlib

        if "MPLBACKEND" not in os.environ:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise ImportError("plotting needs Matplotlib: pip install 'scalesync[plot]'") from exc
    return plt


def _agents(sim: Simulation, max_agents: int) -> np.ndarray:
    N = sim.x.shape[1]
    if N <= max_agents:
        return np.arange(N)
    return np.unique(np.linspace(0, N - 1, max_agents).round().astype(int))


def plot_states(sim: Simulation, *, max_agents: int = 50, title: str | None = None) -> Any:
    """One panel per state component: ``x_i,k(t)`` of every agent and ``x_r,k(t)``.

    With more than ``max_agents`` agents, an evenly spaced subset is drawn.
    """
    plt = _pyplot()
    n = sim.x.shape[2]
    cols = 1 if n <= 3 else 2
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(
        rows, cols, figsize=(7 * cols, 2.0 * rows + 1), sharex=True, squeeze=False
    )
    shown = _agents(sim, max_agents)
    for k in range(n):
        ax = axes.flat[k]
        ax.plot(sim.t, sim.x[:, shown, k], lw=0.9, alpha=0.8)
        ax.plot(sim.t, sim.xr[:, k], "k--", lw=2.0, label="exosystem $x_r$")
        ax.set_ylabel(f"$x_{{i,{k + 1}}}$")
        ax.grid(alpha=0.3)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    axes.flat[0].legend(loc="upper right", fontsize="small")
    for k in range(max(0, n - cols), n):  # the lowest visible panel of each column
        axes.flat[k].xaxis.set_tick_params(labelbottom=True)
        axes.flat[k].set_xlabel("t")
    fig.suptitle(title or f"{sim.design.protocol.name}, N = {sim.x.shape[1]}")
    fig.tight_layout()
    return fig


def plot_sync_error(sim: Simulation, *, tol: float | None = 1e-3, title: str | None = None) -> Any:
    """The relative synchronization error ``max_i ||x_i - x_r|| / (value at 0)``, log scale."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.5))
    err = sim.sync_error(relative=True)
    ax.semilogy(sim.t, np.maximum(err, 1e-300), lw=1.5)
    if tol is not None:
        ax.axhline(tol, color="gray", ls=":", label=f"tolerance {tol:g}")
        ts = sim.settling_time(tol)
        if np.isfinite(ts):
            ax.axvline(ts, color="gray", ls="--", label=f"settling time {ts:.4g}")
        ax.legend(fontsize="small")
    ax.set_xlabel("t")
    ax.set_ylabel("relative sync error")
    ax.grid(alpha=0.3, which="both")
    ax.set_title(title or f"{sim.design.protocol.name}, N = {sim.x.shape[1]}")
    fig.tight_layout()
    return fig


def plot_inputs(sim: Simulation, *, max_agents: int = 50, title: str | None = None) -> Any:
    """One panel per input channel: the saturated inputs ``σ(u_i)`` of every agent."""
    plt = _pyplot()
    m = sim.u.shape[2]
    fig, axes = plt.subplots(m, 1, figsize=(7, 1.8 * m + 1), sharex=True, squeeze=False)
    shown = _agents(sim, max_agents)
    for k in range(m):
        ax = axes[k, 0]
        ax.plot(sim.t, sim.sat_u[:, shown, k], lw=0.9, alpha=0.8)
        ax.set_ylabel(f"$\\sigma(u_{{i,{k + 1}}})$")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t")
    fig.suptitle(title or f"saturated inputs, {sim.design.protocol.name}")
    fig.tight_layout()
    return fig


def save_figures(
    sim: Simulation, folder: str | os.PathLike[str], *, prefix: str = ""
) -> list[Path]:
    """Write the three figures as ``{prefix}states.png``, ``…sync_error.png``, ``…inputs.png``."""
    plt = _pyplot()
    out = Path(folder)
    written = []
    for name, maker in (
        ("states", plot_states),
        ("sync_error", plot_sync_error),
        ("inputs", plot_inputs),
    ):
        fig = maker(sim)
        path = out / f"{prefix}{name}.png"
        with atomic_path(path, suffix=".png") as tmp:
            fig.savefig(tmp, dpi=110, format="png")
        plt.close(fig)
        written.append(path)
    return written
