"""Designs and networks as plain records (lists and numbers) and back, for result files.

HDF5 files, NetCDF4 attributes and campaign stores keep a design as the model and every
gain, and a network as its CSR adjacency, roots and name; rebuilding a design re-checks
it against the paper's conditions.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

__all__ = [
    "design_from_record",
    "design_record",
    "network_from_record",
    "network_record",
    "plain",
]


def design_record(d: Any) -> dict[str, Any]:
    """What rebuilds ``d`` (model, protocol and every gain), as plain lists and numbers."""
    return {
        "A": d.agent.A.tolist(),
        "B": d.agent.B.tolist(),
        "C": d.agent.C.tolist(),
        "protocol": d.protocol.number,
        "kind": d.protocol.kind,
        "coupling": d.protocol.coupling,
        "rho": d.rho,
        "coupling_gain": d.coupling_gain,
        "gains": {k: np.asarray(v).tolist() for k, v in d.gains.as_dict().items()},
    }


def design_from_record(record: dict[str, Any]) -> Any:
    """The design of :func:`design_record` (or of a file), re-checked by ``design()``."""
    from ._agent import Agent
    from ._design import design as make_design

    agent = Agent(np.asarray(record["A"]), np.asarray(record["B"]), np.asarray(record["C"]))
    gains: dict[str, Any] = {k: np.asarray(v) for k, v in record["gains"].items()}
    if record["kind"] == "neutrally_stable":
        gains = {k: v for k, v in gains.items() if k in ("P", "F")}
    return make_design(
        agent,
        coupling=str(record["coupling"]),
        rho=float(record["rho"]),
        kind=str(record["kind"]),
        coupling_gain=float(record.get("coupling_gain", 1.0)),
        **gains,
    )


def network_record(net: Any) -> dict[str, Any]:
    """The network as CSR lists, its root set and name."""
    adj = net.adjacency
    return {
        "name": net.name,
        "n_agents": net.n_agents,
        "indptr": adj.indptr.tolist(),
        "indices": adj.indices.tolist(),
        "data": adj.data.tolist(),
        "roots": list(net.roots),
    }


def network_from_record(record: dict[str, Any]) -> Any:
    """The network of :func:`network_record` (or of a file), re-checked."""
    from scipy import sparse

    from ._network import Network

    N = int(record["n_agents"])
    adj = sparse.csr_array(
        (np.asarray(record["data"]), np.asarray(record["indices"]), np.asarray(record["indptr"])),
        shape=(N, N),
    )
    return Network(adj, tuple(int(r) for r in record["roots"]), str(record["name"]))


def plain(value: Any) -> Any:
    """``value`` as JSON-able data, whole: arrays as lists, option objects (dataclasses) as
    their fields, dicts with their keys sorted, anything else by its ``repr``."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
        return {"type": type(value).__name__, **fields}
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return repr(value)
