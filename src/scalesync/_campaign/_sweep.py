"""``sweep``: run a campaign on Dask, store every result, lose nothing.

Dask distributed does the scheduling: a ``LocalCluster`` with one single-threaded worker
process per core by default, or an existing cluster given by its scheduler address. The
driver alone writes the store, one transaction per result, as results arrive.

What happens when things break:

* a worker dies (killed, out of memory): Dask reschedules its runs on the other workers;
* a run that kills every worker it lands on: after ``max_worker_deaths`` deaths Dask gives
  up on it (``KilledWorker``) and the run is stored as ``failed`` (quarantined); the rest
  of the campaign finishes;
* a run that hangs in the solver or diverges: its own ``max_steps``/``max_wall_time``
  budget or the divergence check ends it, and it is stored with that status;
* the driver dies: rerunning the same command skips every stored run (same key and
  config hash) and runs the rest; seeds derive from the campaign seed and the run key, so
  the runs are the same whichever pass does them.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .._errors import ScalesyncError
from .._files import check_writable_folder, versions
from .._progress import progress_bar
from .._validation import as_count
from ._run import RECORD_FIELDS, run_task
from ._spec import CampaignSpec, RunTask, load_campaign
from ._store import Store

__all__ = ["Campaign", "sweep"]

#: Seconds to wait for an existing Dask scheduler before giving up.
SCHEDULER_TIMEOUT = 10.0


@dataclass(frozen=True)
class Campaign:
    """A campaign's results, read from its store.

    Attributes
    ----------
    folder : Path
        Where the store (``campaign.sqlite``) and any trajectories live.
    spec : CampaignSpec
        The campaign as parsed.
    n_runs : int
        Number of runs the campaign defines.
    counts : dict
        Stored runs by status.
    """

    folder: Path
    spec: CampaignSpec
    n_runs: int
    counts: dict[str, int]

    @property
    def complete(self) -> bool:
        """True when every run of the campaign is stored."""
        return sum(self.counts.values()) >= self.n_runs

    def records(self) -> list[dict[str, Any]]:
        """Every stored record of this campaign (current config hashes only)."""
        wanted = {(t.key, t.config_hash) for t in self.spec.tasks()}
        with Store(self.folder, create=False) as store:
            return store.records(keys=wanted)

    def table(self) -> Any:
        """The records as a pandas DataFrame (needs pandas: ``pip install 'scalesync[sweep]'``)."""
        import pandas as pd

        return pd.DataFrame.from_records(self.records())

    def to_parquet(self, path: str | Path | None = None) -> Path:
        """Export the table to Parquet (default ``<folder>/runs.parquet``), atomically."""
        from .._files import atomic_path

        target = Path(path) if path is not None else self.folder / "runs.parquet"
        with atomic_path(target, suffix=".parquet") as tmp:
            self.table().to_parquet(tmp, index=False)
        return target

    def summary(self) -> str:
        """Runs stored, by status."""
        parts = ", ".join(f"{k} {v}" for k, v in sorted(self.counts.items()))
        stored = sum(self.counts.values())
        return f"campaign {self.spec.name!r}: {stored}/{self.n_runs} runs stored ({parts})"


def _counts(records: list[dict[str, Any]]) -> dict[str, int]:
    out: dict[str, int] = {}
    for r in records:
        out[r["status"]] = out.get(r["status"], 0) + 1
    return out


@contextlib.contextmanager
def _client(scheduler: str | None, n_workers: int | None, max_worker_deaths: int) -> Iterator[Any]:
    import dask
    from distributed import Client, LocalCluster

    # one run at a time on each worker: a run queued on a worker also counts a death
    # against itself when that worker dies, so with Dask's default read-ahead (1.1 × the
    # threads, two runs on a one-thread worker) an innocent run queued behind one that
    # kills its workers could be quarantined with it
    settings = {
        "distributed.scheduler.allowed-failures": max_worker_deaths - 1,
        "distributed.scheduler.worker-saturation": 1.0,
    }
    with dask.config.set(settings):
        if scheduler is not None:
            try:
                client = Client(scheduler, timeout=SCHEDULER_TIMEOUT)
            except (OSError, TimeoutError) as exc:
                raise ScalesyncError(
                    f"cannot reach the Dask scheduler at {scheduler} within "
                    f"{SCHEDULER_TIMEOUT:g} s ({type(exc).__name__}): check the address and "
                    "that the scheduler runs, or leave --scheduler out for a local cluster; "
                    "every run stored so far is kept"
                ) from exc
            with client:
                yield client
            return
        workers = n_workers or os.cpu_count() or 1
        with (
            LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                # a free port: with None the scheduler's HTTP routes still take 8787, and a
                # second campaign on the machine would warn that it is in use
                dashboard_address=":0",
                silence_logs=40,
            ) as cluster,
            Client(cluster) as client,
        ):
            yield client


def sweep(
    campaign: str | Path | CampaignSpec,
    *,
    out: str | Path,
    scheduler: str | None = None,
    n_workers: int | None = None,
    max_worker_deaths: int = 3,
    progress: bool = True,
    runner: Callable[[RunTask], dict[str, Any]] = run_task,
) -> Campaign:
    """Run every run of ``campaign`` not yet stored in ``out``; return the results.

    Parameters
    ----------
    campaign : path, built-in name or CampaignSpec
        A campaign file (see :mod:`scalesync._campaign._spec`), or ``"example1"`` /
        ``"example2"``.
    out : path
        The results folder (created); its store makes reruns resume.
    scheduler : str, optional
        Address of an existing Dask scheduler (``"tcp://host:8786"``); default: a
        ``LocalCluster`` on this machine.
    n_workers : int, optional
        Workers of the local cluster (default: one per core, one thread each).
    max_worker_deaths : int, default 3
        A run whose workers die this many times is stored as ``failed`` (quarantined).
    progress : bool
        Show runs done, failed and remaining.
    runner : callable
        The function that executes one :class:`RunTask` (default: the real run; tests
        pass an instrumented one).

    Returns
    -------
    Campaign
    """
    spec = campaign if isinstance(campaign, CampaignSpec) else load_campaign(campaign)
    if n_workers is not None:
        n_workers = as_count(n_workers, "n_workers")
        most = 4 * (os.cpu_count() or 1)
        if n_workers > most:
            raise ValueError(
                f"`n_workers={n_workers}` processes on a machine with {os.cpu_count()} cores: "
                f"pass at most {most} (one per core is the default), or use --scheduler"
            )
    if n_workers is not None and scheduler is not None:
        raise ValueError(
            "`n_workers` sizes the local cluster; with `scheduler` the cluster has its own "
            "workers: pass one or the other"
        )
    max_worker_deaths = as_count(max_worker_deaths, "max_worker_deaths")
    folder = check_writable_folder(out, what="`out`")
    traj_dir = folder / "trajectories"
    tasks = spec.tasks(trajectory_dir=str(traj_dir))
    dask_versions = _dask_versions()  # before the store: no store without Dask
    with Store(folder) as store:
        store.claim(spec.name)
        if spec.trajectories:
            traj_dir.mkdir(parents=True, exist_ok=True)
        store.set_meta(
            {
                "name": spec.name,
                "campaign_file": spec.source_text,
                "campaign_path": spec.source_path,
                "versions": versions() | dask_versions,
                "n_runs": len(tasks),
            }
        )
        done = store.done()
        todo = [t for t in tasks if (t.key, t.config_hash) not in done]
        if todo:
            _execute(
                todo,
                store,
                scheduler,
                n_workers,
                max_worker_deaths,
                progress,
                runner,
                already=len(tasks) - len(todo),
                total=len(tasks),
            )
        records = store.records(keys={(t.key, t.config_hash) for t in tasks})
    return Campaign(folder=folder, spec=spec, n_runs=len(tasks), counts=_counts(records))


def _dask_versions() -> dict[str, str]:
    import dask
    import distributed

    return {"dask": dask.__version__, "distributed": distributed.__version__}


def _execute(
    todo: list[RunTask],
    store: Store,
    scheduler: str | None,
    n_workers: int | None,
    max_worker_deaths: int,
    progress: bool,
    runner: Callable[[RunTask], dict[str, Any]],
    *,
    already: int,
    total: int,
) -> None:
    from distributed import as_completed
    from distributed.client import FutureCancelledError
    from distributed.scheduler import KilledWorker

    failed = 0
    with _client(scheduler, n_workers, max_worker_deaths) as client:
        futures = {
            client.submit(runner, task, key=f"run-{task.config_hash}-{task.key}", pure=False): task
            for task in todo
        }
        bar = progress_bar(
            total=total, initial=already, desc="sweep", unit="run", enabled=progress
        )
        try:
            for future in as_completed(futures):
                task = futures[future]
                try:
                    record = future.result()
                except KilledWorker as exc:
                    record = _quarantined(
                        task, f"quarantined: its worker died {max_worker_deaths} times ({exc})"
                    )
                except FutureCancelledError as exc:  # pragma: no cover - cluster shut down
                    record = _quarantined(task, f"cancelled: {exc}")
                store.put(record)
                failed += record["status"] in ("failed", "error", "diverged")
                bar.update(1)
                bar.set_postfix_str(
                    f"done {bar.n}, failed {failed}, remaining {total - bar.n}", refresh=False
                )
        finally:
            bar.close()


def _quarantined(task: RunTask, message: str) -> dict[str, Any]:
    record: dict[str, Any] = dict.fromkeys(RECORD_FIELDS)
    record.update(
        key=task.key,
        config_hash=task.config_hash,
        family=task.family,
        n_agents=task.n_agents,
        ic_magnitude=task.ic_magnitude,
        rho=task.rho,
        **task.deployment,
        rep=task.rep,
        status="failed",
        converged=False,
        settling_time=math.inf,
        message=message,
    )
    return record


def open_campaign(folder: str | Path) -> Campaign:
    """The campaign stored in ``folder`` (its campaign file is read back from the store)."""
    from ._spec import parse_campaign

    with Store(folder, create=False) as store:
        meta = store.meta()
        if "campaign_file" not in meta:
            raise FileNotFoundError(f"{folder} holds no campaign store ({Store.FILENAME})")
        spec = parse_campaign(meta["campaign_file"], meta.get("campaign_path", "campaign.toml"))
        tasks = spec.tasks()
        records = store.records(keys={(t.key, t.config_hash) for t in tasks})
    return Campaign(folder=Path(folder), spec=spec, n_runs=len(tasks), counts=_counts(records))
