"""Labelled results: :class:`Simulation` and :class:`Batch` as xarray Datasets, NetCDF4.

xarray (and h5netcdf for files) are imported only here, and only when used (extra
``xarray``). A Dataset carries everything a :class:`Simulation` does: the trajectories on
named dimensions with coordinates, and as attributes the design, the network, the
settings, the status and the versions (JSON strings, so that NetCDF keeps them), from
which :func:`simulation_from_xarray` rebuilds and re-checks the design and the network.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from ._files import atomic_path, versions
from ._records import design_from_record, design_record, network_from_record, network_record
from ._simulate._files import FORMAT, check_consistent, simulation_from_parts

__all__ = [
    "batch_to_xarray",
    "import_xarray",
    "open_netcdf",
    "simulation_from_xarray",
    "simulation_to_netcdf",
    "simulation_to_xarray",
]


def import_xarray() -> Any:
    """The ``xarray`` module, or an ImportError naming the extra to install."""
    try:
        import xarray
    except ImportError as exc:
        raise ImportError("this needs xarray: pip install 'scalesync[xarray]'") from exc
    return xarray


def _controller_names(n: int, nc: int) -> list[str]:
    chi = [f"chi[{k}]" for k in range(n)]
    return chi if nc == n else [f"x_hat[{k}]" for k in range(n)] + chi


def simulation_to_xarray(sim: Any) -> Any:
    """``sim`` as a Dataset: dimensions ``time``, ``agent``, ``state``, ``input`` and
    ``controller_state``; variables ``x``, ``xr``, ``controller``, ``u``, ``sat_u`` and
    ``sync_error``."""
    xr = import_xarray()
    _, N, n = sim.x.shape
    m = sim.u.shape[2]
    nc = sim.controller.shape[2]
    ds = xr.Dataset(
        {
            "x": (("time", "agent", "state"), sim.x, {"long_name": "agent state x_i(t)"}),
            "xr": (("time", "state"), sim.xr, {"long_name": "exosystem state x_r(t)"}),
            "controller": (
                ("time", "agent", "controller_state"),
                sim.controller,
                {"long_name": "protocol state: chi (full-state) or (x_hat, chi)"},
            ),
            "u": (("time", "agent", "input"), sim.u, {"long_name": "input before saturation"}),
            "sat_u": (("time", "agent", "input"), sim.sat_u, {"long_name": "saturated input"}),
            "sync_error": (
                ("time",),
                sim.sync_error(),
                {"long_name": "synchronization error max_i ||x_i - x_r||"},
            ),
        },
        coords={
            "time": ("time", sim.t, {"long_name": "time"}),
            "agent": ("agent", np.arange(N)),
            "state": ("state", np.arange(n)),
            "input": ("input", np.arange(m)),
            "controller_state": ("controller_state", _controller_names(n, nc)),
            "root": ("agent", np.isin(np.arange(N), sim.network.roots)),
        },
        attrs={
            "format": FORMAT,
            "status": sim.status,
            "message": sim.message,
            "settings": json.dumps(sim.settings),
            "stats": json.dumps(sim.stats),
            "design": json.dumps(design_record(sim.design)),
            "network": json.dumps(network_record(sim.network)),
            "versions": json.dumps(versions() | {"xarray": xr.__version__}),
        },
    )
    return ds


def simulation_from_xarray(cls: type, ds: Any) -> Any:
    """The :class:`Simulation` (``cls``) of a Dataset from :func:`simulation_to_xarray` (or
    a file)."""
    from ._errors import ScalesyncError

    if ds.attrs.get("format") != FORMAT:
        raise ScalesyncError(
            "the Dataset is not a scalesync simulation (no attribute format = "
            f"{FORMAT!r}): make it with Simulation.to_xarray()"
        )
    arrays = {k: ds[k].values for k in ("x", "xr", "controller", "u")}
    sim = simulation_from_parts(
        cls,
        arrays | {"t": ds["time"].values},
        design=design_from_record(json.loads(ds.attrs["design"])),
        network=network_from_record(json.loads(ds.attrs["network"])),
        attrs=ds.attrs,
    )
    check_consistent(sim, "the Dataset")
    return sim


def simulation_to_netcdf(sim: Any, path: str | os.PathLike[str]) -> Path:
    """Write ``sim`` as NetCDF4 (through h5netcdf), atomically."""
    try:
        import h5netcdf  # noqa: F401
    except ImportError as exc:
        raise ImportError("NetCDF files need h5netcdf: pip install 'scalesync[xarray]'") from exc
    ds = simulation_to_xarray(sim)
    with atomic_path(path, suffix=".nc") as tmp:
        ds.to_netcdf(tmp, engine="h5netcdf")
    return Path(path)


def open_netcdf(cls: type, path: str | os.PathLike[str]) -> Any:
    """Read a file of :func:`simulation_to_netcdf` back into a :class:`Simulation` (``cls``)."""
    xr = import_xarray()
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        return simulation_from_xarray(cls, ds.load())


def batch_to_xarray(batch: Any) -> Any:
    """``batch`` as a Dataset with a ``run`` dimension.

    Networks of different sizes share an ``agent`` dimension as long as the largest; the
    states of the agents a network does not have are NaN (``n_agents`` says how many it
    has).
    """
    xr = import_xarray()
    B = len(batch)
    sizes = np.array([x.shape[0] for x in batch.x0])
    n = batch.xr0.shape[1]
    x0 = np.full((B, int(sizes.max()), n), np.nan)
    x_final = np.full_like(x0, np.nan)
    for b in range(B):
        x0[b, : sizes[b]] = batch.x0[b]
        x_final[b, : sizes[b]] = batch.x_final[b]
    return xr.Dataset(
        {
            "sync_error": (
                ("run", "time"),
                batch.sync_error,
                {"long_name": "relative synchronization error"},
            ),
            "t_event": (("run",), batch.t_event, {"long_name": "time the until level was met"}),
            "t_end": (("run",), batch.t_end, {"long_name": "where the integration ended"}),
            "status": (("run",), batch.statuses.astype(str)),
            "n_agents": (("run",), sizes),
            "x0": (("run", "agent", "state"), x0),
            "x_final": (("run", "agent", "state"), x_final),
            "xr0": (("run", "state"), batch.xr0),
            "xr_final": (("run", "state"), batch.xr_final),
        },
        coords={
            "run": ("run", np.arange(B)),
            "time": ("time", batch.t),
            "agent": ("agent", np.arange(int(sizes.max()))),
            "state": ("state", np.arange(n)),
        },
        attrs={
            "format": "scalesync.batch",
            "status": batch.status,
            "message": batch.message,
            "settings": json.dumps(batch.settings),
            "stats": json.dumps(batch.stats, default=lambda v: np.asarray(v).tolist()),
            "versions": json.dumps(versions() | {"xarray": xr.__version__}),
        },
    )
