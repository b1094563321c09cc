"""A simulation's files, beside :class:`Simulation`: self-describing HDF5 and CSV.

An HDF5 file holds the trajectories, the design (model and every gain), the network (as
CSR arrays and the root set), the settings, the status and the versions of scalesync and
its dependencies. Every dataset carries a ``description`` attribute naming its axes. Every
write is atomic (:func:`scalesync._files.atomic_path`). The reading functions take the
class to build, so that this module does not import :class:`Simulation` (which imports
it).
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path
from typing import IO, Any

import numpy as np

from .._files import atomic_path, versions, write_text
from .._records import design_from_record, network_from_record
from ._outcome import Status

__all__ = [
    "FORMAT",
    "check_consistent",
    "csv_plan",
    "load_simulation",
    "save_simulation",
    "simulation_from_parts",
    "simulation_to_csv",
]

FORMAT = "scalesync.simulation"
FORMAT_VERSION = 1


def save_simulation(sim: Any, path: str | os.PathLike[str]) -> Path:
    """Write ``sim`` to an HDF5 file at ``path`` (atomically) and return the path."""
    import h5py

    d = sim.design
    net = sim.network
    adj = net.adjacency
    with atomic_path(path, suffix=".h5") as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format"] = FORMAT
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["status"] = sim.status
        f.attrs["message"] = sim.message
        f.attrs["settings"] = json.dumps(sim.settings)
        f.attrs["stats"] = json.dumps(sim.stats)
        f.attrs["versions"] = json.dumps(versions())
        traj = f.create_group("trajectories")
        for name, desc in (
            ("t", "time, shape (T,)"),
            ("x", "agent states x_i(t), shape (T, N, n)"),
            ("xr", "exosystem state x_r(t), shape (T, n)"),
            ("controller", "protocol states: chi (full-state) or (x_hat, chi), shape (T, N, n_c)"),
            ("u", "inputs before saturation u_i(t), shape (T, N, m)"),
        ):
            ds = traj.create_dataset(name, data=getattr(sim, name), compression="gzip")
            ds.attrs["description"] = desc
        g = f.create_group("design")
        g.attrs["protocol"] = d.protocol.number
        g.attrs["kind"] = d.protocol.kind
        g.attrs["coupling"] = d.protocol.coupling
        g.attrs["rho"] = d.rho
        g.attrs["coupling_gain"] = d.coupling_gain
        g.attrs["choices"] = json.dumps(d.choices)
        for name in ("A", "B", "C"):
            g.create_dataset(name, data=getattr(d.agent, name))
        gains = g.create_group("gains")
        for name, value in d.gains.as_dict().items():
            gains.create_dataset(name, data=value)
        g.create_dataset("feedback", data=d.feedback).attrs["description"] = (
            "u_i = feedback @ chi_i"
        )
        n = f.create_group("network")
        n.attrs["name"] = net.name
        n.attrs["n_agents"] = net.n_agents
        n.attrs["description"] = "CSR adjacency: adjacency[i, j] = a_ij (i receives from j)"
        n.create_dataset("indptr", data=adj.indptr)
        n.create_dataset("indices", data=adj.indices)
        n.create_dataset("data", data=adj.data)
        n.create_dataset("roots", data=np.asarray(net.roots, dtype=np.int64))
    return Path(path)


def load_simulation(cls: type, path: str | os.PathLike[str]) -> Any:
    """Read a file written by :meth:`Simulation.save`; the design is re-checked on load,
    and a file that is missing, damaged or not scalesync's is refused naming the path."""
    from .._errors import ScalesyncError

    if not Path(path).is_file():
        raise FileNotFoundError(f"{path}: no such file")
    try:
        sim = _read_simulation(cls, path)
    except (OSError, KeyError, json.JSONDecodeError) as exc:
        raise ScalesyncError(
            f"{path} is not a readable scalesync simulation file ({type(exc).__name__}: {exc})"
        ) from exc
    check_consistent(sim, str(path))
    return sim


#: The statuses a simulation can end with.
STATUSES = tuple(s.label for s in Status)


def check_consistent(sim: Any, where: str) -> None:
    """Refuse a read-back simulation whose arrays, network and design do not fit."""
    from .._errors import ScalesyncError

    T = sim.t.shape[0] if sim.t.ndim == 1 else -1
    N, n = sim.network.n_agents, sim.design.agent.n
    nc = 2 * n if sim.design.coupling == "partial" else n
    m = sim.design.agent.m
    expected = {
        "x": (T, N, n),
        "xr": (T, n),
        "controller": (T, N, nc),
        "u": (T, N, m),
    }
    bad = [f"{k} {getattr(sim, k).shape} (expected {v})" for k, v in expected.items()
           if getattr(sim, k).shape != v]  # fmt: skip
    if T < 1 or bad:
        raise ScalesyncError(f"{where} is damaged: the arrays do not fit: {', '.join(bad)}")
    if T > 1 and not np.all(np.diff(sim.t) > 0):
        raise ScalesyncError(f"{where} is damaged: its times are not increasing")
    if sim.status not in STATUSES:
        raise ScalesyncError(f"{where} is damaged: unknown status {sim.status!r}")


