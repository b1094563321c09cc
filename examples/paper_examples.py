"""The paper's numerical results: Examples 1 and 2 on its 3- and 10-agent networks.

For each example this prints the agent's classification, the paper's protocol (its own
gains, checked) and scalesync's default design; then it simulates the four runs of the
paper (its gains, ρ = 1, initial entries ±U(1, 10), seed 0, until the relative
synchronization error is 1e-3) and writes, for each, the figures the paper draws (every
state of every agent against the exosystem's), the synchronization error on a log scale,
the saturated inputs, an HDF5 file, a CSV file and a summary into ``output/paper/``.

Run with ``make demo`` (or ``python examples/paper_examples.py [OUTPUT_DIR]``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import scalesync as ss
from scalesync.plotting import save_figures


def run(out: Path) -> list[ss.Simulation]:
    sims = []
    for number in (1, 2):
        ex = ss.example(number)
        print(f"=== Example {number}: {ex.agent} ===")
        print(ex.agent.report.summary())
        print("\n--- the paper's protocol and gains ---")
        print(ex.design().summary())
        print("\n--- scalesync's default design ---")
        print(ss.design(ex.agent).summary())
        print()
        for net_number, agents in ((1, 3), (2, 10)):
            net = ss.networks.paper_network(net_number)
            sim = ss.simulate(
                ex.design(), net, t_final=5000.0, until=1e-3, seed=0, ic_size=(1.0, 10.0)
            )
            prefix = f"example{number}_{agents}agents_"
            out.mkdir(parents=True, exist_ok=True)
            sim.save(out / f"{prefix}simulation.h5")
            sim.to_csv(out / f"{prefix}simulation.csv")
            save_figures(sim, out, prefix=prefix)
            print(sim.summary())
            sims.append(sim)
        print()
    print(f"figures and data written to {out.resolve()}")
    return sims


if __name__ == "__main__":
    run(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("output/paper"))
