"""Sampled-data controllers: what they cost, and the margins the paper's protocols tolerate.

Usage::

    python benchmarks/deployment.py OUT [cost] [margins1] [margins2] [delaycost]
                                        [delays1] [delays2] [sampleddelays1] [linear]
                                        [lineardelay] [large[=KEY,...]] [figures]

``cost``: N = 10⁵ agents (Example 1, partial-state, scale-free network, seed 0, initial
entries of size 1-10), t in [0, 30]: the continuous loop with the default method and
tolerance, then the sampled loop (``Sampling(period=h)``, method ZOH) with ``h`` at half,
one and two times the continuous run's mean step on a common clock, and at the mean step
with random offsets, and random offsets with a jitter of 0.2 h, all timed in one session
with their kernels compiled beforehand, without error estimates.

``margins1``, ``margins2``: :func:`scalesync.margin` of the sampling period for Example
1 (or 2), partial-state, default design, on random trees (one extra edge per agent),
scale-free networks (hubs send) and directed paths, N = 3, 10, 100 and 1000 (Example 2:
3, 10, 30 and 100, see ``SIZES_2``), three seeds each, bisection to 2 %: the table, the
time it took, and ``margins{k}.png`` (margin against N per family).

``delaycost``: the same loop at N = 10⁴ and 10⁵ with input and communication delays
``τ = 0.05`` and ``0.005`` (method DDE) at rtol 1e-6, and compiled RK45 at that rtol,
against the continuous run (default method and rtol) in the same session, each DDE run
against a continuous run timed just before it; at N = 10⁴ also with each link's and
each agent's input delay drawn from [0.004, 0.006].

``delays1``, ``delays2``: the input-delay and communication-delay margins of Example 1
(or 2), the same families as the sampling margins at N = 3, 10 and 100 (Example 2: and
30), three seeds, bisection to 2 %, the runs at rtol 1e-6 (a margin needs the verdict,
not 1e-10).

``sampleddelays1``: the same delay margins of Example 1's sampled controllers (period
0.1, method ZOHD, exact) at N = 3, 10 and 100.

``linear``: :func:`scalesync.linear_sampling_margin` of Examples 1 and 2 for one agent of
each in-degree 1-7 (and a root alone), and on each family's network of seed 0 at N = 10,
100 and 1000; and Example 2 sampled at h = 0.08, past its margin and below its linear one,
from small and from large initial states.

``lineardelay``: :func:`scalesync.linear_delay_margin` (input and communication delays,
with the crossing frequency) of the same cases.

``large``: the rows at N = 1000 that the cases above leave out: Example 2's sampling and
delay margins, and Example 1's delay margins (``LARGE``). Each family is searched alone
(``families=[family]``), from its stored row at N = 100: its margin and the value that
failed there are the bracket tried first (``start=(lo, hi)``; the rows found before
2026-12-25 started from the margin alone), two families at a time in separate processes;
each row is stored when it is found, and each run's verdict as it finishes
(``OUT/runs/``, so that a search stopped part-way resumes). ``large=KEY,...``
searches only the rows whose key (``example/parameter/family``) starts with one of them.

``figures``: ``margins1.png``, ``margins2.png`` and ``delays.png``, the margins against N
per family from the stored results (every case that stores margins draws them too).

Writes ``OUT/results.json`` (merged with what is there) and ``OUT/summary.md``.
"""

from __future__ import annotations

import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
from scipy import sparse

