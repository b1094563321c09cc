"""One campaign run, as executed on a worker: plain data in, a plain record out.

The function never raises for a problem of the run itself: an exception becomes a record
with ``status="error"`` and the traceback, so one bad run never stops a campaign.
"""

from __future__ import annotations

import functools
import json
import os
import socket
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from .._memory import memory_cap
from ._spec import RunTask

__all__ = ["BROKEN", "RECORD_FIELDS", "run_task"]

#: Statuses of runs that did not produce an answer: an exception in the run (``error``), a
#: run that killed its workers (quarantined) or whose solver failed (both ``failed``).
BROKEN: tuple[str, ...] = ("error", "failed")

#: Columns of a run's record, in store order.
RECORD_FIELDS: tuple[str, ...] = (
    "key",
    "config_hash",
    "family",
    "n_agents",
    "n_edges",
    "ic_magnitude",
    "rho",
    "sampling_period",
    "input_delay",
    "communication_delay",
    "link_failure",
    "rep",
    "status",
    "converged",
    "final_error",
    "peak_error",
    "settling_time",
    "floor",
    "input_floor",
    "saturated_fraction",
    "sim_time",
    "n_steps",
    "nfev",
    "njev",
    "accuracy",
    "wall_time",
    "message",
    "traceback",
    "worker",
    "trajectory",
)


@functools.lru_cache(maxsize=16)
def _design(agent_json: str, design_json: str, rho: float) -> Any:
    from .._agent import Agent
    from .._design import design

    agent = json.loads(agent_json)
    options: dict[str, Any] = {
        k: np.asarray(v) if k in ("P", "K", "Gamma_x", "P_d", "F") else v
        for k, v in json.loads(design_json).items()
    }
    return design(Agent(agent["A"], agent["B"], agent["C"]), rho=rho, **options)


def run_task(task: RunTask) -> dict[str, Any]:
    """Run one task and return its record (see :data:`RECORD_FIELDS`).

    Memory is checked before anything is allocated, against the smaller of what the
    machine has and the worker's memory limit: a run too large to fit is stored as
    ``error`` with the estimate, and costs no worker.
    """
    start = time.perf_counter()
    record: dict[str, Any] = {
        "key": task.key,
        "config_hash": task.config_hash,
        "family": task.family,
        "n_agents": task.n_agents,
        "ic_magnitude": task.ic_magnitude,
        "rho": task.rho,
        **task.deployment,
        "rep": task.rep,
        "worker": f"{socket.gethostname()}:{os.getpid()}",
    }
    try:
        with memory_cap(_worker_memory_limit()):
            _run_into(task, record)
    except Exception as exc:  # a problem of this run: record it, keep the campaign going
        record.update(
            status="error",
            converged=False,
            message=f"{type(exc).__name__}: {exc}",
            traceback=traceback.format_exc(),
        )
    record["wall_time"] = time.perf_counter() - start
    return {k: record.get(k) for k in RECORD_FIELDS}


def _worker_memory_limit() -> float | None:
    """The memory limit of the Dask worker running this task (None outside a worker)."""
    try:
        from distributed import get_worker

        limit = get_worker().memory_manager.memory_limit
    except (ImportError, ValueError, AttributeError):
        return None
    return float(limit) if limit else None


def _deployment_options(axes: dict[str, float], sampling: Any, delay: Any, switching: Any) -> dict:
    """``simulate``'s ``sampling``, ``delay`` and ``switching`` for a run's deployment axes."""
    out: dict[str, Any] = {}
    if "sampling_period" in axes:
        out["sampling"] = sampling(period=axes["sampling_period"])
    if "input_delay" in axes or "communication_delay" in axes:
        out["delay"] = delay(input=axes.get("input_delay", 0.0),
                             communication=axes.get("communication_delay", 0.0))  # fmt: skip
    if "link_failure" in axes:
        out["switching"] = switching(link_failure=axes["link_failure"])
    return out


def _run_into(task: RunTask, record: dict[str, Any]) -> None:
    """Build, simulate and measure one run; fill ``record``. Raises on any problem."""
    from .._simulate import Delay, Sampling, Switching, simulate
    from ._families import FAMILIES

    sim_opts = dict(task.simulation)
    tol = float(sim_opts.pop("tol"))
    d = _design(
        json.dumps(task.agent, sort_keys=True),
        json.dumps(task.design, sort_keys=True),
        task.rho,
    )
    net_seed, ic_seed = task.seeds()
    net = FAMILIES[task.family].build(task.n_agents, net_seed, task.family_params)
    M = task.ic_magnitude
    sim = simulate(
        d,
        net,
        until=tol,
        seed=ic_seed,
        ic_size=(M / 10.0, M),
        progress=False,
        **_deployment_options(task.deployment, Sampling, Delay, Switching),
        **sim_opts,
    )
    rel = sim.sync_error(relative=True)
    record.update(
        n_edges=net.n_edges,
        status=sim.status,
        converged=sim.status == "synchronized",
        final_error=float(rel[-1]),
        peak_error=float(rel.max()),
        settling_time=sim.settling_time(tol),
        floor=net.settling_floor(tol),
        input_floor=sim.input_floor(tol),
        saturated_fraction=sim.saturated_fraction(),
        sim_time=float(sim.t[-1]),
        n_steps=sim.stats["n_steps"],
        nfev=sim.stats["nfev"],
        njev=sim.stats["njev"],
        accuracy=sim.accuracy,
        message=sim.message,
        traceback=None,
    )
    if task.trajectory_dir is not None:
        path = Path(task.trajectory_dir) / (
            task.key.replace("/", "__") + f"__{task.config_hash}.h5"
        )
        sim.save(path)  # atomic: a temporary file renamed into place
        record["trajectory"] = str(path)
