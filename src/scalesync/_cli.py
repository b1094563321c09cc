"""The ``scalesync`` command line: ``example``, ``design`` and ``simulate``."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from . import __version__

if TYPE_CHECKING:
    from ._simulate import Simulation

__all__ = ["main"]


def _positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer; got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer; got {text!r}")
    return value


#: The files `example` and `simulate` write.
_OUTPUTS = (
    "simulation.h5",
    "simulation.csv",
    "states.png",
    "sync_error.png",
    "inputs.png",
    "summary.txt",
)


def _prepare_out(out: str) -> Path:
    """Before any work: ``out`` can take the files and the figures can be drawn."""
    from ._files import check_writable_folder
    from .plotting import _pyplot

    folder = check_writable_folder(out, files=_OUTPUTS)
    _pyplot()  # raises the extra to install when Matplotlib is missing
    return folder


#: Above this size the CSV's size is announced before it is written.
_CSV_NOTICE_BYTES = 32 * 2**20


def _write_outputs(
    sim: Simulation, out: Path, args: argparse.Namespace, prefix: str = ""
) -> list[Path]:
    """Write the run's files; if that fails, keep the run in a safe place and say where."""
    from ._errors import ScalesyncError
    from ._files import atomic_path
    from ._memory import format_bytes
    from ._simulate._files import csv_plan
    from .plotting import save_figures

    try:
        paths = [sim.save(out / f"{prefix}simulation.h5")]
        if not args.no_csv:
            _, _, size = csv_plan(sim, every=args.csv_every)
            if size > _CSV_NOTICE_BYTES:
                print(
                    f"writing {prefix}simulation.csv: about {format_bytes(size)} (--csv-every K "
                    "keeps every K-th record, --no-csv writes none)",
                    file=sys.stderr,
                )
            paths.append(
                sim.to_csv(
                    out / f"{prefix}simulation.csv", every=args.csv_every, progress=not args.quiet
                )
            )
        paths += save_figures(sim, out, prefix=prefix)
        summary = out / f"{prefix}summary.txt"
        with atomic_path(summary, suffix=".txt") as tmp:
            tmp.write_text(sim.summary() + "\n\n" + sim.design.summary() + "\n")
        paths.append(summary)
    except Exception as exc:  # whatever failed, the run itself is not lost
        raise ScalesyncError(f"could not write the results ({exc}); {_keep(sim)}") from exc
    return paths


def _keep(sim: Simulation) -> str:
    """Save ``sim`` in the temporary folder; say where (or why not)."""
    import tempfile

    from ._errors import ScalesyncError

    try:
        fd, name = tempfile.mkstemp(prefix="scalesync-", suffix=".h5")
        os.close(fd)
        sim.save(name)
    except (OSError, ScalesyncError) as again:  # pragma: no cover - no temporary folder
        return f"and it could not be kept in the temporary folder either ({again})"
    return f"the run is kept in {name}"


def _cmd_example(args: argparse.Namespace) -> int:
    from . import _network as networks
    from ._design import design
    from ._examples import example
    from ._simulate import simulate

    out = _prepare_out(
        args.out if args.out is not None else f"output/example{args.number}_{args.agents}agents"
    )
    ex = example(args.number)
    net = networks.paper_network(1 if args.agents == 3 else 2)
    d = ex.design() if args.gains == "paper" else design(ex.agent)
    sim = simulate(
        d,
        net,
        t_final=args.t_final,
        until=args.until,
        seed=args.seed,
        ic_size=tuple(args.ic_size),
        progress=not args.quiet,
    )
    paths = _write_outputs(sim, out, args)
    print(sim.summary())
    print(f"wrote {len(paths)} files to {out.resolve()}:")
    for p in paths:
        print(f"  {p.name}")
    return 0 if sim.success else 1


