"""
python-control interop
======================

Export each agent's controller as a python-control system with the paper's signal names,
wire the paper's 3-agent network with ``control.interconnect`` (the agents with their
saturated inputs, the controllers, the exosystem and the network sums), simulate it with
python-control's own solver, and compare with ``ss.simulate``. Needs the extra
``control``.
"""

import control as ct
import matplotlib.pyplot as plt
import numpy as np

import scalesync as ss

design = ss.example(1).design()
net = ss.networks.paper_network(1)
A, B, C = design.agent.A, design.agent.B, design.agent.C
n, m, p = A.shape[0], B.shape[1], C.shape[0]
N = net.n_agents
Lbar = net.expanded_laplacian().toarray()
adj = net.adjacency.toarray()

# %%
# The exported controller of a root agent:
print(design.controller(root=True).to_control())

# %%
# Agents with saturated inputs, controllers, and the exosystem.
agents = [
    ct.nlsys(
        lambda t, x, u, params: A @ x + B @ ss.saturate(u),
        lambda t, x, u, params: C @ x,
        states=n, inputs=["u[0]"], outputs=["y[0]"], name=f"agent{i}",
    )
    for i in range(N)
]  # fmt: skip
controllers = [
    design.controller(root=i in net.roots).to_control(name=f"ctrl{i}") for i in range(N)
]
exo = ct.nlsys(lambda t, x, u, params: A @ x, lambda t, x, u, params: C @ x,
               states=n, inputs=0, outputs=["y[0]"], name="exo")  # fmt: skip

# %%
# The network: ζ̄_i = Σ_j ℓ̄_ij (y_j − y_r) and ζ̂_i = Σ_j a_ij (ξ_i − ξ_j).
q = controllers[0].ninputs - p
connections = []
for i in range(N):
    connections.append([f"agent{i}.u[0]", f"ctrl{i}.u[0]"])
    zeta_bar = [(f"agent{j}", "y[0]", Lbar[i, j]) for j in range(N) if Lbar[i, j]]
    connections.append([f"ctrl{i}.zeta_bar[0]", *zeta_bar, ("exo", "y[0]", -Lbar[i].sum())])
    for k in range(q):
        zeta_hat = [(f"ctrl{j}", f"xi[{k}]", -adj[i, j]) for j in range(N) if adj[i, j]]
        connections.append(
            [f"ctrl{i}.zeta_hat[{k}]", (f"ctrl{i}", f"xi[{k}]", adj[i].sum()), *zeta_hat]
        )
loop = ct.interconnect([*agents, *controllers, exo], connections=connections, inplist=[],
                       outlist=[], check_unused=False, name="network")  # fmt: skip

# %%
# The same initial states in both simulators.
t = np.linspace(0.0, 20.0, 201)
sim = ss.simulate(design, net, t_final=20.0, t_eval=t, seed=3, engine="scipy",
                  method="DOP853", rtol=1e-10, progress=False)  # fmt: skip
X0 = np.concatenate([*sim.x[0], *sim.controller[0], sim.xr[0]])
resp = ct.input_output_response(loop, t, 0, X0, solve_ivp_method="DOP853",
                                solve_ivp_kwargs={"rtol": 1e-10, "atol": 1e-12})  # fmt: skip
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
