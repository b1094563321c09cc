"""Shared helpers: the paper's examples, representative agents of every class, disguises."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import settings
from scipy import linalg

import scalesync as ss

# Property tests are deterministic: the same examples on every machine and every run.
settings.register_profile("scalesync", derandomize=True, deadline=None, print_blob=True)
settings.load_profile("scalesync")


def hide(A, B, C, *, cond: float, seed: int):
    """Disguise ``(A, B, C)`` by a random similarity transform of condition number ``cond``."""
    rng = np.random.default_rng(seed)
    n = np.asarray(A).shape[0]
    U, _ = np.linalg.qr(rng.standard_normal((n, n)))
    V, _ = np.linalg.qr(rng.standard_normal((n, n)))
    T = U @ np.diag(np.logspace(0, np.log10(cond), n)) @ V.T
    Ti = np.linalg.inv(T)
    return T @ np.asarray(A) @ Ti, T @ np.asarray(B), np.asarray(C) @ Ti


def neutral_model():
    """An oscillator plus a defective asymptotically stable pair (Assumption 1)."""
    A = np.array([[0, 1, 0, 0], [-1, 0, 0, 0], [0, 0, -1, 1], [0, 0, 0, -1.0]])
    B = np.array([[0.0], [1.0], [0.0], [1.0]])
    C = np.array([[1.0, 0.0, 1.0, 0.0]])
    return A, B, C


def double_integrator_model(m: int = 1):
    Z, I = np.zeros((m, m)), np.eye(m)
    A = np.block([[Z, I], [Z, Z]])
    B = np.vstack([Z, I])
    C = np.hstack([I, Z])
    return A, B, C


def _oscillators(rng: np.random.Generator, count: int) -> list[np.ndarray]:
    """``count`` 2×2 rotation generators with distinct frequencies in [0.3, 3]."""
    omegas = 0.3 + 2.7 * (np.arange(count) + rng.uniform(0.1, 0.9, count)) / max(count, 1)
    return [np.array([[0.0, w], [-w, 0.0]]) for w in rng.permutation(omegas)]


def random_model(kind: str, seed: int, *, cond: float = 30.0):
    """A random ``(A, B, C)`` of class ``kind``: the class's block structure with random
    sizes and frequencies, generic (Gaussian) B and C, hidden by a random similarity
    transform of condition number ``cond``.

    * ``"neutrally_stable"``: 1-2 oscillators, 0-m integrator modes, 0-2 stable modes;
    * ``"double_integrator"``: ``[[0, I_m], [0, 0]]`` with m = 1 or 2;
    * ``"mixed"``: q double-integrator pairs, m - q single integrators (m inputs, q <= m)
      and 0-2 oscillators.

    Outputs: p = m or m + 1 rows (generic C observes every mode then).
    """
    rng = np.random.default_rng(seed)
    m = int(rng.integers(1, 3))
    if kind == "neutrally_stable":
        blocks = _oscillators(rng, int(rng.integers(1, 3)))
        blocks += [np.zeros((1, 1))] * int(rng.integers(0, m + 1))
        stable = int(rng.integers(0, 3))
        if stable == 2:
            a = rng.uniform(0.5, 2.0)
            blocks.append(np.array([[-a, 1.0], [0.0, -a]]))  # defective, stable
        elif stable == 1:
            blocks.append(np.array([[-rng.uniform(0.5, 2.0)]]))
    elif kind == "double_integrator":
        blocks = [np.block([[np.zeros((m, m)), np.eye(m)], [np.zeros((m, 2 * m))]])]
    elif kind == "mixed":
        q = int(rng.integers(0, m + 1))
        blocks = [np.array([[0.0, 1.0], [0.0, 0.0]])] * q + [np.zeros((1, 1))] * (m - q)
        blocks += _oscillators(rng, int(rng.integers(0, 3)))
    else:
        raise ValueError(kind)
    A = linalg.block_diag(*blocks)
    n = A.shape[0]
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((m + int(rng.integers(0, 2)), n))
    return hide(A, B, C, cond=cond, seed=seed + 10_000)


#: The smallest real campaign: the paper's Example 1 gains on one 4-agent random tree.
def random_design(kind: str, coupling: str, seed: int, *, cond: float = 10.0) -> ss.Design:
    """The designed protocol of a random model of ``kind`` (hidden with condition ``cond``),
    full-state (``C = I``) or partial-state coupling."""
    A, B, C = random_model(kind, seed, cond=cond)
    agent = ss.Agent(A, B, None if coupling == "full" else C)
    return ss.design(agent, coupling=coupling, kind=kind)


TINY_CAMPAIGN = """\
[campaign]
name = "tiny"
seed = 3
[agent]
example = 1
[design]
gains = "paper"
[sweep]
families = ["random_tree"]
sizes = [4]
seeds = 1
ic_magnitudes = [1]
rho = [1.0]
[simulation]
t_final = 2000.0
tol = 1e-2
"""


#: One agent model of each class, partial-state outputs.
MODELS = {
    "neutrally_stable": neutral_model(),
    "double_integrator": double_integrator_model(1),
    "mixed": (ss.example(2).agent.A, ss.example(2).agent.B, ss.example(2).agent.C),
}

#: (protocol number, kind, coupling) for all six protocols.
ALL_PROTOCOLS = [(s.number, s.kind, s.coupling) for s in ss.PROTOCOLS.values()]


def agent_for(kind: str, coupling: str) -> ss.Agent:
    A, B, C = MODELS[kind]
    return ss.Agent(A, B, None if coupling == "full" else C)


@pytest.fixture(scope="session")
def designs() -> dict[int, ss.Design]:
    """A default design of every protocol (designed once per session)."""
    return {
        number: ss.design(agent_for(kind, coupling), coupling=coupling)
        for number, kind, coupling in ALL_PROTOCOLS
    }


def hold_maps(A: np.ndarray, B: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """``exp(A τ)`` and ``∫_0^τ exp(A s) ds B`` (a held input's map), from SciPy's expm of
    the block matrix ``[[A, B], [0, 0]] τ``."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = linalg.expm(M * tau)
    return E[:n, :n], E[:n, n:]


def lifted_loop(design: ss.Design, net: ss.Network, h: float) -> np.ndarray:
    """The linear-regime sampled loop over one period: z[k+1] = M z[k] with z the agents'
    (x - x_r, x_c), built from the exported discrete controllers."""
    A, B, C = design.agent.A, design.agent.B, design.agent.C
    N, n = net.n_agents, design.agent.n
    ctrl = [design.controller(root=bool(net.iota[i])).discretize(h) for i in range(N)]
    nc = ctrl[0].n_c
    P, G = hold_maps(A, B, h)
    Lbar = net.expanded_laplacian().toarray()
    L = Lbar - np.diag(net.iota)
    w = n + nc
    M = np.zeros((N * w, N * w))
    for i, c in enumerate(ctrl):
        xi_of = c.H_c + c.E_c @ c.F_c  # ξ = (H_c + E_c F_c) x_c without saturation
        r = slice(i * w, i * w + n)
        rc = slice(i * w + n, (i + 1) * w)
        M[r, r] = P
        M[r, rc] = G @ c.F_c
        M[rc, rc] += c.A_d + c.B_d @ c.F_c
        for j in range(N):
            M[rc, j * w : j * w + n] += Lbar[i, j] * c.C_d @ C
            M[rc, j * w + n : (j + 1) * w] += L[i, j] * c.D_d @ xi_of
    return M


def delayed_loop(design: ss.Design, net: ss.Network, kind: str) -> tuple[np.ndarray, ...]:
    """The linear-regime loop with a uniform ``kind`` delay (``"input"`` or
    ``"communication"``): ``z' = A0 z + A1 z(t - τ)`` with z the agents' (x - x_r, x_c),
    built agent by agent from the continuous controllers."""
    A, B, C = design.agent.A, design.agent.B, design.agent.C
    N, n = net.n_agents, design.agent.n
    ctrl = [design.controller(root=bool(net.iota[i])) for i in range(N)]
    w = n + ctrl[0].n_c
    Lbar = net.expanded_laplacian().toarray()
    L = Lbar - np.diag(net.iota)
    A0, A1 = np.zeros((N * w, N * w)), np.zeros((N * w, N * w))
    feed = A1 if kind == "input" else A0  # the input B σ(u), late at the actuator
    msg = A1 if kind == "communication" else A0  # Σ_j a_ij (·_i - ·_j), late on the links
    for i, c in enumerate(ctrl):
        xi_of = c.H_c + c.E_c @ c.F_c
        r, rc = slice(i * w, i * w + n), slice(i * w + n, (i + 1) * w)
        A0[r, r] = A
        feed[r, rc] = B @ c.F_c
        A0[rc, rc] += c.A_c + c.B_c @ c.F_c
        A0[rc, r] += net.iota[i] * c.C_c @ C
        for j in range(N):
            msg[rc, j * w : j * w + n] += L[i, j] * c.C_c @ C
            msg[rc, j * w + n : (j + 1) * w] += L[i, j] * c.D_c @ xi_of
    return A0, A1


def rel_dev(a: ss.Simulation, b: ss.Simulation) -> float:
    """Largest state deviation over the records, relative to the initial sync error."""
    scale = np.linalg.norm(b.x[0] - b.xr[0], axis=1).max()
    return float(np.abs(a.x - b.x).max() / scale)


#: Record times of the saturated comparison runs.
SATURATED_T = np.linspace(0.0, 40.0, 9)
_SATURATED: dict[int, tuple[ss.Network, dict, ss.Simulation]] = {}


def saturated_case(d: ss.Design, number: int) -> tuple[ss.Network, dict, ss.Simulation]:
    """Protocol ``number`` on a 12-agent tree from entries of size 5-20 (its inputs
    saturate): the network, the simulation options and SciPy's DOP853 at rtol 1e-12 (the
    reference every engine is checked against; computed once per session)."""
    if number not in _SATURATED:
        net = ss.networks.random_tree(12, extra_edges=6, seed=number)
        kw = dict(t_final=40.0, seed=number, ic_size=(5.0, 20.0), t_eval=SATURATED_T,
                  progress=False, error_estimate=False)  # fmt: skip
        ref = ss.simulate(d, net, engine="scipy", method="DOP853", rtol=1e-12, **kw)
        assert np.max(np.abs(ref.u)) > 1.0  # saturation is active
        _SATURATED[number] = (net, kw, ref)
    return _SATURATED[number]


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Under pytest-xdist (``make test``: ``-n auto --dist loadgroup``) the tests that use
    the session's ``designs`` go to one worker: they compile the same kernels, which that
    worker then compiles once."""
    for item in items:
        if "designs" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.xdist_group("designs"))
