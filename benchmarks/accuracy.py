"""Global accuracy through the saturation's kinks, and what it costs.

Usage::

    python benchmarks/accuracy.py OUT [--old SRC] [table] [large] [graphs]

``table``: random models of every class (``tests/conftest.random_model``: the class's block
structure, generic B and C, hidden by a similarity transform of condition 10), both
couplings, four seeds each, on random trees and scale-free networks of 5-29 agents, from
initial entries of size 1-10 (the inputs saturate), t in [0, 30]. Error = max |x(30) -
x_ref(30)| over the initial synchronization error, against SciPy's DOP853 at rtol = atol =
1e-12 with the switches located (``ScipyEngine(kinks=True)``). Columns: the compiled
default (multirate, rtol 1e-8), its error estimate over its error, compiled RK45 at rtol
1e-8 (whole-state steps over the kinks), SciPy's DOP853 at 1e-8 (the stand-in for small
loops whose kernel is not compiled yet) and at 1e-13 stepping over the kinks, and, with
``--old SRC`` (a source tree of an earlier version), that version's default, run in a
subprocess in the same session.

``large``: N = 10⁵ (scale-free, Example 1, partial-state), the default against a run at
rtol 1e-11, with the same for ``--old``.

``graphs``: NetworkX's karate club and Les Misérables graphs (both directions, their
weights), root the first node, Example 2's design, ``until=1e-3``: what ``simulate``
picks, and with ``--old`` what that version picked; and the error at t = 100 (over the
initial synchronization error) against the multirate method at rtol 1e-11.

Writes ``OUT/results.json`` and ``OUT/summary.md``.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
KINDS = ("double_integrator", "mixed", "neutrally_stable")
T_FINAL = 30.0


def _cases() -> list[tuple[str, str, int]]:
    return [(k, c, s) for k in KINDS for c in ("full", "partial") for s in range(4)]


def _problem(kind: str, coupling: str, seed: int):
    sys.path.insert(0, str(HERE.parent / "tests"))
    import scalesync as ss
    from conftest import random_model

    A, B, C = random_model(kind, seed, cond=10.0)
    d = ss.design(ss.Agent(A, B, None if coupling == "full" else C), coupling=coupling,
                  kind=kind)  # fmt: skip
    n = 5 + 8 * seed
    net = (ss.networks.random_tree(n, extra_edges=3, seed=seed) if seed % 2 == 0
           else ss.networks.scale_free(n, seed=seed))  # fmt: skip
    return d, net


def _simulate(d, net, seed: int, spec: dict, *, t_final: float = T_FINAL):
    import scalesync as ss

    kw = dict(t_final=t_final, seed=seed, ic_size=(1.0, 10.0), t_eval=[0.0, t_final],
              progress=False)  # fmt: skip
    engine = spec.get("engine", "numba")
    if spec.get("kinks") is not None:
        engine = ss.engines.ScipyEngine(kinks=spec["kinks"])
    for key in ("method", "rtol", "atol", "error_estimate"):
        if key in spec:
            kw[key] = spec[key]
    if "error_estimate" not in spec and "error_estimate" in ss.simulate.__code__.co_varnames:
        kw["error_estimate"] = False
    if engine in ("numba", "auto"):  # compile or load the kernel outside the timings
        ss.simulate(d, net, engine=engine, **(kw | {"t_final": 0.1, "t_eval": [0.0, 0.1]}))
    t0 = time.perf_counter()
    sim = ss.simulate(d, net, engine=engine, **kw)
    wall = time.perf_counter() - t0
    scale = float(np.linalg.norm(sim.x[0] - sim.xr[0], axis=1).max())
    return sim, wall, scale


def worker(task: dict, folder: Path) -> dict:
    """Run ``task["specs"]`` on the table's cases (or the large case); save final states."""
    out: dict = {}
    if task["what"] == "table":
        for kind, coupling, seed in _cases():
            d, net = _problem(kind, coupling, seed)
            for name, spec in task["specs"].items():
                sim, wall, scale = _simulate(d, net, seed, spec)
                key = f"{kind}/{coupling}/{seed}/{name}"
                np.save(folder / (key.replace("/", "__") + ".npy"), sim.x[-1] / scale)
                out[key] = {"steps": sim.stats["n_steps"], "wall_s": wall,
                            "n_kinks": sim.stats.get("n_kinks"),
                            "accuracy": sim.stats.get("accuracy"),
                            "estimate_s": sim.stats.get("estimate_time")}  # fmt: skip
                print(key, out[key], flush=True)
    elif task["what"] == "graphs":
        import networkx as nx

        import scalesync as ss

        d = ss.design(ss.example(2).agent)
        for name, graph in (("karate", nx.karate_club_graph()),
                            ("lesmis", nx.les_miserables_graph())):  # fmt: skip
            net = ss.Network.from_networkx(graph, roots=[next(iter(graph.nodes))])
            kw = dict(t_final=5000.0, until=1e-3, seed=0, progress=False)
            ss.simulate(d, net, **(kw | {"t_final": 0.01}))  # compile or load the kernel
            t0 = time.perf_counter()
            sim = ss.simulate(d, net, **kw)
            wall = time.perf_counter() - t0
            # accuracy: the state at t = 100, from the default and (new only) a reference
            acc = dict(t_final=100.0, seed=0, t_eval=[0.0, 100.0], progress=False,
                       error_estimate=False)  # fmt: skip
            x100 = ss.simulate(d, net, **acc)
            scale = float(np.linalg.norm(x100.x[0] - x100.xr[0], axis=1).max())
            np.save(folder / f"graphs__{name}__{task['label']}.npy", x100.x[-1] / scale)
            if task["label"] == "new":
                ref = ss.simulate(d, net, **(acc | {"method": "MR", "rtol": 1e-11}))
                np.save(folder / f"graphs__{name}__reference.npy", ref.x[-1] / scale)
            out[f"graphs/{name}/{task['label']}"] = {
                "wall_s": wall, "run_s": sim.stats["wall_time"], "steps": sim.stats["n_steps"],
                "method": sim.settings["method"], "t_sync": float(sim.t[-1]),
                "status": sim.status, "accuracy": sim.stats.get("accuracy"),
                "estimate_s": sim.stats.get("estimate_time"),
            }  # fmt: skip
            print(name, out[f"graphs/{name}/{task['label']}"], flush=True)
    else:
        import scalesync as ss

        net = ss.networks.scale_free(10**5, m=2, seed=1)
        d = ss.design(ss.example(1).agent, coupling="partial")
        for name, spec in task["specs"].items():
            sim, wall, scale = _simulate(d, net, 3, spec)
            np.save(folder / f"large__{name}.npy", sim.x[-1] / scale)
            out[f"large/{name}"] = {"steps": sim.stats["n_steps"], "wall_s": wall,
                                    "run_s": sim.stats["wall_time"],
                                    "accuracy": sim.stats.get("accuracy"),
                                    "estimate_s": sim.stats.get("estimate_time")}  # fmt: skip
            print(name, out[f"large/{name}"], flush=True)
    return out