FAMILIES = ("random_tree", "scale_free", "path")
SIZES = (3, 10, 100, 1000)
#: Example 2's sampling margin is near 0.06 while its loops settle in hundreds of time
#: units: 10⁵-10⁶ samples a run, so its margins stop at 100 agents (the ``large`` case
#: adds N = 1000).
SIZES_2 = (3, 10, 30, 100)
#: The sizes of the sampled controllers' delay margins, and their period (a fifth of
#: Example 1's sampling margin on scale-free networks).
SAMPLED_DELAY_SIZES = (3, 10, 100)
SAMPLED_DELAY_PERIOD = 0.1
#: The sizes of Example 1's delay margins; N = 1000 comes from the ``large`` case, a
#: family at a time (a 1000-agent path settles in about 5200 time units).
DELAY_SIZES_1 = (3, 10, 100)
#: The ``large`` case's rows at N = 1000: (example, parameter, family, stored case of its
#: N = 100 row). Paths come last: Example 1's continuous loop on a 1000-agent path takes
#: 5197 time units to reach 1e-3 (seed 0), and each failing run ten times that.
LARGE = (
    (1, "input_delay", "random_tree", "delays1"),
    (1, "input_delay", "scale_free", "delays1"),
    (2, "sampling_period", "random_tree", "margins2"),
    (2, "sampling_period", "scale_free", "margins2"),
    (2, "communication_delay", "random_tree", "delays2"),
    (2, "communication_delay", "scale_free", "delays2"),
    (2, "sampling_period", "path", "margins2"),
    (2, "input_delay", "random_tree", "delays2"),
    (2, "input_delay", "scale_free", "delays2"),
    (1, "communication_delay", "random_tree", "delays1"),
    (1, "communication_delay", "scale_free", "delays1"),
    (1, "input_delay", "path", "delays1"),
    (1, "communication_delay", "path", "delays1"),
    (2, "communication_delay", "path", "delays2"),
    (2, "input_delay", "path", "delays2"),
)
#: The delay cost case's networks, and its delays (input and communication alike): 0.05,
#: which caps the steps, and 0.005, which the steps reach past.
DELAY_AGENTS = (10_000, 100_000)
DELAY_TAUS = (0.05, 0.005)
#: At N = 10⁴ also each link and each agent's input its own delay, drawn from this range.
DIFFERING = (0.004, 0.006)


def _baseline(extra: dict, n_agents: int = 100_000) -> tuple:
    """Example 1 on a scale-free network of ``n_agents``, t in [0, 30]: the kernels of the
    continuous run and of ``extra`` (``sampling=`` or ``delay=``) compiled first, then the
    continuous run timed. Returns the design, network, keywords, the run and its time."""
    import scalesync as ss

    d = ss.design(ss.example(1).agent)
    net = ss.networks.scale_free(n_agents, seed=0)
    T = 30.0
    kw = dict(t_final=T, seed=0, progress=False, error_estimate=False, t_eval=[0.0, T])
    small = ss.networks.scale_free(50, seed=0)  # compile outside the timings
    ss.simulate(d, small, **(kw | {"t_final": 1.0, "t_eval": [0.0, 1.0]}))
    ss.simulate(d, small, **(kw | {"t_final": 1.0, "t_eval": [0.0, 1.0]}), **extra)
    began = time.perf_counter()
    cont = ss.simulate(d, net, **kw)
    return d, net, kw, cont, time.perf_counter() - began


def cost() -> dict:
    import scalesync as ss

    d, net, kw, cont, wall = _baseline({"sampling": ss.Sampling(period=0.1)})
    T = kw["t_final"]
    mean_step = T / cont.stats["n_steps"]
    out = {"continuous": {"method": cont.settings["method"], "wall": wall,
                          "steps": cont.stats["n_steps"], "mean_step": mean_step}}  # fmt: skip
    scale = float(np.linalg.norm(cont.x[0] - cont.xr[0], axis=1).max())
    cases = [(f, "common", {}) for f in (0.5, 1.0, 2.0)] + [
        (1.0, "random", {"offsets": "random"}),
        (1.0, "random+jitter", {"offsets": "random", "jitter": 0.2 * mean_step}),
    ]
    for factor, clock, extra in cases:
        h = factor * mean_step
        began = time.perf_counter()
        sim = ss.simulate(d, net, **kw, sampling=ss.Sampling(period=h, **extra))
        wall_s = time.perf_counter() - began
        dev = float(np.abs(sim.x[-1] - cont.x[-1]).max() / scale)
        key = f"sampled_{factor:g}" + ("" if clock == "common" else f"_{clock}")
        out[key] = {"period": h, "wall": wall_s, "steps": sim.stats["n_steps"], "clock": clock,
                    "ratio": wall_s / wall, "deviation": dev}  # fmt: skip
        print(f"period {h:.4g} ({clock}): {wall_s:.1f} s against {wall:.1f} s "
              f"({wall_s / wall:.2f}×)")  # fmt: skip
    return out


