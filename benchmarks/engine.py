"""Speed of the compiled engine, each figure beside a baseline run in the same session
and beside the accuracy it reached.

Cases (Example 1, partial-state, the default design, initial entries of size 1-10):

- ``large-sf``, ``large-tree``: N = 10⁶ on a directed scale-free network (hubs send) and
  on a random tree with 10⁶ extra edges, t in [0, 30], rtol 1e-3, end to end (network,
  design, simulation; the kernels already compiled, as after an agent's first run) with
  the peak memory of the process; accuracy against the same run at rtol 1e-6 (RMS of the
  final states over the initial synchronization error). One thread (the default) and
  ``threads=2`` alternately, twice each, the faster run of each counted.
- ``accurate``: N = 10⁵ (scale-free), the default tolerance (rtol 1e-8), against a run
  at rtol 1e-10.
- ``stiff``: N = 10⁵ on a scale-free network whose hubs *receive* (λ_max(L̄) ≈ max
  in-degree ≈ 1400): what ``simulate`` picks (Runge-Kutta-Chebyshev, rtol 1e-4) against
  the baseline, Dormand-Prince held by stability to steps of about 3 / λ_max (run for
  120 s and scaled to t = 30: its steps are uniform), and against RKC at rtol 1e-5.
- ``batch``: 10,000 independent 10-agent networks (random trees with 3 extra edges, each
  its own seed), t in [0, 200], with ``simulate_batch``; the baseline is a loop of
  one-at-a-time ``simulate(engine="scipy")`` runs at the same tolerance on a subset,
  scaled to 10,000.
- ``scaling``: time per step from 10³ to 10⁶ agents (scale-free), the fitted exponent
  of time per step against edges.
- ``values``: N = 10⁵ (scale-free), t in [0, 30], rtol 1e-8, the default method: the
  kernel with the system's numbers passed at run time (the default; one compilation
  serves every gain of an agent) against the kernel with them compiled in as literals,
  each the best of three alternating runs; and the cost of compiling a new agent.
- ``passes``: where a step's time goes at N = 10⁶ (scale-free): one derivative pass
  (gathers and right-hand side), and the same pass with each agent's in-neighbours just
  before it in memory (what the scattered reads cost), one Dormand-Prince step on the
  whole state (one thread and two) and on the network rows alone, and the multirate
  method's per-agent χ integration over a step.
- ``jax``: the JAX engine (``engine="jax"``, Dormand-Prince on the whole state) on the
  device JAX sees, scale-free, t in [0, 30], rtol 1e-3, against the compiled engine's
  RK45 (the same method and rows, one CPU thread) in the same run, and its accuracy
  against the JAX engine at rtol 1e-6. On a CPU: N = 10⁵. On a GPU: N = 10⁶ (with the
  compiled baseline) and N = 10⁷ (the goal; no baseline: it would take tens of minutes).
  Each JAX time is the second run at that size; the first also traces and compiles.
  Run it on a GPU machine into its own folder:
  ``python benchmarks/engine.py benchmarks/results/engine-gpu jax``.

    python benchmarks/engine.py [OUT] [CASE ...]
    python benchmarks/engine.py OUT --summary    # rewrite summary.md and the figure only

Each case runs in its own process (so its peak memory is its own); OUT (default
``benchmarks/results/engine``) gets ``results.json``, ``summary.md`` and
``scaling.png``. Cases already in ``results.json`` are kept unless named.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

CASES = ("scaling", "batch", "accurate", "stiff", "large-sf", "large-tree", "values", "passes",
         "jax")  # fmt: skip
T_FINAL = 30.0


def _sim(*args, **kw):
    """``ss.simulate`` without its error estimate: the engine's run is what is timed here
    (the estimate's cost is measured in ``accuracy.py``)."""
    import scalesync as ss

    return ss.simulate(*args, error_estimate=False, **kw)


def _peak_gib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20


def _scale(ref) -> float:
    """The initial synchronization error of a run: what accuracies are relative to."""
    return float(np.linalg.norm(ref.x[0] - ref.xr[0], axis=1).max())


def _accuracy(sim, ref) -> float:
    """RMS of the final states of ``sim`` against ``ref``, over the initial sync error;
    ``sim`` may also be the final states themselves."""
    final = sim if isinstance(sim, np.ndarray) else sim.x[-1]
    return float(np.sqrt(np.mean((final - ref.x[-1]) ** 2)) / _scale(ref))


def _run(design, net, **kw):

    t0 = time.perf_counter()
    sim = _sim(design, net, t_final=T_FINAL, seed=3, t_eval=[0.0, T_FINAL],
                      progress=False, **kw)  # fmt: skip
    return sim, time.perf_counter() - t0


def _warm(design, threads: int = 1) -> None:
    """Compile (or load) the kernel outside the timings."""
    import scalesync as ss

    for method in ("MR", "RK45", "RKC"):
        _sim(design, ss.networks.scale_free(50, seed=0), t_final=1.0, seed=0,
                    engine="numba", method=method, threads=threads, progress=False)  # fmt: skip


def _two_threads() -> int:
    from numba import config

    return min(2, int(config.NUMBA_NUM_THREADS))


def case_large(family: str) -> dict:
    """End to end at N = 10⁶: building the network and the design, then the simulation.

    One thread (the default) and two threads are run alternately, twice each, in this
    process; each figure is the faster of its two runs (this machine's timings vary by
    about 10-20 % from run to run)."""
    start = time.perf_counter()
    import scalesync as ss

    N = 10**6
    if family == "sf":
        net = ss.networks.scale_free(N, m=2, seed=1)
    else:
        net = ss.networks.random_tree(N, extra_edges=N, seed=1)
    design = ss.design(ss.example(1).agent, coupling="partial")
    built = time.perf_counter() - start
    two = _two_threads()
    for threads in sorted({1, two}):
        _warm(design, threads)
    runs: dict[int, list] = {1: [], two: []}
    for threads in [1, two, 1, two] if two > 1 else [1, 1]:
        sim, wall = _run(design, net, rtol=1e-3, threads=threads)
        # keep what the figures need, not the run: the peak stays one run's
        runs[threads].append((wall, sim.stats["n_steps"], sim.settings["method"],
                              sim.x[-1].copy()))  # fmt: skip
        del sim
    peak = _peak_gib()
    ref, ref_wall = _run(design, net, rtol=1e-6)
    out = {
        "N": N,
        "edges": int(net.n_edges),
        "setup_s": built,
        "peak_gib": peak,
        "reference_s": ref_wall,
        "reference_steps": ref.stats["n_steps"],
    }
    for threads, done in runs.items():
        wall, steps, method, final = min(done, key=lambda r: r[0])
        key = "" if threads == 1 else f"_threads{threads}"
        out |= {
            f"simulate_s{key}": wall,
            f"simulate_all_s{key}": [r[0] for r in done],
            f"end_to_end_s{key}": built + wall,
            f"steps{key}": steps,
            f"method{key}": method,
            f"accuracy_vs_rtol_1e-6{key}": _accuracy(final, ref),
        }
    return out


def case_accurate() -> dict:
    import scalesync as ss

    net = ss.networks.scale_free(10**5, m=2, seed=1)
    design = ss.design(ss.example(1).agent, coupling="partial")
    _warm(design)
    sim, wall = _run(design, net)  # default tolerances
    ref, ref_wall = _run(design, net, rtol=1e-10)
    return {
        "N": 10**5,
        "rtol": sim.settings["rtol"],
        "simulate_s": wall,
        "steps": sim.stats["n_steps"],
        "accuracy_vs_rtol_1e-10": _accuracy(sim, ref),
        "reference_s": ref_wall,
        "reference_steps": ref.stats["n_steps"],
    }


def case_stiff() -> dict:
    import scalesync as ss

    net = ss.networks.scale_free(10**5, m=2, hubs="receive", seed=1)
    design = ss.design(ss.example(1).agent, coupling="partial")
    _warm(design)
    out: dict = {"N": 10**5, "max_in_degree": float(net.in_degree.max())}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        auto, wall = _run(design, net, rtol=1e-4)
    out["warning"] = str(caught[0].message) if caught else None
    tight, tight_wall = _run(design, net, method="RKC", rtol=1e-5)
    # the baseline, held by stability to uniform steps: run for 120 s, scaled to t = 30
    import scalesync as ss

    t0 = time.perf_counter()
    base = _sim(design, net, t_final=T_FINAL, seed=3, t_eval=[0.0, T_FINAL],
                       engine="numba", method="RK45", rtol=1e-3, max_wall_time=120.0,
                       progress=False)  # fmt: skip
    spent = time.perf_counter() - t0
    reached = float(base.t[-1])
    out |= {
        "method": auto.settings["method"],
        "rtol": 1e-4,
        "simulate_s": wall,
        "steps": auto.stats["n_steps"],
        "nfev": auto.stats["nfev"],
        "accuracy_vs_rtol_1e-5": _accuracy(auto, tight),
        "reference_s": tight_wall,
        "baseline": "compiled Dormand-Prince on the whole state, rtol 1e-3",
        "baseline_reached_t": reached,
        "baseline_steps": base.stats["n_steps"],
        "baseline_s_to_t30": spent * T_FINAL / reached,
        "speedup": spent * T_FINAL / reached / wall,
    }
    return out


def case_batch(n_networks: int = 10_000, subset: int = 10) -> dict:
    import scalesync as ss

    design = ss.design(ss.example(1).agent, coupling="partial")
    nets = [ss.networks.random_tree(10, extra_edges=3, seed=k) for k in range(n_networks)]
    ss.simulate_batch(design, nets[:2], t_final=1.0, seed=0)  # compile
    t0 = time.perf_counter()
    batch = ss.simulate_batch(design, nets, t_final=200.0, seed=0)
    wall = time.perf_counter() - t0
    rtol = batch.settings["rtol"]  # the loops run at the batch's tolerance
    kids = np.random.SeedSequence(0).spawn(n_networks)
    t0 = time.perf_counter()
    devs = []
    for k in range(subset):
        ref = _sim(design, nets[k], t_final=200.0, seed=kids[k], engine="scipy",
                          rtol=rtol, progress=False)  # fmt: skip
        devs.append(float(np.abs(batch.x_final[k] - ref.x[-1]).max() / _scale(ref)))
    loop = (time.perf_counter() - t0) / subset * n_networks
    _warm(design)  # the single runs' kernel, compiled outside the timing
    t0 = time.perf_counter()
    for k in range(subset):
        _sim(design, nets[k], t_final=200.0, seed=kids[k], engine="numba", rtol=rtol,
                    progress=False)  # fmt: skip
    loop_fast = (time.perf_counter() - t0) / subset * n_networks
    return {
        "networks": n_networks,
        "rtol": rtol,
        "agents_each": 10,
        "t_final": 200.0,
        "batch_s": wall,
        "steps_total": int(batch.stats["n_steps"].sum()),
        "loop_reference_s_estimated": loop,
        "loop_compiled_s_estimated": loop_fast,
        "subset": subset,
        "speedup_vs_reference_loop": loop / wall,
        "speedup_vs_compiled_loop": loop_fast / wall,
        "max_deviation_vs_reference": max(devs),
        "all_finished": bool(np.all(batch.statuses == "finished")),
    }


def case_scaling() -> dict:
    import scalesync as ss
    from scalesync._simulate._engines._numba import _engine

    design = ss.design(ss.example(1).agent, coupling="partial")
    _warm(design)
    rows = []
    for N in (10**3, 10**4, 10**5, 10**6):
        net = ss.networks.scale_free(N, m=2, seed=1)
        _engine.REORDER_MIN = 10**9  # the same agent order at every size
        steps = 40
        best = np.inf
        for _ in range(2 if N < 10**6 else 1):
            t0 = time.perf_counter()
            sim = _sim(design, net, t_final=1e9, seed=3, t_eval=[0.0], engine="numba",
                              max_steps=steps, progress=False)  # fmt: skip
            best = min(best, time.perf_counter() - t0)
        t0 = time.perf_counter()
        _sim(design, net, t_final=1e9, seed=3, t_eval=[0.0], engine="numba",
                    max_steps=1, progress=False)  # fmt: skip
        fixed = time.perf_counter() - t0
        per_step = (best - fixed) / (steps - 1)
        rows.append({"N": N, "edges": int(net.n_edges), "per_step_s": per_step,
                     "steps": sim.stats["n_steps"]})  # fmt: skip
    e = np.log([r["edges"] + r["N"] for r in rows])
    s = np.log([r["per_step_s"] for r in rows])
    slope = float(np.polyfit(e, s, 1)[0])
    return {"rows": rows, "exponent": slope}


def case_values() -> dict:
    import tempfile

    import scalesync as ss

    net = ss.networks.scale_free(10**5, m=2, seed=1)
    design = ss.design(ss.example(1).agent, coupling="partial")
    engines = {v: ss.engines.NumbaEngine(values=v) for v in ("literal", "runtime")}
    best: dict[str, float] = {}
    steps: dict[str, int] = {}
    finals: dict[str, np.ndarray] = {}
    for engine in engines.values():  # compile both outside the timings
        _sim(design, ss.networks.scale_free(50, seed=0), t_final=1.0, seed=0,
                    engine=engine, progress=False)  # fmt: skip
    for _ in range(3):
        for values, engine in engines.items():
            sim, wall = _run(design, net, rtol=1e-8, engine=engine)
            best[values] = min(best.get(values, np.inf), wall)
            steps[values], finals[values] = sim.stats["n_steps"], sim.x[-1]
    # a new agent in a fresh cache: what its first run costs
    agent = ss.Agent(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [2.0]]),
                     np.array([[1.0, 0.5]]))  # fmt: skip
    with tempfile.TemporaryDirectory() as cache:
        os.environ["SCALESYNC_CACHE_DIR"] = cache
        fresh = ss.design(agent, coupling="partial")
        t0 = time.perf_counter()
        _sim(fresh, ss.networks.paper_network(2), t_final=10.0, seed=0, progress=False,
                    engine="numba")  # fmt: skip
        compile_s = time.perf_counter() - t0
        other = ss.design(agent, coupling="partial", coupling_gain=2.0, observer_decay=1.5)
        t0 = time.perf_counter()
        _sim(other, ss.networks.paper_network(2), t_final=10.0, seed=0, progress=False,
                    engine="numba")  # fmt: skip
        reuse_s = time.perf_counter() - t0
    return {
        "N": 10**5,
        "rtol": 1e-8,
        "runtime_s": best["runtime"],
        "literal_s": best["literal"],
        "ratio_runtime_over_literal": best["runtime"] / best["literal"],
        "steps": steps,
        "max_difference": float(np.abs(finals["runtime"] - finals["literal"]).max()),
        "first_run_new_agent_s": compile_s,
        "first_run_other_gains_s": reuse_s,
    }


