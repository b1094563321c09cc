"""The ``scalesync`` command line: ``example``, ``design`` and ``simulate``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from . import __version__

if TYPE_CHECKING:
    from ._simulate import Simulation

__all__ = ["main"]


def _write_outputs(sim: Simulation, out: Path, prefix: str = "") -> list[Path]:
    from .plotting import save_figures

    out.mkdir(parents=True, exist_ok=True)
    paths = [sim.save(out / f"{prefix}simulation.h5"), sim.to_csv(out / f"{prefix}simulation.csv")]
    paths += save_figures(sim, out, prefix=prefix)
    summary = out / f"{prefix}summary.txt"
    summary.write_text(sim.summary() + "\n\n" + sim.design.summary() + "\n")
    paths.append(summary)
    return paths


def _cmd_example(args: argparse.Namespace) -> int:
    from . import _network as networks
    from ._design import design
    from ._examples import example
    from ._simulate import simulate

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
    out = Path(args.out or f"output/example{args.number}_{args.agents}agents")
    paths = _write_outputs(sim, out)
    print(sim.summary())
    print(f"wrote {len(paths)} files to {out.resolve()}:")
    for p in paths:
        print(f"  {p.name}")
    return 0 if sim.success else 1


def _cmd_design(args: argparse.Namespace) -> int:
    from ._scenario import load_model

    d = load_model(args.model)
    print(d.agent.report.summary())
    print()
    print(d.summary())
    if args.controller:
        for root in (False, True):
            path = Path(args.controller)
            path = path.with_name(
                f"{path.stem}_{'root' if root else 'agent'}{path.suffix or '.json'}"
            )
            d.controller(root=root).save(path)
            print(f"wrote {'root' if root else 'non-root'} controller to {path}")
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    from ._scenario import load_scenario

    scenario = load_scenario(args.scenario)
    sim = scenario.run(progress=not args.quiet)
    out = Path(args.out)
    paths = _write_outputs(sim, out)
    print(sim.summary())
    print(f"wrote {len(paths)} files to {out.resolve()}")
    return 0 if sim.success else 1


def _cmd_sweep(args: argparse.Namespace) -> int:
    from ._campaign import sweep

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
    return 0 if campaign.complete else 1


def _cmd_report(args: argparse.Namespace) -> int:
    from ._campaign import open_campaign, report

    campaign = open_campaign(args.results)
    path = report(campaign, out=args.out)
    print(campaign.summary())
    print(f"report written to {path.resolve()} (figures beside it)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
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
    ex.set_defaults(func=_cmd_example)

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
    de.set_defaults(func=_cmd_design)

    si = sub.add_parser(
        "simulate",
        help="run a scenario file and write results",
        description="Read SCENARIO.toml ([agent], [design], [network], [simulation]) and "
        "write simulation.h5, simulation.csv, figures and summary.txt into --out.",
    )
    si.add_argument("scenario", help="scenario file (TOML)")
    si.add_argument("--out", required=True, help="output folder")
    si.add_argument("--quiet", action="store_true", help="no progress bar")
    si.set_defaults(func=_cmd_simulate)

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
        "--workers", type=int, help="workers of the local cluster (default: one per core)"
    )
    sw.add_argument(
        "--max-worker-deaths",
        type=int,
        default=3,
        help="a run whose worker dies this many times is stored as failed (default 3)",
    )
    sw.add_argument("--parquet", action="store_true", help="also export the table to runs.parquet")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.set_defaults(func=_cmd_sweep)

    rp = sub.add_parser(
        "report",
        help="figures and an HTML summary of a campaign's results",
        description="Write settling time vs N, success rate and settling-time distribution "
        "figures (PNG) and report.html (figures embedded) for the campaign stored in RESULTS.",
    )
    rp.add_argument("results", help="results folder of a campaign")
    rp.add_argument("--out", help="output folder (default RESULTS/report)")
    rp.set_defaults(func=_cmd_report)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``scalesync`` command."""
    from ._errors import ScalesyncError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except (ScalesyncError, ValueError, FileNotFoundError) as exc:
        print(f"scalesync: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
