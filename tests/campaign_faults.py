"""Instrumented campaign runners for the fault-injection tests (imported by Dask workers).

Each wraps the real ``run_task``. The folder for marker files comes from the environment
(``SCALESYNC_FAULT_DIR``), which worker processes inherit from the test process.
"""

import os
import signal
from pathlib import Path

from scalesync._campaign._run import run_task

VICTIM = "random_tree/N=3/ic=10/rho=1/rep=0"


def _marker(name: str) -> Path:
    return Path(os.environ["SCALESYNC_FAULT_DIR"]) / name


def kill_worker_once(task):
    """Kill this worker (by its own PID) the first time the victim run starts."""
    marker = _marker("killed-once")
    if task.key == VICTIM and not marker.exists():
        marker.write_text(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    return run_task(task)


def kill_worker_always(task):
    """The victim run kills every worker it lands on."""
    if task.key == VICTIM:
        with open(_marker("deaths"), "a") as fh:
            fh.write(f"{os.getpid()}\n")
        os.kill(os.getpid(), signal.SIGKILL)
    return run_task(task)