def case_passes() -> dict:
    from scipy import sparse

    import scalesync as ss
    from scalesync._simulate._engines._numba import _cache, _loop
    from scalesync._simulate._engines._numba._engine import numba_threads
    from scalesync._simulate._engines._numba._method import CSR, Setup

    N = 10**6
    net = ss.networks.scale_free(N, m=2, seed=1)
    design = ss.design(ss.example(1).agent, coupling="partial")
    L = sparse.csr_array(net.expanded_laplacian())
    L.sort_indices()
    csr = (L.indptr.astype(np.int64), L.indices.astype(np.int64), L.data)
    rng = np.random.default_rng(0)

    def best_of(f, *args, repeat=3):
        spent = np.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            f(*args)
            spent = min(spent, time.perf_counter() - t0)
        return spent

    def kernel(name, parallel=False):
        method = _cache.compiled_method(name)
        k = _cache.kernel_for(design, np.ones(1), method, parallel=parallel)
        rows = rng.standard_normal((N, 3 * design.agent.n))
        setup = Setup(rows=rows, csr=CSR(*csr), n=design.agent.n, A=design.agent.A,
                      coupling_gain=1.0, partial=True, rho=0.0,
                      exchange=int(k.module.EXCHANGE))  # fmt: skip
        work, _ = method.work(setup, k.module, k.params, 1e-3, 1e-9)
        st, ctl = np.zeros(_loop.FIELDS), np.zeros(_loop.CONTROLS)
        ctl[_loop.RTOL], ctl[_loop.ATOL] = 1e-3, 1e-9
        return k, work, st, ctl

    out: dict = {"N": N}
    for part, name in (("full", "RK45"), ("network", "MR")):
        k, work, st, ctl = kernel(name)
        m, PR = k.module, k.params
        dp = work[0]
        W, K, G = dp[0][0], dp[1], dp[3]
        m.derivative(W, G[0], *csr, K[0], PR)  # compile outside the timings
        m.dp_attempt(work, st, ctl, 0.01, PR)
        out[f"{part}_rows_per_agent"] = m.WIDTH
        out[f"{part}_derivative_s"] = best_of(m.derivative, W, G[0], *csr, K[1], PR)
        out[f"{part}_dp_step_s"] = best_of(m.dp_attempt, work, st, ctl, 0.01, PR)
        if part == "full":
            # the same pass with each agent's neighbours just before it in memory: what
            # the scattered reads cost
            rows = np.repeat(np.arange(N), np.diff(L.indptr))
            slot_in_row = np.arange(L.nnz) - L.indptr[rows]
            near = sparse.csr_array(
                (L.data, np.maximum(rows - 1 - slot_in_row, 0), L.indptr), shape=L.shape
            )
            near_csr = (near.indptr.astype(np.int64), near.indices.astype(np.int64), near.data)
            out["full_derivative_neighbours_adjacent_s"] = best_of(
                m.derivative, W, G[0], *near_csr, K[1], PR
            )
            two = _two_threads()
            if two > 1:
                kp, work_p, st_p, ctl_p = kernel(name, parallel=True)
                with numba_threads(two):
                    kp.module.dp_attempt(work_p, st_p, ctl_p, 0.01, kp.params)
                    out[f"full_dp_step_s_threads{two}"] = best_of(
                        kp.module.dp_attempt, work_p, st_p, ctl_p, 0.01, kp.params
                    )
        else:
            # the per-agent chi over one global step of 0.5 (what MR adds to each step)
            ch = work[1]
            X, delta = ch[0], np.full(N, 0.5)
            Xs = np.ascontiguousarray(X[:10])
            m.all_chi(Xs, W[:10], K[:, :10], dp[2], dp[10], False, 0.5, 0.5, delta[:10], ch, PR)
            t0 = time.perf_counter()
            m.all_chi(X, W, K, dp[2], dp[10], False, 0.5, 0.5, delta, ch, PR)
            out["chi_per_step_s"] = time.perf_counter() - t0
    return out