def delay_cost() -> dict:
    import scalesync as ss

    out = {}
    for n_agents in DELAY_AGENTS:
        d, net, kw, cont, wall = _baseline({"delay": ss.Delay(input=0.05)}, n_agents)
        res = {"continuous": {"method": cont.settings["method"], "wall": wall,
                              "steps": cont.stats["n_steps"]}}  # fmt: skip
        for rtol in (1e-6,):  # a margin's tolerance; at 1e-8 DDE takes minutes here
            began = time.perf_counter()
            rk = ss.simulate(d, net, **kw, method="RK45", rtol=rtol)
            rk_wall = time.perf_counter() - began
            res[f"RK45/rtol={rtol:g}"] = {"wall": rk_wall, "steps": rk.stats["n_steps"],
                                          "status": rk.status}  # fmt: skip
            print(f"N = {n_agents}, RK45 at rtol {rtol:g}: {rk_wall:.1f} s, "
                  f"{rk.stats['n_steps']} steps")  # fmt: skip
            delays = {f"tau={tau:g}": ss.Delay(input=tau, communication=tau)
                      for tau in DELAY_TAUS}  # fmt: skip
            if n_agents == DELAY_AGENTS[0]:  # each link and each input its own delay
                rng = np.random.default_rng(0)
                lo, hi = DIFFERING
                links = sparse.csr_array(net.adjacency, copy=True)
                links.data = rng.uniform(lo, hi, links.nnz)
                delays[f"tau={lo:g}-{hi:g} by link and agent"] = ss.Delay(
                    input=rng.uniform(lo, hi, n_agents), communication=links
                )
            for name, delay in delays.items():
                # the continuous run again just before: the machine's load drifts
                began = time.perf_counter()
                ss.simulate(d, net, **kw)
                wall_c = time.perf_counter() - began
                began = time.perf_counter()
                sim = ss.simulate(d, net, **kw, delay=delay, rtol=rtol, max_wall_time=600)
                wall_d = time.perf_counter() - began
                key = f"DDE/{name}/rtol={rtol:g}"
                res[key] = {"wall": wall_d, "steps": sim.stats["n_steps"],
                            "nfev": sim.stats["nfev"], "continuous": wall_c,
                            "ratio": wall_d / wall_c, "status": sim.status,
                            "t_end": float(sim.t[-1])}  # fmt: skip
                print(
                    f"N = {n_agents}, {key}: {wall_d:.1f} s ({sim.status} at t = "
                    f"{sim.t[-1]:.3g}, {sim.stats['n_steps']} steps, {sim.stats['nfev']} "
                    f"evaluations) against {wall_c:.1f} s just before"
                )
        out[str(n_agents)] = res
    return out


def delay_margins(number: int, *, period: float | None = None) -> dict:
    """The input- and communication-delay margins of Example ``number``: of the
    continuous controllers, or of the sampled ones with ``period``."""
    import scalesync as ss

    d = ss.design(ss.example(number).agent)
    res = {}
    sizes = DELAY_SIZES_1 if number == 1 else SIZES_2
    if period is not None:
        sizes = SAMPLED_DELAY_SIZES
        res["period"] = period
    clocks = None if period is None else ss.Sampling(period=period)
    for parameter in ("input_delay", "communication_delay"):
        m = ss.margin(d, parameter, families=FAMILIES, sizes=sizes, seeds=3, rtol=0.02,
                      sampling=clocks, options={} if clocks else {"rtol": 1e-6})  # fmt: skip
        print(m.table(), f"\n{parameter}: {m.wall_time / 60:.1f} min", flush=True)
        res[parameter] = {"table": m.table(), "wall": m.wall_time,
                          "rows": [_row(r) for r in m.rows]}  # fmt: skip
    return res