def _spawn(task: dict, folder: Path, src: Path | None) -> dict:
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = str(src / "src")
        env["SCALESYNC_CACHE_DIR"] = str(folder / "old-kernels")
    spec = folder / f"task-{task['what']}-{'old' if src else 'new'}.json"
    spec.write_text(json.dumps(task))
    subprocess.run([sys.executable, __file__, "--worker", str(spec), str(folder)], env=env,
                   check=True)  # fmt: skip
    return json.loads((spec.with_suffix(".out.json")).read_text())


NEW_TABLE = {
    "reference": {"kinks": True, "method": "DOP853", "rtol": 1e-12, "atol": 1e-12},
    "default": {"error_estimate": True},
    "rk45": {"method": "RK45", "rtol": 1e-8},
    "dop853": {"kinks": "auto", "method": "DOP853", "rtol": 1e-8},
    "dop853_over": {"kinks": False, "method": "DOP853", "rtol": 1e-13, "atol": 1e-13},
}
NEW_LARGE = {"default": {"error_estimate": True}, "reference": {"method": "MR", "rtol": 1e-11}}


def main(argv: list[str]) -> None:
    out = Path(argv[0])
    rest = argv[1:]
    old = None
    if "--old" in rest:
        i = rest.index("--old")
        old = Path(rest[i + 1]).resolve()
        rest = rest[:i] + rest[i + 2 :]
    what = rest or ["table", "large"]
    out.mkdir(parents=True, exist_ok=True)
    results: dict = {"machine": f"{platform.machine()}, {os.cpu_count()} cores, "
                     f"{platform.platform()}; Python {platform.python_version()}",
                     "date": time.strftime("%Y-%m-%d"),
                     "old": str(old) if old else None}  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for w in what:
            results[f"{w}_date"] = results["date"]
            if w == "graphs":
                new = _spawn({"what": w, "label": "new"}, folder, None)
                olds = _spawn({"what": w, "label": "old"}, folder, old) if old else {}
                results[w] = new | olds
                for key, v in results[w].items():  # error at t = 100 against the reference
                    _, name, label = key.split("/")
                    ref = np.load(folder / f"graphs__{name}__reference.npy")
                    x = np.load(folder / f"graphs__{name}__{label}.npy")
                    v["error_t100"] = float(np.abs(x - ref).max())
                continue
            specs = NEW_TABLE if w == "table" else NEW_LARGE
            new = _spawn({"what": w, "specs": specs}, folder, None)
            olds = _spawn({"what": w, "specs": {"old": {}}}, folder, old) if old else {}
            results[w] = _compare(w, new | olds, folder)
    prev = out / "results.json"
    merged = json.loads(prev.read_text()) if prev.is_file() else {}
    merged |= results
    prev.write_text(json.dumps(merged, indent=1))
    (out / "summary.md").write_text(_summary(merged))
    print((out / "summary.md").read_text())


