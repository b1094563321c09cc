"""
python-control interop
======================

Take an agent from python-control, export each agent's controller as a python-control
system with the paper's signal names, build the paper's 3-agent network with
``control.interconnect`` (the agents with their saturated inputs, the controllers, the
exosystem and the network sums), simulate it with python-control's own solver, and compare
with ``ss.simulate``. Needs the extra ``control``.
"""

import control as ct
import matplotlib.pyplot as plt
import numpy as np

import scalesync as ss

# %%
# An agent from a python-control model (Example 1's double integrator).
agent = ss.Agent.from_control(ct.ss([[0, 1], [0, 0]], [[0], [1]], [[1, 0]], 0))
print(agent)
design = ss.example(1).design()  # the paper's gains for this agent

# %%
# The exported controller of a root agent: inputs ζ̄ and ζ̂, outputs u, σ(u) and ξ,
# with its own saturation inside.
print(design.controller(root=True).to_control())

# %%
# The whole network, built from N such controllers by ``control.interconnect``.
net = ss.networks.paper_network(1)
loop = ss.ClosedLoop(design, net).to_control()
print(loop.nstates, "states:", loop.state_labels[:4], "...")

# %%
# The same initial states in both simulators.
t = np.linspace(0.0, 20.0, 201)
sim = ss.simulate(design, net, t_final=20.0, t_eval=t, seed=3, engine="scipy",
                  method="DOP853", rtol=1e-10, progress=False)  # fmt: skip
X0 = np.concatenate([*sim.x[0], *sim.controller[0], sim.xr[0]])
resp = ct.input_output_response(loop, t, 0, X0, solve_ivp_method="DOP853",
                                solve_ivp_kwargs={"rtol": 1e-10, "atol": 1e-12})  # fmt: skip
N, n = net.n_agents, design.agent.n
x_ct = resp.states[: N * n].T.reshape(-1, N, n)
E0 = np.linalg.norm(sim.x[0] - sim.xr[0], axis=1).max()
print(f"largest difference: {np.abs(x_ct - sim.x).max() / E0:.2e} of the initial error")

fig, ax = plt.subplots()
for i in range(N):
    ax.plot(t, sim.x[:, i, 0], color=f"C{i}", label=f"agent {i} (scalesync)")
    ax.plot(t[::10], x_ct[::10, i, 0], "o", color=f"C{i}", mfc="none")
ax.plot(t, sim.xr[:, 0], "k--", label="exosystem")
ax.set_xlabel("t")
ax.set_ylabel("position (circles: python-control)")
ax.legend()
plt.show()