def _row(r) -> dict:
    """What is stored of one :class:`scalesync.MarginRow`."""
    return {"family": r.family, "n_agents": r.n_agents, "value": r.value, "failing": r.failing,
            "beyond": r.beyond, "runs": r.runs, "max_in_degree": r.max_in_degree,
            "linear": r.linear}  # fmt: skip


def large_row(
    number: int, parameter: str, family: str, start: tuple[float, float], store: Path
) -> dict:
    """One family's margin at N = 1000, searched from the bracket ``start`` (its margin at
    N = 100 and the value that failed there), each run's verdict kept in ``store`` (a
    search stopped part-way resumes from it)."""
    import scalesync as ss

    d = ss.design(ss.example(number).agent)
    options = {} if parameter == "sampling_period" else {"rtol": 1e-6}
    m = ss.margin(d, parameter, families=[family], sizes=[1000], seeds=3, rtol=0.02,
                  start=start, options=options, progress=False, store=store)  # fmt: skip
    return _row(m.rows[0]) | {"wall": m.wall_time}


def large(res: dict, path: Path, only: tuple[str, ...] = ()) -> None:
    """The ``large`` rows (those whose key ``example/parameter/family`` starts with one of
    ``only``, when given), two processes at a time; each stored in ``res["large"]`` as it
    is found (a row already there is not searched again)."""
    from concurrent.futures import ProcessPoolExecutor, as_completed

    found = res.setdefault("large", {})
    jobs = {}
    with ProcessPoolExecutor(max_workers=2) as pool:
        for number, parameter, family, case in LARGE:
            key = f"{number}/{parameter}/{family}"
            if key in found or (only and not key.startswith(only)):
                continue
            table = res[case] if parameter == "sampling_period" else res[case][parameter]
            start = next((r["value"], r["failing"]) for r in table["rows"]
                         if r["family"] == family and r["n_agents"] == 100)  # fmt: skip
            runs = path.parent / "runs" / f"{key.replace('/', '-')}.jsonl"
            jobs[pool.submit(large_row, number, parameter, family, start, runs)] = key
        for job in as_completed(jobs):
            key = jobs[job]
            found[key] = job.result() | {"date": time.strftime("%Y-%m-%d")}
            print(f"{key}: {found[key]}", flush=True)
            # another run of this case may have stored rows meanwhile: merge, not overwrite
            latest = json.loads(path.read_text()) if path.exists() else {}
            found.update({k: v for k, v in latest.get("large", {}).items() if k not in found})
            res.update({k: v for k, v in latest.items() if k not in res})
            path.write_text(json.dumps(res, indent=2))


def _linear_cases(margin, missing: object = float("nan")) -> dict:
    """``margin(design, network)`` of Examples 1 and 2 (default designs): for a root
    alone, for one agent fed by ``d`` roots (in-degree ``d`` = 1-7, unit weights), and on
    each family's network of seed 0 at N = 10, 100 and 1000 (``missing`` where a component
    with cycles is too large for it)."""
    import scalesync as ss
    from scalesync._campaign._families import FAMILIES as BUILDERS

    out = {}
    for number in (1, 2):
        d = ss.design(ss.example(number).agent)
        rows = {"root": margin(d, ss.Network.from_adjacency(np.zeros((1, 1)), roots=[0]))}
        for degree in range(1, 8):
            W = np.zeros((degree + 1, degree + 1))
            W[degree, :degree] = 1.0
            net = ss.Network.from_adjacency(W, roots=range(degree))
            rows[f"in-degree {degree}"] = margin(d, net)
        for family in FAMILIES:
            for size in (10, 100, 1000):
                net = BUILDERS[family].build(size, 0, {})
                began = time.perf_counter()
                try:
                    value = margin(d, net)
                except ValueError:  # a component with cycles too large for it
                    value = missing
                rows[f"{family} {size}"] = value
                print(f"Example {number}, {family} N={size}: {value} "
                      f"({time.perf_counter() - began:.1f} s)", flush=True)  # fmt: skip
        out[str(number)] = rows
    return out


