"""
The paper's examples
====================

Example 1 (double integrator) and Example 2 (mixed agents) of the paper, with the paper's
own gains and partial-state coupling (Protocols 4 and 6), on its 3-agent network. Each
agent starts with entries of size 1-10; only agent 0 sees the exosystem. The runs stop
when the relative synchronization error reaches 1e-3.
"""

import matplotlib.pyplot as plt

import scalesync as ss
from scalesync.plotting import plot_states, plot_sync_error

net = ss.networks.paper_network(1)
print(net)

# %%
# Example 1: the paper's gains are checked against Protocol 4's conditions.
ex1 = ss.example(1)
print(ex1.design().summary())
sim1 = ss.simulate(ex1.design(), net, t_final=5000, until=1e-3, seed=0, progress=False)
print(sim1.summary())
plot_states(sim1, title="Example 1: every state of every agent against the exosystem")
plt.show()

# %%
# Example 2: mixed agents (two double integrators, a single integrator and an oscillator).
ex2 = ss.example(2)
sim2 = ss.simulate(ex2.design(), net, t_final=5000, until=1e-3, seed=0, progress=False)
print(sim2.summary())
plot_sync_error(sim2, title="Example 2: relative synchronization error")
plt.show()