def _cmd_design(args: argparse.Namespace) -> int:
    from ._scenario import load_model

    if args.controller is not None and not args.controller.strip():
        raise ValueError("--controller is empty: pass a file name, e.g. ctrl.json")
    d = load_model(args.model)
    written = []
    if args.controller:  # written before anything is printed: a closed pipe loses nothing
        for root in (False, True):
            path = Path(args.controller)
            path = path.with_name(
                f"{path.stem}_{'root' if root else 'agent'}{path.suffix or '.json'}"
            )
            d.controller(root=root).save(path)
            written.append(f"wrote {'root' if root else 'non-root'} controller to {path}")
    print(d.agent.report.summary())
    print()
    print(d.summary())
    for line in written:
        print(line)
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    from ._scenario import load_scenario

    scenario = load_scenario(args.scenario)
    out = _prepare_out(args.out)
    sim = scenario.run(progress=not args.quiet)
    paths = _write_outputs(sim, out, args)
    print(sim.summary())
    print(f"wrote {len(paths)} files to {out.resolve()}")
    return 0 if sim.success else 1


def _cmd_sweep(args: argparse.Namespace) -> int:
    from ._campaign import sweep
    from ._campaign._run import BROKEN

    if args.parquet:
        try:
            import pyarrow  # noqa: F401
        except ImportError as exc:
            raise ImportError("--parquet needs pyarrow: pip install 'scalesync[sweep]'") from exc
    from ._files import check_writable_folder

    check_writable_folder(args.out, files=("runs.parquet",) if args.parquet else ())
    campaign = sweep(
        args.campaign,
        out=args.out,
        scheduler=args.scheduler,
        n_workers=args.workers,
        max_worker_deaths=args.max_worker_deaths,
        progress=not args.quiet,
    )
    print(campaign.summary())
    print(f"results stored in {Path(args.out).resolve() / 'campaign.sqlite'}")
    if args.parquet:
        print(f"table exported to {campaign.to_parquet()}")
    broken = sum(campaign.counts.get(s, 0) for s in BROKEN)
    if broken:
        first = next(r for r in campaign.records() if r["status"] in BROKEN)
        print(
            f"scalesync: {broken} of {campaign.n_runs} runs ended in error or were "
            f"quarantined; first: {first['key']}: {first['message']}",
            file=sys.stderr,
        )
    return 0 if campaign.complete and not broken else 1


def _cmd_report(args: argparse.Namespace) -> int:
    from ._campaign import open_campaign, report

    campaign = open_campaign(args.results)
    path = report(campaign, out=args.out)
    print(campaign.summary())
    print(f"report written to {path.resolve()} (figures beside it)")
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse, with a usage error as one line (and exit code 2)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"scalesync: error: {message} (see `{self.prog} --help`)\n")