def linear() -> dict:
    """:func:`scalesync.linear_sampling_margin` of Examples 1 and 2 (see
    :func:`_linear_cases`), and Example 2 sampled past its margin."""
    import scalesync as ss

    out = _linear_cases(lambda d, net: ss.linear_sampling_margin(d, net).period)
    out["saturated"] = _saturated_past_the_margin()
    return out


def linear_delay(res: dict) -> dict:
    """:func:`scalesync.linear_delay_margin` of Examples 1 and 2, input and communication
    delays (see :func:`_linear_cases`): each case's ``[delay, frequency]``; ``nan`` where
    a margin row would leave the bound out (a component with a root over 30 rows, or
    blocks too costly); and the bound on every stored delay row's networks
    (:func:`_row_bounds`)."""
    import scalesync as ss
    from scalesync._linear_delay import smallest_linear_delay_margin

    def both(d, net):
        if np.isnan(smallest_linear_delay_margin(d, [net], "input")):
            raise ValueError("too costly for a margin row")  # as ``margin`` leaves it out
        return {kind: [(m := ss.linear_delay_margin(d, net, kind=kind)).delay, m.frequency]
                for kind in ("input", "communication")}  # fmt: skip

    nan = [float("nan")] * 2
    out = _linear_cases(both, missing={"input": nan, "communication": nan})
    out["rows"] = _row_bounds(res)
    return out


def _row_bounds(res: dict) -> dict:
    """The linear delay bound (``MarginRow.linear``) on the networks of every stored delay
    row of continuous controllers (``delays1``, ``delays2`` and ``large``), rebuilt from
    their searches' seeds: ``{"example/parameter/family/N": bound}``."""
    import scalesync as ss
    from scalesync._linear_delay import smallest_linear_delay_margin
    from scalesync._margin import search_network

    out = {}
    for number in (1, 2):
        d = ss.design(ss.example(number).agent)
        for parameter in ("input_delay", "communication_delay"):
            case = res.get(f"delays{number}", {}).get(parameter, {"rows": []})
            rows = [(r, FAMILIES.index(r["family"])) for r in case["rows"]]
            rows += [(r, 0) for key, r in res.get("large", {}).items()  # searched alone
                     if key.startswith(f"{number}/{parameter}/")]  # fmt: skip
            for r, index in rows:
                nets = [search_network(r["family"], r["n_agents"], 0, (index, s), {})[0]
                        for s in range(3)]  # fmt: skip
                bound = smallest_linear_delay_margin(d, nets, parameter.removesuffix("_delay"))
                key = f"{number}/{parameter}/{r['family']}/{r['n_agents']}"
                out[key] = bound
                print(f"{key}: measured {r['value']:.4g}, linear {bound:.4g}", flush=True)
    return out