def case_jax() -> dict:
    import scalesync as ss
    from scalesync._simulate._engines import _jax

    design = ss.design(ss.example(1).agent, coupling="partial")
    dev = _jax.device()
    sizes = [10**5] if dev == "cpu" else [10**6, 10**7]
    out: dict = {"device": dev, "device_kind": _jax.device_kind(), "rows": []}
    _warm(design)
    for N in sizes:
        net = ss.networks.scale_free(N, m=2, seed=1)
        first_s = _run(design, net, engine="jax", rtol=1e-3)[1]
        jx, jax_s = _run(design, net, engine="jax", rtol=1e-3)
        ref, ref_s = _run(design, net, engine="jax", rtol=1e-6)
        row = {
            "N": N,
            "jax_s": jax_s,
            "jax_first_s": first_s,
            "steps": jx.stats["n_steps"],
            "accuracy_vs_rtol_1e-6": _accuracy(jx, ref),
            "reference_s": ref_s,
        }
        if N <= 10**6:
            base, base_s = _run(design, net, engine="numba", method="RK45", rtol=1e-3)
            row |= {
                "numba_rk45_s": base_s,
                "numba_steps": base.stats["n_steps"],
                "ratio_numba_over_jax": base_s / jax_s,
                "max_difference_vs_numba": _accuracy(jx, base),
            }
        out["rows"].append(row)
    return out


