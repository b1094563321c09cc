"""Protocols 3 and 4: double-integrator agents, ``u = ρ K Γ_x χ`` with ``K = [K1 K2]``.

``Γ_x = [AB, B]⁻¹`` brings a (possibly disguised) double integrator into the normal form
``[[0, I], [0, 0]]``, ``[0; I]`` (for the normal form itself ``Γ_x = I``). The paper asks
``K1`` and ``K2`` negative definite; since ``P_d = -K1`` is a Lyapunov weight, ``K1`` must be
symmetric, while ``K2`` only needs ``K2 + K2ᵀ < 0``.

The default is ``K1 = -ω² I``, ``K2 = -2ω I`` with ``ω = 1``: each channel of the
linear-regime loop is critically damped with a double pole at ``-ω`` (decay rate 1, no
overshoot-driven oscillation once the input leaves saturation).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._agent import Agent
from .._classify import Check
from ._checks import Matrix, check_negative_definite, check_small, check_symmetric
from ._protocol import Designer
from ._structure import double_integrator_form

__all__ = ["DoubleIntegratorDesigner", "check_K_double", "design_K_double"]


def design_K_double(m: int, *, omega: float = 1.0) -> Matrix:
    """Return the default ``K = [-ω² I_m, -2ω I_m]`` in normal-form coordinates."""
    return np.hstack([-(omega**2) * np.eye(m), -2.0 * omega * np.eye(m)])


def check_K_double(K: Matrix, m: int) -> list[Check]:
    """``K1`` symmetric negative definite and ``K2 + K2ᵀ < 0``."""
    K1, K2 = K[:, :m], K[:, m:]
    return [
        check_symmetric("K1", K1),
        check_negative_definite("K1", K1),
        check_negative_definite("K2", K2, what="(K2 + K2ᵀ)/2"),
    ]


def _normal_form(m: int) -> tuple[Matrix, Matrix]:
    Z, I = np.zeros((m, m)), np.eye(m)
    return np.block([[Z, I], [Z, Z]]), np.vstack([Z, I])


class DoubleIntegratorDesigner(Designer):
    """Designer of Protocols 3 and 4."""

    kind = "double_integrator"
    gain_names = ("K", "Gamma_x", "P_d")

    def _design(
        self, agent: Agent, supplied: dict[str, Matrix], options: dict[str, Any]
    ) -> tuple[dict[str, Matrix], dict[str, str]]:
        how: dict[str, str] = {}
        if "Gamma_x" in supplied:
            Gamma = supplied["Gamma_x"]
            how["Gamma_x"] = "supplied"
        else:
            Gamma = double_integrator_form(agent.A, agent.B)
            how["Gamma_x"] = "[AB, B]⁻¹ (the identity for the normal form)"
        if "K" in supplied:
            K = supplied["K"]
            how["K"] = "supplied"
        else:
            K = design_K_double(agent.m)
            how["K"] = "K1 = -I, K2 = -2I: critically damped, double pole at -1 per channel"
        P_d = supplied.get("P_d", -K[:, : agent.m])
        how["P_d"] = "supplied" if "P_d" in supplied else "-K1"
        return {"K": K, "Gamma_x": Gamma, "P_d": P_d}, how

    tuning_names = ("a", "b")

    def tuning_start(self, base: Any) -> dict[str, float]:
        K, m = base.gains.K, base.agent.m
        return {
            "a": float(-np.mean(np.diag(K[:, :m]))) * base.rho,
            "b": float(-np.mean(np.diag(K[:, m:]))) * base.rho,
        }

    def tuning_gains(self, base: Any, values: dict[str, float]) -> dict[str, Any]:
        """``K = [-a I, -b I]`` (with ``ρ = 1``), the same ``Γ_x``."""
        m = base.agent.m
        K = np.hstack([-values["a"] * np.eye(m), -values["b"] * np.eye(m)])
        return {"K": K, "Gamma_x": base.gains.Gamma_x, "rho": 1.0}

    def check(self, agent: Agent, gains: dict[str, Matrix]) -> list[Check]:
        m = agent.m
        Gamma, K, P_d = gains["Gamma_x"], gains["K"], gains["P_d"]
        A_n, B_n = _normal_form(m)
        cond = float(np.linalg.cond(Gamma))
        scale = max(1.0, float(np.linalg.norm(agent.A, 2))) * cond
        return [
            check_small(
                "Gamma_x_normal_form",
                np.hstack([Gamma @ agent.A @ np.linalg.inv(Gamma) - A_n, Gamma @ agent.B - B_n]),
                scale=scale,
                what="[Γ_x A Γ_x⁻¹ - [[0, I], [0, 0]], Γ_x B - [0; I]]",
            ),
            *check_K_double(K, m),
            check_small(
                "P_d_equals_minus_K1",
                P_d + K[:, :m],
                scale=float(np.linalg.norm(K, 2)),
                what="P_d + K1",
            ),
        ]

    def feedback(self, agent: Agent, gains: dict[str, Matrix]) -> Matrix:
        return gains["K"] @ gains["Gamma_x"]