def _saturated_past_the_margin() -> dict:
    """Example 2 on the 10-agent scale-free network (seed 0), clocks of period 0.08: past
    its margin (0.06), below its linear margin (0.104); from initial entries of size
    1e-4-1e-3 and of 1-10, t in [0, 3000]."""
    import scalesync as ss

    d = ss.design(ss.example(2).agent)
    net = ss.networks.scale_free(10, seed=0)
    out = {}
    for low, high in ((1e-4, 1e-3), (1.0, 10.0)):
        sim = ss.simulate(d, net, t_final=3000.0, seed=0, until=1e-3 * low, ic_size=(low, high),
                          sampling=ss.Sampling(period=0.08), progress=False,
                          error_estimate=False)  # fmt: skip
        err = sim.sync_error()
        out[f"{low:g}-{high:g}"] = {"status": sim.status, "t": float(sim.t[-1]),
                                    "error0": float(err[0]), "error": float(err[-1]),
                                    "max_u": float(np.abs(sim.u).max())}  # fmt: skip
        print(f"h = 0.08, initial entries {low:g}-{high:g}: {out[f'{low:g}-{high:g}']}")
    return out


def margins(number: int) -> dict:
    import scalesync as ss

    d = ss.design(ss.example(number).agent)
    sizes = SIZES if number == 1 else SIZES_2
    m = ss.margin(d, "sampling_period", families=FAMILIES, sizes=sizes, seeds=3, rtol=0.02)
    return {
        "table": m.table(),
        "wall": m.wall_time,
        "rows": [_row(r) for r in m.rows],
        "flatness": {f: m.flatness(f) for f in m.families},
    }


