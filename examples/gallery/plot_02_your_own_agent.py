"""
Your own agent model
====================

Describe an agent by its matrices, learn its class (or exactly why it is in none), design
the protocol, and check scale-freeness: one design, networks of several sizes.
"""

import matplotlib.pyplot as plt
import numpy as np

import scalesync as ss

# %%
# A neutrally stable agent: an oscillator at frequency 2, an integrator, and a stable mode.
A = np.array(
    [
        [0.0, 2.0, 0.0, 0.0],
        [-2.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, -1.0],
    ]
)
B = np.array([[0.0, 1.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
C = np.array([[1.0, 0.0, 1.0, 0.0], [0.0, 0.0, 1.0, 1.0]])
report = ss.classify(A, B, C)
print(report.summary())

# %%
# A model in no class says which condition fails, with the numbers behind it.
print(ss.classify([[0.0, 1.0], [0.0, 1e-6]], [[0.0], [1.0]], [[1.0, 0.0]]).summary())

# %%
# The design (Protocol 2) and its checks; the gains never see the network.
design = ss.design(ss.Agent(A, B, C), coupling="partial")
print(design.summary())

# %%
# One design on random trees of 10, 100 and 1000 agents.
fig, ax = plt.subplots()
for n_agents in (10, 100, 1000):
    net = ss.networks.random_tree(n_agents, extra_edges=n_agents // 2, seed=1)
    sim = ss.simulate(design, net, t_final=400, until=1e-3, seed=2, ic_size=(0.1, 1.0),
                      progress=False)  # fmt: skip
    ax.semilogy(sim.t, sim.sync_error(relative=True), label=f"N = {n_agents}")
    print(f"N = {n_agents}: {sim.status} at t = {sim.t[-1]:.4g}")
ax.set_xlabel("t")
ax.set_ylabel("relative synchronization error")
ax.legend()
plt.show()
