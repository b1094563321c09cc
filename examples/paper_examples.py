"""The paper's two examples: classify each agent, design its protocol, print everything.

Run with ``make demo`` (or ``python examples/paper_examples.py``).
"""

from __future__ import annotations

import scalesync as ss


def main() -> None:
    for number in (1, 2):
        ex = ss.example(number)
        print(f"=== Example {number}: {ex.agent} ===")
        print(ex.agent.report.summary())
        print("\n--- the paper's gains ---")
        print(ex.design().summary())
        print("\n--- scalesync's default design ---")
        default = ss.design(ex.agent)
        print(default.summary())
        print("\n--- per-agent controller (root agent), general form of Problem 1 ---")
        ctrl = default.controller(root=True)
        print(f"state {ctrl.state}, sends {ctrl.exchanged}, n_c = {ctrl.n_c}")
        for net_number in (1, 2):
            net = ss.networks.paper_network(net_number)
            lam = net.eigenvalues()
            print(f"{net.name}: {net}, min Re λ(L̄) = {lam.real.min():.4f}")
        print()


if __name__ == "__main__":
    main()
