"""The paper's numerical examples: agent models, gains and networks.

``example(1)``: double integrator, ``C = [1, 0]``, Protocol 4 with ``F = [1; 2]``,
``K = [-10, -2]``, ``ρ = 1``.
``example(2)``: the mixed agent with two double integrators, a single integrator and an
oscillator (n = 7, m = 3, p = 4), Protocol 6 with the paper's ``F`` and ``K``
(``Γ_x = I``, ``P_d = I``), ``ρ = 1``.
Both are run on :func:`scalesync.networks.paper_network` 1 (3 agents) and 2 (10 agents).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._agent import Agent
from ._design import Design, design
from ._design._checks import Matrix

__all__ = ["PaperExample", "example"]


@dataclass(frozen=True)
class PaperExample:
    """One of the paper's examples: the agent and the gains the paper prints."""

    number: int
    agent: Agent
    gains: dict[str, Matrix]
    rho: float = 1.0

    def design(self) -> Design:
        """The paper's protocol with the paper's gains (checked like any other)."""
        g = self.gains
        return design(
            self.agent,
            coupling="partial",
            rho=self.rho,
            K=g.get("K"),
            Gamma_x=g.get("Gamma_x"),
            P_d=g.get("P_d"),
            F=g.get("F"),
        )


def _example1() -> PaperExample:
    A = [[0.0, 1.0], [0.0, 0.0]]
    B = [[0.0], [1.0]]
    C = [[1.0, 0.0]]
    gains = {"F": np.array([[1.0], [2.0]]), "K": np.array([[-10.0, -2.0]])}
    return PaperExample(1, Agent(A, B, C), gains)


def _example2() -> PaperExample:
    A = np.zeros((7, 7))
    A[0, 2] = A[1, 3] = A[5, 6] = 1.0
    A[6, 5] = -1.0
    B = np.array(
        [[0, 1, 3], [0, 0, 5], [1, 2, 4], [0, 1, 6], [0, 0, 1], [1, 1, 0], [1, 0, 1]], dtype=float
    )
    C = np.array(
        [
            [1, 1, 1, 1, 1, 1, 1],
            [1, 0, 0, 0, 0, 0, 0],
            [0, 0, 0, 0, 0, 0, 1],
            [0, 0, 1, 1, 1, 1, 1],
        ],
        dtype=float,
    )
    F = np.array(
        [
            [0.55, 6.81, 0.73, -0.42],
            [7.97, -7.41, 1.30, -8.30],
            [0.57, 10.0, 2.97, 0.37],
            [11.14, -10.32, 5.06, -11.24],
            [-5.92, -0.92, 3.66, 7.89],
            [-7.01, 1.98, -14.49, 8.53],
            [1.35, -0.27, 8.48, -1.52],
        ]
    )
    K = np.array(
        [
            [-1, 0, -4, 6, -22, -1, 1],
            [-2, -1, -3, -2, 18, 0, 1],
            [-4, -6, -5, -3, -61, -1, 0],
        ],
        dtype=float,
    )
    gains = {"F": F, "K": K, "Gamma_x": np.eye(7), "P_d": np.eye(2)}
    return PaperExample(2, Agent(A, B, C), gains)


def example(number: int) -> PaperExample:
    """The paper's Example 1 or 2.

    Examples
    --------
    >>> import scalesync as ss
    >>> ex = ss.example(1)
    >>> ex.agent.kind, ex.design().protocol.number
    ('double_integrator', 4)
    """
    if number == 1:
        return _example1()
    if number == 2:
        return _example2()
    raise ValueError(f"the paper has Examples 1 and 2; got {number!r}")
