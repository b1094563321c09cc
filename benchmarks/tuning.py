"""Tuned designs against the paper's gains and the default design, on held-out networks.

For each case (the paper's Example 1 and Example 2, partial-state, and a neutrally stable
agent), three designs — the paper's gains (where the paper gives them), scalesync's default
design and the tuned design (``ss.tune(agent, seed=0, evaluations=80)``) — are run as
campaigns on networks the tuner never saw (Example 2 adds ``tuned-100``, tuned for
initial magnitude 100 alone, ``magnitudes=(100,)``, the magnitude of its target): three
families (random tree with extra edges, scale-free, forest with two roots), N = 3, 10,
100 (three seeds each) and N = 1000 (one seed each), initial entries of magnitudes 10 and
100, until the relative synchronization error is 1e-3. Every run also records the
network's floor ``ln(1e3) / min Re λ(L̄)`` and its input floor (``ss.input_floor``: what
no controller whose inputs saturate could beat from that run's initial errors).

Runs that exhaust their budget count at the time they reached: the paper's medians are then
lower bounds, and so are the speed-ups computed from them (marked ``≥``).

    python benchmarks/tuning.py [OUT [CASE ...] [--small]]   # --small: N <= 100 only

Resumable: the campaigns' stores keep what is done, and the tuned parameters are kept in
``OUT/tuned_<case>.json``.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

import scalesync as ss
from scalesync._tuning import _candidate
from scalesync.campaigns import campaign_for, sweep

CASES = ("example1", "example2", "neutral")
FAMILIES = {"random_tree": {}, "scale_free": {}, "forest": {"n_roots": 2}}
MAGNITUDES = (10.0, 100.0)
SEED = 777  # held-out: the tuner's training networks come from seed 0
EVALUATIONS = 80


def neutral_agent() -> ss.Agent:
    """An oscillator plus a defective, asymptotically stable pair; one input, one output."""
    A = np.array([[0, 1, 0, 0], [-1, 0, 0, 0], [0, 0, -1, 1], [0, 0, 0, -1.0]])
    B = np.array([[0.0], [1.0], [0.0], [1.0]])
    C = np.array([[1.0, 0.0, 1.0, 0.0]])
    return ss.Agent(A, B, C)


#: Further tuned designs, by case: label -> the magnitudes of their objective. Example 2's
#: target concerns size 100 alone, so the tuner is also asked for that alone.
EXTRA = {"example2": {"tuned-100": (100.0,)}}


def _tuned_file(out: Path, label: str, case: str) -> Path:
    """Where the parameters of a tuned design are kept (``tuned_example1.json``, ...)."""
    return out / f"{label.replace('-', '_')}_{case}.json"


def _tuned(agent: ss.Agent, base: ss.Design, cache: Path, magnitudes: tuple[float, ...]):
    """The tuned design, from ``cache`` when it exists (written on the first run)."""
    if cache.exists():
        return _candidate(base, json.loads(cache.read_text())["parameters"])
    tuned = ss.tune(agent, coupling="partial", seed=0, evaluations=EVALUATIONS,
                    magnitudes=magnitudes)  # fmt: skip
    t = tuned.tuning
    keep = {
        "parameters": t.parameters,
        "start": t.start,
        "baseline": t.baseline,
        "value": t.value,
        "evaluations": t.evaluations,
        "wall_time": t.wall_time,
        "training_networks": t.training_networks,
        "objective": t.objective,
    }
    cache.write_text(json.dumps(keep, indent=2))
    return tuned


def designs(case: str, out: Path) -> dict[str, ss.Design]:
    agent = ss.example(int(case[-1])).agent if case.startswith("example") else neutral_agent()
    found: dict[str, ss.Design] = {}
    if case.startswith("example"):
        found["paper"] = ss.example(int(case[-1])).design()
    base = ss.design(agent, coupling="partial")
    found["default"] = base
    for label, mags in {"tuned": MAGNITUDES, **EXTRA.get(case, {})}.items():
        found[label] = _tuned(agent, base, _tuned_file(out, label, case), mags)
    return found


PARTS = {"small": ((3, 10, 100), 3), "large": ((1000,), 1)}


def run_case(case: str, out: Path, parts: tuple[str, ...]) -> dict[str, list[dict]]:
    results = {}
    for label, d in designs(case, out).items():
        # Example 1's paper gains need ~4e4 time units from size 100: their runs stop at a
        # minute, and the lower bound they leave already shows the ratio
        budget = 60.0 if (case, label) == ("example1", "paper") else 600.0
        records = []
        for part in parts:
            sizes, seeds = PARTS[part]
            spec = campaign_for(
                d,
                name=f"{case}-{label}-{part}",
                seed=SEED,
                families=FAMILIES,
                sizes=sizes,
                seeds=seeds,
                ic_magnitudes=MAGNITUDES,
                simulation={
                    "t_final": 2e5,
                    "tol": 1e-3,
                    "max_wall_time": budget,
                    "max_steps": 10**7,
                },
            )
            campaign = sweep(spec, out=out / "stores" / f"{case}-{label}-{part}", progress=True)
            records += campaign.records()
        results[label] = records
    return results


def _time(r: dict) -> float:
    if r["converged"]:
        # records of version 0.1.0 could hold inf for a run stopped a hair above tol
        st = float(r["settling_time"])
        return st if math.isfinite(st) else float(r["sim_time"])
    return float(r["sim_time"]) if r["sim_time"] is not None else math.inf


def summarise(case: str, results: dict[str, list[dict]], out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lines = [
        f"### {case}",
        "",
        "| magnitude | design | runs | converged | median settling "
        "| worst | median floor | median / floor | median input floor "
        "| settling / own input floor: median (worst) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    fig, axes = plt.subplots(1, len(MAGNITUDES), figsize=(11, 4.2), sharey=True)
    for ax, M in zip(axes, MAGNITUDES, strict=True):
        medians = {}
        for label, recs in results.items():
            sel = [r for r in recs if float(r["ic_magnitude"]) == M]
            times = [_time(r) for r in sel]
            ok = sum(r["converged"] for r in sel)
            floors = [r["floor"] for r in sel if r["floor"]]
            med = float(np.median(times))
            medians[label] = (med, ok == len(sel))
            bound = "" if ok == len(sel) else "≥ "
            floor = float(np.median(floors))
            # the input floor holds for any controller: each run's own, and the ratio of
            # the run that is furthest above its own
            inputs = [
                (r["input_floor"], _time(r)) for r in sel if r.get("input_floor") is not None
            ]
            in_text = "– | –"  # records of an older version, without the field
            if len(inputs) == len(sel):
                ratios = [t / f for f, t in inputs if f > 0]  # 0: A invertible, no floor
                in_text = f"{np.median([f for f, _ in inputs]):.4g} | " + (
                    f"{bound}{np.median(ratios):.3g} ({bound}{max(ratios):.3g})" if ratios else "–"
                )
            lines.append(
                f"| {M:g} | {label} | {len(sel)} | {ok} | {bound}{med:.4g} "
                f"| {bound}{max(times):.4g} | {floor:.3g} | {bound}{med / floor:.3g} "
                f"| {in_text} |"
            )
            Ns = sorted({r["n_agents"] for r in sel})
            ys = [np.median([_time(r) for r in sel if r["n_agents"] == N]) for N in Ns]
            line = ax.plot(Ns, ys, "-", label=label)[0]
            for N, y in zip(Ns, ys, strict=True):
                done = all(r["converged"] for r in sel if r["n_agents"] == N)
                # a filled circle: every run settled; an open triangle: a lower bound
                ax.plot(
                    [N],
                    [y],
                    "o" if done else "^",
                    color=line.get_color(),
                    markerfacecolor=line.get_color() if done else "none",
                )
        sel = [r for r in results["tuned"] if float(r["ic_magnitude"]) == M and r["floor"]]
        Ns = sorted({r["n_agents"] for r in sel})
        ax.plot(
            Ns,
            [np.median([r["floor"] for r in sel if r["n_agents"] == N]) for N in Ns],
            "k--",
            label="network floor",
        )
        if all(r.get("input_floor") for r in sel):  # absent, or 0 (no floor): no line
            ax.plot(
                Ns,
                [np.median([r["input_floor"] for r in sel if r["n_agents"] == N]) for N in Ns],
                "k:",
                label="input floor",
            )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("N")
        ax.set_title(f"{case}, initial magnitude {M:g}")
        ax.grid(alpha=0.3, which="both")
        for label in ("tuned", *EXTRA.get(case, {})):
            (t, _) = medians[label]
            if "paper" in medians:
                p, p_ok = medians["paper"]
                lines.append(
                    f"| {M:g} | paper / {label} | | | {'' if p_ok else '≥ '}{p / t:.3g}× "
                    "| | | | | |"
                )
            lines.append(
                f"| {M:g} | default / {label} | | | {medians['default'][0] / t:.3g}× | | | | | |"
            )
    axes[0].set_ylabel("median settling time (rel. error 1e-3); △ = lower bound")
    axes[-1].legend(fontsize="small")
    fig.tight_layout()
    figs = out / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    fig.savefig(figs / f"{case}_settling_vs_n.png", dpi=100)
    plt.close(fig)
    tuned = []
    for label in ("tuned", *EXTRA.get(case, {})):
        info = json.loads(_tuned_file(out, label, case).read_text())
        params = ", ".join(f"{k} = {v:.4g}" for k, v in info["parameters"].items())
        tuned += [
            f"`{label}`: tuned with {info['evaluations']} evaluations in "
            f"{info['wall_time']:.0f} s (objective: {info['objective']}): {params}.",
            "",
        ]
    return [*lines, "", *tuned, f"![{case}](figures/{case}_settling_vs_n.png)", ""]


def _machine() -> str:
    import os
    import platform

    return (
        f"Measured with scalesync {ss.__version__} on {platform.machine()} "
        f"({os.cpu_count()} cores), Python {platform.python_version()}, "
        f"{time.strftime('%Y-%m-%d')}."
    )


def main() -> None:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("benchmarks/results/tuning")
    args = sys.argv[2:]
    parts = ("small",) if "--small" in args else ("small", "large")
    cases = [a for a in args if a != "--small"] or list(CASES)
    out.mkdir(parents=True, exist_ok=True)
    for case in cases:
        start = time.perf_counter()
        section = summarise(case, run_case(case, out, parts), out)
        if parts == ("small",):
            section.insert(2, "N = 3, 10 and 100 only (`--small`).\n")
        took = f" This run: {time.perf_counter() - start:.0f} s (campaigns resume from stores)."
        section.insert(2, _machine() + took + "\n")
        (out / f"summary_{case}.md").write_text("\n".join(section) + "\n")
    # the summary gathers every case measured so far, each with its own date and machine
    report = ["## Tuning on held-out networks", ""]
    for case in CASES:
        if (out / f"summary_{case}.md").exists():
            report.append((out / f"summary_{case}.md").read_text())
    (out / "summary.md").write_text("\n".join(report))
    print("\n".join(report))


if __name__ == "__main__":
    main()