def _compare(what: str, runs: dict, folder: Path) -> dict:
    """Errors against the reference, per case and per configuration."""
    table: dict = {}
    keys = {k.rsplit("/", 1)[0] for k in runs}
    for case in sorted(keys):
        ref = np.load(folder / (f"{case}/reference".replace("/", "__") + ".npy"))
        row = {}
        for k, v in runs.items():
            if k.rsplit("/", 1)[0] != case or k.endswith("/reference"):
                continue
            x = np.load(folder / (k.replace("/", "__") + ".npy"))
            name = k.rsplit("/", 1)[1]
            err = float(np.abs(x - ref).max())
            row[name] = v | {"error": err}
        row["reference"] = runs[f"{case}/reference"]
        table[case] = row
    return table


def _summary(res: dict) -> str:
    lines = ["# Accuracy through the saturation's kinks", "",
             f"Machine: {res['machine']}. Each part: its date of measurement.", ""]  # fmt: skip
    for part in ("table", "large", "graphs"):
        if part in res:
            lines.append(f"- `{part}`: {res.get(f'{part}_date', res['date'])}")
    lines.append("")
    if "table" in res:
        t = res["table"]
        cols = [("old", "earlier default (MR, rtol 1e-8, kinks stepped over)"),
                ("default", "default now (MR, rtol 1e-8, switches located)"),
                ("rk45", "compiled RK45, rtol 1e-8"), ("dop853", "SciPy DOP853, 1e-8, located"),
                ("dop853_over", "DOP853 at 1e-13 over the kinks")]  # fmt: skip
        cols = [c for c in cols if any(c[0] in row for row in t.values())]
        lines += ["| model, coupling (worst of 4) | " + " | ".join(c[1] for c in cols)
                  + " | estimate / error |", "|---" * (len(cols) + 2) + "|"]  # fmt: skip
        for kind in KINDS:
            for coupling in ("full", "partial"):
                rows = [r for c, r in t.items() if c.startswith(f"{kind}/{coupling}/")]
                cells = [f"{max(r[c]['error'] for r in rows):.1e}" for c, _ in cols]
                ratios = [r["default"]["accuracy"] / r["default"]["error"] for r in rows
                          if r["default"]["error"] > 1e-9]  # fmt: skip
                span = f"{min(ratios):.1f}-{max(ratios):.1f}" if ratios else "—"
                lines.append(f"| {kind.replace('_', ' ')}, {coupling} | " + " | ".join(cells)
                             + f" | {span} |")  # fmt: skip
        steps = {c: sum(r[c]["steps"] for r in t.values()) for c, _ in cols}
        walls = {c: sum(r[c]["wall_s"] for r in t.values()) for c, _ in cols}
        est = sum(r["default"]["estimate_s"] or 0.0 for r in t.values())
        lines += ["", "Cost over the 24 runs (steps; simulation seconds, kernels warm): "
                  + "; ".join(f"{c}: {steps[c]} steps, {walls[c]:.2f} s" for c, _ in cols)
                  + f"; the default's error estimates {est:.2f} s.", ""]  # fmt: skip
    if "graphs" in res:
        g = res["graphs"]
        lines.append(
            "Real weighted graphs, Example 2's design, `until=1e-3`, what `simulate` "
            "picks (seed 0; times include the error estimate where there is one):"
        )
        for name, label in (
            ("karate", "Zachary's karate club (34 agents)"),
            ("lesmis", "Les Misérables (77 agents, weights to 31)"),
        ):
            cells = []
            for which in ("old", "new"):
                v = g.get(f"graphs/{name}/{which}")
                if v is not None:
                    est = "" if v.get("accuracy") is None else f", estimate {v['accuracy']:.1e}"
                    if "error_t100" in v:
                        est += f"; error at t = 100 {v['error_t100']:.1e}"
                    cells.append(f"{which}: {v['method']} {v['wall_s']:.1f} s ({v['run_s']:.1f} s "
                                 f"run, {v['steps']} steps), synchronized at t = "
                                 f"{v['t_sync']:.1f}{est}")  # fmt: skip
            lines.append(f"- {label}: " + "; ".join(cells))
        lines.append("")
    if "large" in res:
        r = res["large"]["large"]
        lines.append("N = 10⁵ (scale-free, Example 1, partial-state), t in [0, 30], against "
                     f"the multirate method at rtol 1e-11 ({r['reference']['run_s']:.1f} s, "
                     f"{r['reference']['steps']} steps):")  # fmt: skip
        for name in ("old", "default"):
            if name in r:
                v = r[name]
                est = (
                    ""
                    if v.get("accuracy") is None
                    else (f", estimate {v['accuracy']:.1e} in {v['estimate_s']:.1f} s")
                )
                lines.append(f"- {name}: {v['run_s']:.1f} s, {v['steps']} steps, error "
                             f"{v['error']:.1e}{est}")  # fmt: skip
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    if sys.argv[1] == "--worker":
        task_file, folder = Path(sys.argv[2]), Path(sys.argv[3])
        result = worker(json.loads(task_file.read_text()), folder)
        task_file.with_suffix(".out.json").write_text(json.dumps(result))
    else:
        main(sys.argv[1:])