def _read_simulation(cls: type, path: str | os.PathLike[str]) -> Any:
    import h5py

    from .._errors import ScalesyncError

    with h5py.File(path, "r") as f:
        if f.attrs.get("format") != FORMAT:
            raise ScalesyncError(f"{path} is not a scalesync simulation file")
        if int(f.attrs.get("format_version", FORMAT_VERSION)) > FORMAT_VERSION:
            raise ScalesyncError(
                f"{path} was written by a newer scalesync (format version "
                f"{f.attrs['format_version']}); upgrade scalesync to read it"
            )
        g = f["design"]
        d = design_from_record(
            {
                "A": g["A"][()],
                "B": g["B"][()],
                "C": g["C"][()],
                "kind": str(g.attrs["kind"]),
                "coupling": str(g.attrs["coupling"]),
                "rho": float(g.attrs["rho"]),
                "coupling_gain": float(g.attrs.get("coupling_gain", 1.0)),
                "gains": {k: v[()] for k, v in g["gains"].items()},
            }
        )
        n = f["network"]
        net = network_from_record(
            {
                "name": str(n.attrs["name"]),
                "n_agents": int(n.attrs["n_agents"]),
                **{k: n[k][()] for k in ("indptr", "indices", "data", "roots")},
            }
        )
        traj = f["trajectories"]
        return simulation_from_parts(
            cls,
            {k: traj[k][()] for k in ("t", "x", "xr", "controller", "u")},
            design=d,
            network=net,
            attrs=f.attrs,
        )


def simulation_from_parts(
    cls: type, arrays: dict[str, Any], *, design: Any, network: Any, attrs: Any
) -> Any:
    """A :class:`Simulation` from its arrays (``t, x, xr, controller, u``), its design and
    network, and the attributes a file keeps (``settings`` and ``stats`` as JSON, ``status``,
    ``message``); ``sat_u`` is recomputed from ``u`` at the recorded saturation levels."""
    from .._saturation import saturate

    settings = json.loads(attrs["settings"])
    u = np.asarray(arrays["u"])
    return cls(
        t=np.asarray(arrays["t"]),
        x=np.asarray(arrays["x"]),
        xr=np.asarray(arrays["xr"]),
        controller=np.asarray(arrays["controller"]),
        u=u,
        sat_u=saturate(u, settings.get("saturation", 1.0)),
        design=design,
        network=network,
        settings=settings,
        status=str(attrs["status"]),
        message=str(attrs["message"]),
        stats=json.loads(attrs["stats"]),
    )


#: Characters per number in the CSV (``%.17g`` and a comma), for the size estimate.
_CSV_CHARS = 24


def csv_plan(
    sim: Any, *, every: int = 1, agents: Any = None
) -> tuple[np.ndarray, np.ndarray, int]:
    """The records and agents :func:`simulation_to_csv` writes, and its size in bytes."""
    from .._validation import as_count

    every = as_count(every, "every")
    T, N, n = sim.x.shape
    m = sim.u.shape[2]
    rows = np.arange(0, T, min(every, max(T, 1)))
    if T and rows[-1] != T - 1:
        rows = np.append(rows, T - 1)  # always the last record
    if agents is None:
        cols = np.arange(N)
    else:
        raw = np.asarray(agents)
        if raw.dtype.kind not in "iu":
            raise ValueError(f"`agents` must be indices in 0..{N - 1}; got {agents!r}")
        cols = np.unique(raw.astype(np.int64).ravel())
        if cols.size == 0 or cols[0] < 0 or cols[-1] >= N:
            raise ValueError(f"`agents` must be indices in 0..{N - 1}; got {agents!r}")
    width = 2 + n + cols.size * (n + 2 * m)
    return rows, cols, int(rows.size * width * _CSV_CHARS)


def simulation_to_csv(
    sim: Any,
    path: str | os.PathLike[str],
    *,
    every: int = 1,
    agents: Any = None,
    progress: bool = False,
) -> Path:
    """One row per recorded time: t, the sync error, x_r, every x_i, u_i and sat(u_i).

    ``every`` keeps every k-th record (and the last), ``agents`` a subset of the agents
    (the sync error is still over all of them). Rows are written in blocks, with a
    progress bar when ``progress`` and standard error is a terminal.
    """
    from .._progress import progress_bar

    rows, cols, size = csv_plan(sim, every=every, agents=agents)
    n = sim.x.shape[2]
    m = sim.u.shape[2]
    header = ["t", "sync_error"] + [f"xr_{k}" for k in range(n)]
    header += [f"x_{i}_{k}" for i in cols for k in range(n)]
    header += [f"u_{i}_{k}" for i in cols for k in range(m)]
    header += [f"sat_u_{i}_{k}" for i in cols for k in range(m)]
    err = sim.sync_error()

    def write(fh: IO[str]) -> None:
        writer = csv.writer(fh)
        writer.writerow(header)
        block = max(1, int(2**24 // max(len(header) * _CSV_CHARS, 1)))  # ~16 MB of text
        bar = progress_bar(
            total=size, desc=Path(path).name, unit="B", unit_scale=True, enabled=progress,
            leave=False, delay=1.0,
        )  # fmt: skip
        with bar:
            for start in range(0, rows.size, block):
                r = rows[start : start + block]
                k = r.size
                data = np.column_stack(
                    [
                        sim.t[r],
                        err[r],
                        sim.xr[r],
                        sim.x[r][:, cols].reshape(k, -1),
                        sim.u[r][:, cols].reshape(k, -1),
                        sim.sat_u[r][:, cols].reshape(k, -1),
                    ]
                )
                writer.writerows(np.char.mod("%.17g", data).tolist())
                bar.update(k * len(header) * _CSV_CHARS)

    return write_text(path, write)
