"""The frozen result of a simulation and the metrics computed from it."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._design import Design
from .._network import Network
from .._validation import as_positive_float
from ._files import load_simulation, save_simulation, simulation_to_csv
from ._options import check_level

__all__ = ["Band", "Simulation"]


@dataclass(frozen=True)
class Band:
    """The band a noisy run's relative synchronization error enters and stays in.

    Attributes
    ----------
    level : float
        The band: the largest relative error over the last ``tail`` of the run.
    entered : float
        When the error entered the band for good (``settling_time(level)``).
    mean, std, p95 : float
        Statistics of the relative error over the tail.
    tail : float
        The fraction of the recorded run the statistics cover.
    """

    level: float
    entered: float
    mean: float
    std: float
    p95: float
    tail: float


Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Simulation:
    """Trajectories of a networked closed loop, with how they were obtained.

    The time axis is first everywhere.

    Attributes
    ----------
    t : ndarray, shape (T,)
        Recorded times.
    x : ndarray, shape (T, N, n)
        Agent states ``x_i(t)``.
    xr : ndarray, shape (T, n)
        Exosystem state ``x_r(t)``.
    controller : ndarray, shape (T, N, n_c)
        Protocol states: ``χ_i`` (full-state), or ``(x̂_i, χ_i)`` (partial-state).
    u, sat_u : ndarray, shape (T, N, m)
        Inputs ``u_i = ρ K χ_i`` before and after saturation.
    design : Design
    network : Network
    settings : dict
        Horizon, method, tolerances, seed, initial-condition distribution, saturation.
    status : str
        ``"finished"`` (reached ``t_final``), ``"synchronized"`` (the ``until`` event fired),
        ``"failed"`` (solver failure), ``"diverged"`` (NaN or blow-up) or ``"budget"``
        (step or wall-time budget exhausted).
    message : str
        What happened, in words.
    stats : dict
        ``n_steps``, ``nfev``, ``njev``, ``wall_time`` (seconds); ``n_kinks`` (the
        saturation's switches located, where the method locates them); ``accuracy`` and
        ``estimate_time`` (seconds) with the error estimate.
    """

    t: Array
    x: Array
    xr: Array
    controller: Array
    u: Array
    sat_u: Array
    design: Design = field(repr=False)
    network: Network = field(repr=False)
    settings: dict[str, Any] = field(repr=False)
    status: str = "finished"
    message: str = ""
    stats: dict[str, Any] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        for name in ("t", "x", "xr", "controller", "u", "sat_u"):
            arr = np.asarray(getattr(self, name), dtype=np.float64)
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    @property
    def accuracy(self) -> float | None:
        """Estimated global error at the last record: ``max_i |x_i - x_i,true|`` (entries)
        over the initial synchronization error ``max_i ||x_i(0) - x_r(0)||``, from a second
        solution at ten times the tolerances (``simulate(error_estimate=True)``, the
        default); ``None`` when not estimated, or for a run that diverged or failed."""
        value = self.stats.get("accuracy")
        return None if value is None else float(value)

    @property
    def success(self) -> bool:
        """True when the run reached its horizon or its ``until`` event without failing."""
        return self.status in ("finished", "synchronized")

    @property
    def chi(self) -> Array:
        """``χ_i(t)``, shape ``(T, N, n)``."""
        return self.controller[:, :, -self.x.shape[2] :]

    @property
    def x_hat(self) -> Array | None:
        """``x̂_i(t)`` for partial-state protocols, else ``None``."""
        n = self.x.shape[2]
        return self.controller[:, :, :n] if self.controller.shape[2] == 2 * n else None

    def sync_error(self, *, relative: bool = False) -> Array:
        """``max_i ||x_i(t) - x_r(t)||`` over time; ``relative`` divides by its value at t=0."""
        if not isinstance(relative, bool | np.bool_):
            raise TypeError(f"`relative` must be True or False; got {relative!r}")
        err = np.linalg.norm(self.x - self.xr[:, None, :], axis=2).max(axis=1)
        if relative:
            return err / err[0] if err[0] > 0 else err
        return err

    def settling_time(self, tol: float = 1e-3, *, relative: bool = True) -> float:
        """First recorded time after which the (relative) sync error stays ``<= tol``.

        Returns ``inf`` when the error is above ``tol`` at the last recorded time.
        """
        tol = check_level(tol, "tol") if relative else as_positive_float(tol, "tol")
        err = self.sync_error(relative=relative).copy()
        until = self.settings.get("until")
        if relative and self.status == "synchronized" and until is not None and tol >= until:
            # the run stopped where the error reached `until` (to root-finding accuracy)
            err[-1] = min(err[-1], until)
        above = np.nonzero(err > tol)[0]
        if above.size == 0:
            return 0.0
        last = int(above[-1])
        if last == err.size - 1:
            return math.inf
        # interpolate the crossing in log-error between the last point above and the next
        e1, e2 = err[last], err[last + 1]
        t1, t2 = self.t[last], self.t[last + 1]
        if e2 <= 0:
            return float(t2)
        s = (math.log(e1) - math.log(tol)) / (math.log(e1) - math.log(e2))
        return float(t1 + s * (t2 - t1))

    def noise_band(self, *, tail: float = 0.25) -> Band:
        """The band the relative synchronization error enters and stays in (for runs with
        noise, where it no longer goes to 0): its level is the largest error over the last
        ``tail`` of the recorded run, and ``entered`` the time from which the error stays
        in it, the band-based settling time.

        Parameters
        ----------
        tail : float in (0, 1), default 0.25
            The fraction of the run (by time) taken as the stationary part; the run should
            be long enough for it to be.
        """
        tail = check_level(tail, "tail")
        err = self.sync_error(relative=True)
        end = float(self.t[-1])
        last = err[self.t >= (1.0 - tail) * end]
        level = float(last.max())
        entered = self.settling_time(level) if level < 1.0 else 0.0
        return Band(
            level=level,
            entered=entered,
            mean=float(last.mean()),
            std=float(last.std()),
            p95=float(np.percentile(last, 95)),
            tail=tail,
        )

    def saturated_fraction(self) -> float:
        """Fraction of the recorded time during which some input is saturated."""
        level = np.asarray(self.settings.get("saturation", 1.0))
        sat = np.any(np.abs(self.u) >= level, axis=(1, 2)).astype(float)
        if self.t.size < 2:
            return float(sat[0]) if sat.size else 0.0
        dt = np.diff(self.t)
        # a fraction: rounding of the sum must not carry it past 1
        return min(1.0, float(np.sum(dt * sat[:-1]) / (self.t[-1] - self.t[0])))

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write to a self-describing HDF5 file (atomically); read back with :meth:`load`."""
        return save_simulation(self, path)

    @staticmethod
    def load(path: str | os.PathLike[str]) -> Simulation:
        """Read a file written by :meth:`save` (the design is re-checked)."""
        sim: Simulation = load_simulation(Simulation, path)
        return sim

    def to_xarray(self) -> Any:
        """The run as an ``xarray.Dataset`` (extra ``xarray``).

        Dimensions ``time``, ``agent``, ``state``, ``input``, ``controller_state``;
        variables ``x``, ``xr``, ``controller``, ``u``, ``sat_u``, ``sync_error``; a ``root``
        coordinate on ``agent``; attributes with the design, the network, the settings,
        the status and the versions (JSON). :meth:`from_xarray` reads it back.
        """
        from .._xarray import simulation_to_xarray

        return simulation_to_xarray(self)

    @staticmethod
    def from_xarray(ds: Any) -> Simulation:
        """The run held by a Dataset of :meth:`to_xarray` (the design is re-checked)."""
        from .._xarray import simulation_from_xarray

        sim: Simulation = simulation_from_xarray(Simulation, ds)
        return sim

    def to_netcdf(self, path: str | os.PathLike[str]) -> Path:
        """Write :meth:`to_xarray` as NetCDF4 through h5netcdf (atomically); read it back
        with :meth:`load_netcdf` or ``xarray.open_dataset(path, engine="h5netcdf")``."""
        from .._xarray import simulation_to_netcdf

        return simulation_to_netcdf(self, path)

    @staticmethod
    def load_netcdf(path: str | os.PathLike[str]) -> Simulation:
        """Read a file written by :meth:`to_netcdf`."""
        from .._xarray import open_netcdf

        sim: Simulation = open_netcdf(Simulation, path)
        return sim

    def to_csv(
        self,
        path: str | os.PathLike[str],
        *,
        every: int = 1,
        agents: Any = None,
        progress: bool = False,
    ) -> Path:
        """Export t, the sync error, x_r, every x_i, u_i and sat(u_i) as CSV (atomically).

        Parameters
        ----------
        path : path
            The CSV file.
        every : int, default 1
            Keep every ``every``-th record (and always the last): CSV text takes about
            24 bytes a number, so a 2,000-agent run's full record is hundreds of MB.
        agents : sequence of int, optional
            Write only these agents' columns (the sync error stays over all agents).
        progress : bool, default False
            A progress bar (on a terminal) while writing.

        Returns
        -------
        Path
        """

        return simulation_to_csv(self, path, every=every, agents=agents, progress=progress)

    def input_floor(self, tol: float = 1e-3) -> float:
        """The settling time no controller with these saturation levels could beat from
        this run's initial errors (:func:`scalesync.input_floor`)."""
        from .._floor import input_floor

        return input_floor(
            self.design.agent,
            self.x[0] - self.xr[0],
            saturation=self.settings.get("saturation", 1.0),
            tol=tol,
        )

    def summary(self) -> str:
        """One paragraph: what ran, how it ended, the synchronization reached, beside the
        two floors of its settling time (the network's and the inputs')."""
        rel = self.sync_error(relative=True)
        floor = self.network.settling_floor(1e-3) if self.network.n_agents <= 2000 else None
        floors = [f"input floor {self.input_floor(1e-3):.4g}"]
        if floor is not None:
            floors.insert(0, f"network floor {floor / self.design.coupling_gain:.4g}")
        floor_text = f" ({', '.join(floors)})"
        return (
            f"{self.design.protocol.name} on {self.network!r}: {self.status} "
            f"({self.message}); t = {self.t[-1]:.6g}, relative sync error {rel[-1]:.3e} "
            f"(peak {rel.max():.3g}), settling time (1e-3) {self.settling_time(1e-3):.6g}"
            f"{floor_text}, {self.stats.get('n_steps', 0)} steps, "
            f"{self.stats.get('wall_time', 0.0):.2f} s"
            + ("" if self.accuracy is None else f", estimated error {self.accuracy:.1e}")
        )