def _summary(res: dict) -> str:
    import numba
    import scipy

    lines = [
        "# Deployment benchmarks",
        "",
        f"Machine: {platform.machine()}, {platform.platform()}; Python "
        f"{platform.python_version()}, NumPy {np.__version__}, SciPy {scipy.__version__}, "
        f"Numba {numba.__version__}.",
        "",
    ]
    if "cost" in res:
        c = res["cost"]
        cont = c["continuous"]
        lines += [
            f"## Cost at N = 10⁵ ({c['date']})",
            "",
            f"Continuous ({cont['method']}, default rtol): {cont['wall']:.1f} s, "
            f"{cont['steps']} steps, mean step {cont['mean_step']:.3g}.",
            "",
            "| period | × mean step | clocks | time | steps | time / continuous | deviation at "
            "t = 30 |",
            "|---|---|---|---|---|---|---|",
        ]
        for key, v in c.items():
            if key.startswith("sampled_"):
                lines.append(
                    f"| {v['period']:.4g} | {key.split('_')[1]} | {v.get('clock', 'common')} | "
                    f"{v['wall']:.1f} s | {v['steps']} | **{v['ratio']:.2f}** | "
                    f"{v['deviation']:.2e} |"
                )
        lines.append("")
    if "delaycost" in res:
        c = res["delaycost"]
        lines += [
            f"## Delays ({c['date']})",
            "",
            "Example 1, scale-free network, t in [0, 30]: the continuous run (default method "
            "and rtol), compiled RK45 on the whole state and DDE with input and "
            "communication delays τ, in one session; each DDE run against a continuous "
            "run timed just before it:",
            "",
            "| N | case | time | steps | evaluations | status | continuous just before | "
            "DDE time / continuous |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for size, runs in c.items():
            if size == "date":
                continue
            cont = runs["continuous"]
            lines.append(f"| {size} | continuous ({cont['method']}) | {cont['wall']:.1f} s | "
                         f"{cont['steps']} | | | | |")  # fmt: skip
            for key, v in runs.items():
                if key.startswith(("RK45/", "DDE/")):
                    ratio = f"**{v['ratio']:.1f}**" if "ratio" in v else ""
                    case = f"{key} (beside {v['beside']})" if "beside" in v else key
                    before = f"{v['continuous']:.1f} s" if "continuous" in v else ""
                    lines.append(f"| {size} | {case} | {v['wall']:.1f} s | {v['steps']} | "
                                 f"{v.get('nfev', '')} | {v['status']} | {before} | "
                                 f"{ratio} |")  # fmt: skip
        lines.append("")
    for key, number in (("delays1", 1), ("delays2", 2), ("sampleddelays1", 1)):
        if key in res:
            clocks = f", sampled at h = {res[key]['period']:g}" if "period" in res[key] else ""
            for parameter, r in res[key].items():
                if parameter in ("date", "period"):
                    continue
                lines += [f"## {parameter} margins, Example {number}{clocks} "
                          f"({res[key]['date']})", "", f"{r['wall'] / 60:.1f} min.", "",
                          r["table"], ""]  # fmt: skip
    if res.get("large"):
        lines += [
            "## Margins at N = 1000 (`large`)",
            "",
            "Each family searched alone from its row at N = 100; 3 seeds, bisection to 2 %.",
            "",
            "| example | parameter | family | max ℓ̄_ii | margin | fails at | past it | runs | "
            "time |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for key, r in res["large"].items():
            number, parameter, family = key.split("/")
            lines.append(
                f"| {number} | {parameter} | {family} | {r['max_in_degree']:g} | "
                f"{r['value']:.4g} | {r['failing']:.4g} | {r['beyond']} | {r['runs']} | "
                f"{r['wall'] / 60:.1f} min ({r['date']}) |"
            )
        lines.append("")
    if "linear" in res:
        r = res["linear"]
        lines += [
            f"## Linear-regime sampling margins ({r['date']})",
            "",
            "`ss.linear_sampling_margin`, default designs.",
            "",
            "| case | Example 1 | Example 2 |",
            "|---|---|---|",
        ]
        lines += [f"| {case} | {r['1'][case]:.4g} | {r['2'][case]:.4g} |" for case in r["1"]]
        lines += ["", "Example 2, 10-agent scale-free network, h = 0.08 (past its margin, below "
                  "its linear one):", ""]  # fmt: skip
        lines += [f"- initial entries {size}: {v['status']} at t = {v['t']:.0f}, error "
                  f"{v['error0']:.3g} → {v['error']:.3g}, max |u| {v['max_u']:.3g}"
                  for size, v in r["saturated"].items()]  # fmt: skip
        lines.append("")
    if "lineardelay" in res:
        r = res["lineardelay"]
        lines += [
            f"## Linear-regime delay margins ({r['date']})",
            "",
            "`ss.linear_delay_margin`, default designs: τ* (crossing frequency ω*).",
            "",
            "| case | Ex. 1 input | Ex. 1 communication | Ex. 2 input | Ex. 2 communication |",
            "|---|---|---|---|---|",
        ]
        for case in r["1"]:
            cells = [r[k][case][kind] for k in ("1", "2") for kind in ("input", "communication")]
            shown = " | ".join(f"{t:.4g} ({w:.3g})" for t, w in cells)
            lines.append(f"| {case} | {shown} |")
        lines += ["", "On the stored delay rows' networks (nan: a component with a root over "
                  "30 rows, or blocks too costly for a margin row):", "",
                  "| row | linear bound |", "|---|---|"]  # fmt: skip
        lines += [f"| {key} | {bound:.4g} |" for key, bound in r.get("rows", {}).items()]
        lines.append("")
    for number in (1, 2):
        key = f"margins{number}"
        if key in res:
            r = res[key]
            lines += [
                f"## Sampling-period margins, Example {number} ({r['date']})",
                "",
                f"{len({row['family'] for row in r['rows']})} families × "
                f"{len({row['n_agents'] for row in r['rows']})} sizes, 3 seeds, bisection to 2 %: "
                f"**{r['wall'] / 60:.1f} min**. Smallest over largest margin across N: "
                + ", ".join(f"{f} {v:.2f}" for f, v in r["flatness"].items())
                + ".",
                "",
                r["table"],
                "",
                f"![margins]({key}.png)",
                "",
            ]
    return "\n".join(lines)


def stored_rows(res: dict, number: int, parameter: str) -> list[dict]:
    """Example ``number``'s stored margins of ``parameter`` (its sampling-period or delay
    case, and the ``large`` rows), by family and size."""
    case = res.get(f"margins{number}" if parameter == "sampling_period" else f"delays{number}")
    rows = [] if case is None else list((case if parameter == "sampling_period" else
                                         case[parameter])["rows"])  # fmt: skip
    for key, row in res.get("large", {}).items():
        if key.startswith(f"{number}/{parameter}/"):
            rows.append(row)
    return sorted(rows, key=lambda r: (FAMILIES.index(r["family"]), r["n_agents"]))


def figures(res: dict, folder: Path) -> None:
    """``margins1.png``, ``margins2.png`` (the sampling-period margins) and ``delays.png``
    (the input- and communication-delay margins of both examples) against N per family,
    from the stored results (no new runs)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def draw(ax, rows, title, ylabel, log):
        for family in FAMILIES:
            pts = [(r["n_agents"], r["value"]) for r in rows if r["family"] == family]
            if pts:
                ax.plot(*zip(*pts, strict=True), marker="o", label=family.replace("_", " "))
        ax.set_xscale("log")
        if log:
            ax.set_yscale("log")
        else:
            ax.set_ylim(bottom=0)
        ax.set_xlabel("N (agents)")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)

    for number in (1, 2):
        rows = stored_rows(res, number, "sampling_period")
        if rows:
            fig, ax = plt.subplots(figsize=(6, 4))
            draw(ax, rows, f"Example {number}: sampling-period margin (every run synchronizes)",
                 "sampling_period margin", True)  # fmt: skip
            fig.savefig(folder / f"margins{number}.png", dpi=120, bbox_inches="tight")
            plt.close(fig)
    numbers = [k for k in (1, 2) if f"delays{k}" in res]
    if not numbers:
        return
    fig, axes = plt.subplots(len(numbers), 2, figsize=(10, 3.6 * len(numbers)), squeeze=False)
    for row, number in zip(axes, numbers, strict=True):
        for ax, parameter in zip(row, ("input_delay", "communication_delay"), strict=True):
            name = parameter.replace("_", " ")
            draw(ax, stored_rows(res, number, parameter), f"Example {number}: {name}",
                 f"{name} margin", False)  # fmt: skip
    fig.tight_layout()
    fig.savefig(folder / "delays.png", dpi=110)
    plt.close(fig)


def main(argv: list[str]) -> None:
    out = Path(argv[0])
    out.mkdir(parents=True, exist_ok=True)
    which = argv[1:] or ["cost", "margins1", "margins2", "delaycost", "delays1", "delays2"]
    path = out / "results.json"
    res = json.loads(path.read_text()) if path.exists() else {}
    for case in which:
        if case == "cost":
            value = cost()
        elif case in ("margins1", "margins2"):
            value = margins(int(case[-1]))
        elif case == "delaycost":
            value = delay_cost()
        elif case in ("delays1", "delays2"):
            value = delay_margins(int(case[-1]))
        elif case == "linear":
            value = linear()
        elif case == "lineardelay":
            value = linear_delay(res)
        elif case == "sampleddelays1":
            value = delay_margins(1, period=SAMPLED_DELAY_PERIOD)
        elif case.partition("=")[0] == "large":
            large(res, path, tuple(k for k in case.partition("=")[2].split(",") if k))
            (out / "summary.md").write_text(_summary(res))
            figures(res, out)
            continue
        elif case == "figures":
            figures(res, out)
            (out / "summary.md").write_text(_summary(res))
            continue
        else:
            raise SystemExit(
                f"unknown case {case!r}: cost, margins1, margins2, delaycost, delays1, delays2, "
                "sampleddelays1, linear, lineardelay, large[=KEY,...], figures"
            )
        value["date"] = time.strftime("%Y-%m-%d")
        res[case] = value
        path.write_text(json.dumps(res, indent=2))
        (out / "summary.md").write_text(_summary(res))
        if case.startswith(("margins", "delays")):
            figures(res, out)
    print((out / "summary.md").read_text())


if __name__ == "__main__":
    main(sys.argv[1:])