def _machine() -> dict:
    import numba
    import scipy

    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "numba": numba.__version__,
        "date": time.strftime("%Y-%m-%d"),
    }


def run_case(name: str) -> dict:
    if name == "large-sf":
        return case_large("sf")
    if name == "large-tree":
        return case_large("tree")
    cases = {"accurate": case_accurate, "stiff": case_stiff, "batch": case_batch,
             "scaling": case_scaling, "values": case_values, "passes": case_passes,
             "jax": case_jax}  # fmt: skip
    return cases[name]()


def _seconds(values: list) -> str:
    return " and ".join(f"{v:.1f} s" for v in values)


def summary(results: dict) -> str:
    m = results.get("machine", {})
    lines = [
        "# Compiled engine: latest figures",
        "",
        f"Machine: {m.get('processor')}, {m.get('cpus')} cores, {m.get('platform')}; "
        f"Python {m.get('python')}, NumPy {m.get('numpy')}, SciPy {m.get('scipy')}, "
        f"Numba {m.get('numba')}; {m.get('date')}. Example 1, partial-state, default design, "
        "initial entries of size 1-10, one thread unless a line says otherwise.",
        "",
    ]
    c = results.get("cases", {})
    for key, label in (
        ("large-sf", "scale-free (hubs send)"),
        ("large-tree", "random tree + 10⁶ extra edges"),
    ):
        if key in c:
            r = c[key]
            line = (
                f"- N = 10⁶, {label}, t ∈ [0, 30], rtol 1e-3: **{r['end_to_end_s']:.1f} s end "
                f"to end** (network and design {r['setup_s']:.1f} s, simulation "
                f"{r['simulate_s']:.1f} s, {r['steps']} steps of {r.get('method', 'MR')}, the "
                f"default there), peak {r['peak_gib']:.2f} GiB; final states within "
                f"{r['accuracy_vs_rtol_1e-6']:.1e} (RMS / initial sync error) of the rtol 1e-6 "
                f"run ({r['reference_s']:.0f} s)."
            )
            if "end_to_end_s_threads2" in r:
                line += (
                    f" With `threads=2`: **{r['end_to_end_s_threads2']:.1f} s** (simulation "
                    f"{r['simulate_s_threads2']:.1f} s, {r['steps_threads2']} steps, "
                    f"{r['simulate_s'] / r['simulate_s_threads2']:.2f}× one thread's, accuracy "
                    f"{r['accuracy_vs_rtol_1e-6_threads2']:.1e}). Simulations, in the order "
                    f"run: one thread {_seconds(r['simulate_all_s'])}, two threads "
                    f"{_seconds(r['simulate_all_s_threads2'])}."
                )
            lines.append(line)
    if "accurate" in c:
        r = c["accurate"]
        lines.append(
            f"- N = 10⁵, scale-free, default rtol {r['rtol']:g}: **{r['simulate_s']:.1f} s** "
            f"({r['steps']} steps), final states within {r['accuracy_vs_rtol_1e-10']:.1e} of "
            f"the rtol 1e-10 run ({r['reference_s']:.0f} s, {r['reference_steps']} steps)."
        )
    if "stiff" in c:
        r = c["stiff"]
        lines.append(
            f"- N = 10⁵, hubs receive (max in-degree {r['max_in_degree']:.0f}): "
            f"{r['method']} at rtol {r['rtol']:g} **{r['simulate_s']:.1f} s** ({r['steps']} "
            f"steps, {r['nfev']} evaluations), final states within "
            f"{r['accuracy_vs_rtol_1e-5']:.1e} of the rtol 1e-5 run; {r['baseline']} reached "
            f"t = {r['baseline_reached_t']:.2f} in 120 s ({r['baseline_steps']} steps): "
            f"≈ {r['baseline_s_to_t30']:.0f} s to t = 30, **{r['speedup']:.0f}×** slower."
        )
    if "batch" in c:
        r = c["batch"]
        lines.append(
            f"- {r['networks']:,} networks of {r['agents_each']} agents, t ∈ [0, 200]: "
            f"**{r['batch_s']:.1f} s** with `simulate_batch`; a loop of reference runs would "
            f"take ≈ {r['loop_reference_s_estimated']:.0f} s (from {r['subset']} runs): "
            f"**{r['speedup_vs_reference_loop']:.0f}×**; a loop of compiled single runs "
            f"≈ {r['loop_compiled_s_estimated']:.0f} s ({r['speedup_vs_compiled_loop']:.1f}×). "
            f"Largest deviation from the reference on the subset "
            f"{r['max_deviation_vs_reference']:.1e}."
        )
    if "scaling" in c:
        r = c["scaling"]
        pts = ", ".join(f"N = {q['N']:.0e}: {q['per_step_s'] * 1e3:.2f} ms" for q in r["rows"])
        lines.append(
            f"- Time per step (scale-free): {pts}; fitted exponent against edges + agents "
            f"**{r['exponent']:.2f}**."
        )
    if "values" in c:
        r = c["values"]
        lines.append(
            f"- Numbers at run time against literals (N = 10⁵, rtol {r['rtol']:g}): "
            f"{r['runtime_s']:.1f} s against {r['literal_s']:.1f} s, ratio "
            f"**{r['ratio_runtime_over_literal']:.2f}** (same steps; largest difference of "
            f"the final states {r['max_difference']:.1e}). A new agent's first run, "
            f"compiling: {r['first_run_new_agent_s']:.0f} s; the same agent with other gains "
            f"afterwards: {r['first_run_other_gains_s']:.2f} s."
        )
    if "passes" in c:
        r = c["passes"]
        lines.append(
            f"- Where a step goes (N = 10⁶, scale-free): one derivative pass "
            f"{r['full_derivative_s'] * 1e3:.0f} ms; one Dormand-Prince step "
            f"{r['full_dp_step_s'] * 1e3:.0f} ms on the whole state "
            f"({r['full_rows_per_agent']} rows per agent) and "
            f"{r['network_dp_step_s'] * 1e3:.0f} ms on the network rows "
            f"({r['network_rows_per_agent']}); the per-agent χ over a step of 0.5 "
            f"{r['chi_per_step_s'] * 1e3:.0f} ms."
            + (
                f" The derivative pass with each agent's in-neighbours just before it in "
                f"memory: {r['full_derivative_neighbours_adjacent_s'] * 1e3:.0f} ms (the rest "
                f"of the {r['full_derivative_s'] * 1e3:.0f} ms is waiting on scattered reads)."
                if "full_derivative_neighbours_adjacent_s" in r
                else ""
            )
            + (
                f" A Dormand-Prince step with `threads=2`: "
                f"{r['full_dp_step_s_threads2'] * 1e3:.0f} ms."
                if "full_dp_step_s_threads2" in r
                else ""
            )
        )
    if "jax" in c:
        r = c["jax"]
        for q in r["rows"]:
            line = (
                f"- JAX engine on {r['device']} ({r['device_kind']}), N = {q['N']:.0e}, "
                f"scale-free, rtol 1e-3: **{q['jax_s']:.1f} s** ({q['steps']} steps; first run "
                f"at this size, tracing and compiling, {q['jax_first_s']:.1f} s), final states "
                f"within {q['accuracy_vs_rtol_1e-6']:.1e} of its rtol 1e-6 run"
            )
            if "numba_rk45_s" in q:
                line += (
                    f"; the compiled engine's RK45 in the same run {q['numba_rk45_s']:.1f} s "
                    f"({q['numba_steps']} steps): ratio compiled / JAX "
                    f"**{q['ratio_numba_over_jax']:.2f}**"
                )
            lines.append(line + ".")
    dates = sorted({r["date"] for r in c.values() if "date" in r})
    if len(dates) > 1:
        by = "; ".join(
            f"{d}: {', '.join(k for k, r in c.items() if r.get('date') == d)}" for d in dates
        )
        lines += ["", f"Cases measured on more than one day, same machine ({by})."]
    return "\n".join(lines) + "\n"