def _one_line(exc: BaseException) -> str:
    """An error message on one line (some list several reasons, one a line)."""
    return "; ".join(line.strip(" ;") for line in str(exc).splitlines() if line.strip())


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="scalesync",
        description=(
            "Scale-free synchronization protocols for networks of linear agents with input "
            "saturation: classify agents, design protocols, simulate networks."
        ),
    )
    parser.add_argument("--version", action="version", version=f"scalesync {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    ex = sub.add_parser(
        "example",
        help="simulate one of the paper's examples and write figures and data",
        description="Simulate the paper's Example 1 (double integrator) or 2 (mixed) on its "
        "3- or 10-agent network; writes simulation.h5, simulation.csv, three PNG figures and "
        "summary.txt.",
    )
    ex.add_argument("number", type=int, choices=(1, 2), help="the paper's example number")
    ex.add_argument(
        "--agents",
        type=int,
        choices=(3, 10),
        default=3,
        help="3 (paper network 1) or 10 agents (paper network 2); default 3",
    )
    ex.add_argument(
        "--gains",
        choices=("paper", "designed"),
        default="paper",
        help="the paper's F and K (default) or scalesync's own design",
    )
    ex.add_argument("--t-final", type=float, default=5000.0, help="horizon cap (default 5000)")
    ex.add_argument(
        "--until", type=float, default=1e-3, help="stop at this relative sync error (default 1e-3)"
    )
    ex.add_argument(
        "--seed", type=int, default=0, help="seed of the initial conditions (default 0)"
    )
    ex.add_argument(
        "--ic-size",
        type=float,
        nargs=2,
        default=(1.0, 10.0),
        metavar=("LO", "HI"),
        help="initial entries are ±U(LO, HI) (default 1 10)",
    )
    ex.add_argument("--out", help="output folder (default output/example<N>_<agents>agents)")
    ex.add_argument("--quiet", action="store_true", help="no progress bar")
    _csv_options(ex)
    ex.set_defaults(func=_cmd_example, kept="nothing was written (the run had not finished)")

    de = sub.add_parser(
        "design",
        help="classify an agent and design its protocol from a model file",
        description="Read MODEL.toml ([agent] with `example` or matrices A, B, C; optional "
        "[design] with coupling, rho, gains), print the classification and the design.",
    )
    de.add_argument("model", help="model file (TOML)")
    de.add_argument(
        "--controller",
        metavar="FILE.json",
        help="also export the per-agent controllers (FILE_agent.json, FILE_root.json)",
    )
    de.set_defaults(func=_cmd_design, kept="nothing was written")

    si = sub.add_parser(
        "simulate",
        help="run a scenario file and write results",
        description="Read SCENARIO.toml ([agent], [design], [network], [simulation]) and "
        "write simulation.h5, simulation.csv, figures and summary.txt into --out.",
    )
    si.add_argument("scenario", help="scenario file (TOML)")
    si.add_argument("--out", required=True, help="output folder")
    si.add_argument("--quiet", action="store_true", help="no progress bar")
    _csv_options(si)
    si.set_defaults(func=_cmd_simulate, kept="nothing was written (the run had not finished)")

    sw = sub.add_parser(
        "sweep",
        help="run a scale-free verification campaign on Dask",
        description="Run every run of CAMPAIGN (a campaign file, or the built-in 'example1' or "
        "'example2') that is not yet stored in --out. Default: a Dask LocalCluster with one "
        "worker per core; --scheduler uses an existing cluster. Rerunning resumes.",
    )
    sw.add_argument("campaign", help="campaign file (TOML) or a built-in name: example1, example2")
    sw.add_argument("--out", required=True, help="results folder (its store makes reruns resume)")
    sw.add_argument("--scheduler", help="address of an existing Dask scheduler, tcp://host:8786")
    sw.add_argument(
        "--workers",
        type=_positive_int,
        help="workers of the local cluster (default: one per core)",
    )
    sw.add_argument(
        "--max-worker-deaths",
        type=_positive_int,
        default=3,
        help="a run whose worker dies this many times is stored as failed (default 3)",
    )
    sw.add_argument("--parquet", action="store_true", help="also export the table to runs.parquet")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.set_defaults(
        func=_cmd_sweep,
        kept="every finished run is in the store; rerun the same command to resume",
    )

    rp = sub.add_parser(
        "report",
        help="figures and an HTML summary of a campaign's results",
        description="Write settling time vs N, success rate and settling-time distribution "
        "figures (PNG) and report.html (figures embedded) for the campaign stored in RESULTS.",
    )
    rp.add_argument("results", help="results folder of a campaign")
    rp.add_argument("--out", help="output folder (default RESULTS/report)")
    rp.set_defaults(func=_cmd_report, kept="the report was not written")
    return parser


def _csv_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--csv-every",
        type=_positive_int,
        default=1,
        metavar="K",
        help="write every K-th record to simulation.csv (default 1: all)",
    )
    parser.add_argument(
        "--no-csv", action="store_true", help="write no CSV (the HDF5 file has everything)"
    )


#: Exit codes: 0 success, 1 a run that did not succeed, 2 bad input or a failed write,
#: 70 an internal error, 130 interrupted (Ctrl-C), 141 output closed (a broken pipe).
EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_BROKEN_PIPE = 70, 130, 141


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``scalesync`` command.

    Every failure is one line on standard error and a conventional exit code (see
    ``EXIT_*``); set ``SCALESYNC_DEBUG=1`` to see the traceback of an internal error.
    """
    from ._errors import ScalesyncError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code = int(args.func(args))
        sys.stdout.flush()  # a closed pipe shows here, where it is handled, not at exit
        return code
    except KeyboardInterrupt:
        print(f"scalesync: interrupted; {args.kept}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # the reader went away (e.g. `| head`): stop writing, quietly
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError):  # standard output is not a file (captured)
            pass
        return EXIT_BROKEN_PIPE
    except (ScalesyncError, ValueError, TypeError, OSError, ImportError) as exc:
        print(f"scalesync: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:
        if os.environ.get("SCALESYNC_DEBUG"):
            raise
        print(
            f"scalesync: internal error: {type(exc).__name__}: {_one_line(exc)} (set "
            "SCALESYNC_DEBUG=1 "
            "for the traceback, and please report it)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