def figure(results: dict, out: Path) -> None:
    r = results.get("cases", {}).get("scaling")
    if r is None:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = r["rows"]
    x = np.array([q["edges"] + q["N"] for q in rows])
    y = np.array([q["per_step_s"] for q in rows])
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.loglog(x, y, "o-", label=f"measured (exponent {r['exponent']:.2f})")
    ax.loglog(x, y[0] * x / x[0], "--", color="grey", label="linear")
    ax.set_xlabel("edges + agents")
    ax.set_ylabel("time per step (s)")
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "scaling.png", dpi=120)
    plt.close(fig)


def main(argv: list[str]) -> None:
    if argv[:1] == ["--case"]:
        result = run_case(argv[1])
        result["peak_gib_process"] = _peak_gib()
        print("RESULT " + json.dumps(result))
        return
    only_summary = "--summary" in argv
    argv = [a for a in argv if a != "--summary"]
    out = Path(argv[0]) if argv else Path("benchmarks/results/engine")
    names = [] if only_summary else (argv[1:] or list(CASES))
    out.mkdir(parents=True, exist_ok=True)
    path = out / "results.json"
    results = json.loads(path.read_text()) if path.exists() else {"cases": {}}
    if names:
        results["machine"] = _machine()
    for name in names:
        print(f"[engine] {name} ...", flush=True)
        proc = subprocess.run([sys.executable, __file__, "--case", name], capture_output=True,
                              text=True, check=False)  # fmt: skip
        line = [s for s in proc.stdout.splitlines() if s.startswith("RESULT ")]
        if proc.returncode != 0 or not line:
            print(proc.stdout[-2000:], proc.stderr[-4000:], file=sys.stderr)
            raise SystemExit(f"case {name} failed")
        results["cases"][name] = json.loads(line[-1][7:]) | {"date": time.strftime("%Y-%m-%d")}
        path.write_text(json.dumps(results, indent=2))  # kept after every case
        print(f"[engine] {name}: {results['cases'][name]}", flush=True)
    (out / "summary.md").write_text(summary(results))
    figure(results, out)
    print(summary(results))


if __name__ == "__main__":
    main(sys.argv[1:])
