"""Protocols 5 and 6: mixed agents (Assumption 2), ``u = ρ K Γ_x χ``.

In the coordinates ``Γ_x x`` (see :func:`mixed_form`) ``K = [K_S1 K_S2 K_F K_ω]`` must
satisfy

    (cond1)  K Ã + B̃ᵀ Λ = 0,   Λ = blockdiag([[0, 0], [0, P_d]], 0, I),   P_d > 0,
    (cond2)  K B̃ + B̃ᵀ Kᵀ < 0.

(cond1) fixes ``K_S1 = -B_S2ᵀ P_d`` and ``K_ω = -B_ωᵀ A_ω⁻¹``; with ``G = [B_S2; B_F]``
(square and invertible by controllability) (cond2) holds exactly when

    [K_S2 K_F] G = B_S2ᵀ P_d B_S1 - R + S,   R > 0 symmetric, S skew,

because ``B_ωᵀ A_ω⁻¹ B_ω`` is skew. The family is therefore parametrised by ``P_d``, ``R``,
``S`` and, through the scaling of the oscillator coordinates, one positive weight per
frequency. Every member satisfies both conditions by construction.

Which member: the naive ``P_d = I, R = I, S = 0`` gives a linear-regime loop
``A + B K Γ_x`` that can be almost marginally stable (decay ≈ 1e-4 on a disguised Example 2).
The default design searches the family (Nelder-Mead from fixed starts, so it is
deterministic) for the loop whose slowest mode decays at least at ``target_decay`` while its
fastest eigenvalue is as small as possible: fast enough, and no stiffer than needed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import optimize

from .._agent import Agent
from .._classify import Check
from .._errors import DimensionError, GainError
from .._linalg import power_ranks
from ._checks import (
    Matrix,
    check_negative_definite,
    check_positive_definite,
    check_small,
    check_symmetric,
)
from ._protocol import Designer
from ._structure import MixedForm, block_form, mixed_form, mixed_form_from_gamma

__all__ = ["MixedDesigner", "MixedGains", "check_K_mixed", "design_K_mixed", "infer_P_d"]

#: Penalty per unit of decay rate below the target, in units of log(fastest eigenvalue).
_DECAY_PENALTY = 50.0
#: Relative floor on R, so that the margin of (cond2) never vanishes.
_R_FLOOR = 1e-2
#: Number of deterministic starting points of the search.
_STARTS = 2
#: Bound on every log-scale parameter of the search (the log-diagonals of P_d's and R's
#: Cholesky factors, the log-weights of the oscillators): an unbounded search can drift to
#: a member with cond(Γ_x) ~ 1e14, where (cond1) no longer holds in floating point.
_LOG_BOUND = 8.0


@dataclass(frozen=True)
class MixedGains:
    """A member of the Protocol 5/6 family: ``K`` and ``P_d`` in the coordinates ``Γ_x``."""

    K: Matrix
    P_d: Matrix
    Gamma_x: Matrix
    form: MixedForm


def _scaled_form(form: MixedForm, weights: Matrix) -> MixedForm:
    """Scale each oscillator pair's coordinates by ``sqrt(weight)`` (keeps A_ω skew)."""
    s = np.ones(form.A_tilde.shape[0])
    start = form.slices["omega"].start
    for k, w in enumerate(weights):
        s[start + 2 * k : start + 2 * k + 2] = np.sqrt(w)
    D, Dinv = np.diag(s), np.diag(1.0 / s)
    return MixedForm(
        Gamma_x=D @ form.Gamma_x,
        q=form.q,
        m=form.m,
        n_omega=form.n_omega,
        A_tilde=D @ form.A_tilde @ Dinv,
        B_tilde=D @ form.B_tilde,
    )


def gains_from_family(form: MixedForm, P_d: Matrix, R: Matrix, S: Matrix) -> Matrix:
    """``K`` of the family for given ``P_d > 0``, ``R > 0`` and skew ``S`` (see module doc)."""
    sl = form.slices
    Bt, At = form.B_tilde, form.A_tilde
    B_S1, B_S2, B_F, B_w = Bt[sl["S1"]], Bt[sl["S2"]], Bt[sl["F"]], Bt[sl["omega"]]
    m, q = form.m, form.q
    K = np.zeros((m, At.shape[0]))
    K[:, sl["S1"]] = -B_S2.T @ P_d
    if form.n_omega:
        A_w = block_form(At, q, m)[sl["omega"], sl["omega"]]
        K[:, sl["omega"]] = -B_w.T @ np.linalg.inv(A_w)
    G = np.vstack([B_S2, B_F])
    K[:, q : q + m] = np.linalg.solve(G.T, (B_S2.T @ P_d @ B_S1 - R + S).T).T
    return K


def _unpack(theta: Matrix, q: int, m: int, pairs: int) -> tuple[Matrix, Matrix, Matrix, Matrix]:
    i = 0

    def chol(size: int) -> Matrix:
        nonlocal i
        L = np.zeros((size, size))
        idx = np.tril_indices(size)
        L[idx] = theta[i : i + idx[0].size]
        i += idx[0].size
        L[np.diag_indices(size)] = np.exp(_bounded(L[np.diag_indices(size)]))
        return L @ L.T

    P_d = chol(q)
    R = chol(m)
    # Keep a margin in (cond2): sym(K B̃) = -R with R >= _R_FLOOR·(1 + ||R||)·I.
    R = R + _R_FLOOR * (1.0 + float(np.linalg.norm(R, 2))) * np.eye(m)
    S = np.zeros((m, m))
    idx = np.triu_indices(m, 1)
    S[idx] = theta[i : i + idx[0].size]
    i += idx[0].size
    S = S - S.T
    weights = np.exp(_bounded(theta[i : i + pairs]))
    return P_d, R, S, weights


def _bounded(log_values: Matrix) -> Matrix:
    """``log_values`` mapped smoothly into ``(-_LOG_BOUND, _LOG_BOUND)`` (near identity
    around 0, so the search's starting member is unchanged)."""
    return _LOG_BOUND * np.tanh(np.asarray(log_values) / _LOG_BOUND)


def design_K_mixed(
    A: Matrix,
    B: Matrix,
    form: MixedForm,
    *,
    target_decay: float,
    scale_oscillators: bool = True,
    seed: int = 0,
) -> MixedGains:
    """Search the Protocol 5/6 family for a fast, non-stiff linear-regime loop."""
    q, m = form.q, form.m
    pairs = form.n_omega // 2 if scale_oscillators else 0
    size = q * (q + 1) // 2 + m * (m + 1) // 2 + m * (m - 1) // 2 + pairs

    def build(theta: Matrix) -> tuple[Matrix, Matrix, MixedForm]:
        P_d, R, S, weights = _unpack(theta, q, m, pairs)
        scaled = _scaled_form(form, weights) if pairs else form
        return gains_from_family(scaled, P_d, R, S), P_d, scaled

    def objective(theta: Matrix) -> float:
        K, _, scaled = build(theta)
        ev = np.linalg.eigvals(A + B @ K @ scaled.Gamma_x)
        decay = -float(ev.real.max())
        return float(np.log(np.abs(ev).max())) + _DECAY_PENALTY * max(0.0, target_decay - decay)

    rng = np.random.default_rng(seed)
    best: optimize.OptimizeResult | None = None
    for start in range(_STARTS):
        theta0 = np.zeros(size) if start == 0 else 0.5 * rng.standard_normal(size)
        res = optimize.minimize(
            objective,
            theta0,
            method="Nelder-Mead",
            options={"maxiter": 400 * max(size, 1), "xatol": 1e-5, "fatol": 1e-7},
        )
        if best is None or res.fun < best.fun:
            best = res
    assert best is not None
    K, P_d, scaled = build(best.x)
    return MixedGains(K=K, P_d=P_d, Gamma_x=scaled.Gamma_x, form=scaled)


def infer_P_d(form: MixedForm, K: Matrix) -> Matrix:
    """The ``P_d`` implied by ``K_S1 = -B_S2ᵀ P_d`` (least squares; checked afterwards)."""
    sl = form.slices
    B_S2 = form.B_tilde[sl["S2"]]
    if form.q == 0:
        return np.zeros((0, 0))
    P_d, *_ = np.linalg.lstsq(B_S2.T, -K[:, sl["S1"]], rcond=None)
    return np.asarray(P_d)


def check_K_mixed(A: Matrix, form: MixedForm, K: Matrix, P_d: Matrix) -> list[Check]:
    """Structure of ``Γ_x``, ``P_d > 0``, (cond1) and (cond2), each with its margin."""
    At, Bt = form.A_tilde, form.B_tilde
    n = At.shape[0]
    scale_A = max(1.0, float(np.linalg.norm(A, 2)))
    q, m = form.q, form.m
    Lam = np.zeros((n, n))
    Lam[q : 2 * q, q : 2 * q] = P_d
    w = form.slices["omega"]
    Lam[w, w] = np.eye(form.n_omega)
    cond1 = K @ At + Bt.T @ Lam
    KB = K @ Bt
    scale1 = float(np.linalg.norm(K, 2)) * max(1.0, float(np.linalg.norm(At, 2))) + float(
        np.linalg.norm(Bt, 2)
    ) * max(1.0, float(np.linalg.norm(Lam, 2)))
    structure = At - block_form(At, q, m)
    return [
        check_small(
            "Gamma_x_block_form",
            structure,
            scale=scale_A * float(np.linalg.cond(form.Gamma_x)),
            what="Γ_x A Γ_x⁻¹ - blockdiag(A_S, A_F, A_ω)",
        ),
        check_symmetric("P_d", P_d),
        check_positive_definite("P_d", P_d),
        check_small("cond1", cond1, scale=scale1, what="K Ã + B̃ᵀ Λ"),
        check_negative_definite("cond2", KB, what="(K B̃ + B̃ᵀ Kᵀ)/2"),
    ]


def zero_block_count(A: Matrix, *, rtol: float) -> int:
    """``q``: the number of size-2 Jordan blocks at zero, ``rank A - rank A²``."""
    scale = max(1.0, float(np.linalg.norm(A, 2)))
    r1, r2 = power_ranks(A, 2, rtol=rtol, scale=scale)
    return r1.rank - r2.rank


def _family_parts(base: Any) -> tuple[MixedForm, Matrix, Matrix]:
    """The default design's block form, ``R⁰`` and ``S⁰`` (``sym``/``skew`` of ``K B̃``)."""
    agent, g = base.agent, base.gains
    assert g.K is not None and g.Gamma_x is not None
    q = zero_block_count(agent.A, rtol=agent.report.tolerances.rank)
    form = mixed_form_from_gamma(agent.A, agent.B, g.Gamma_x, q=q)
    KB = g.K @ form.B_tilde
    w = form.slices["omega"]
    skew_w = np.zeros_like(KB)
    if form.n_omega:
        A_w = block_form(form.A_tilde, q, form.m)[w, w]
        B_w = form.B_tilde[w]
        skew_w = -B_w.T @ np.linalg.inv(A_w) @ B_w
    R0 = -0.5 * (KB + KB.T)
    S0 = 0.5 * (KB - KB.T) - 0.5 * (skew_w - skew_w.T)
    return form, R0, S0


class MixedDesigner(Designer):
    """Designer of Protocols 5 and 6."""

    kind = "mixed"
    gain_names = ("K", "Gamma_x", "P_d")

    def _form(self, agent: Agent, supplied: dict[str, Matrix]) -> tuple[MixedForm, str]:
        rtol = agent.report.tolerances.rank
        if "Gamma_x" in supplied:
            q = zero_block_count(agent.A, rtol=rtol)
            return mixed_form_from_gamma(agent.A, agent.B, supplied["Gamma_x"], q=q), "supplied"
        if "K" in supplied:
            # A supplied K is only meaningful with its Γ_x; the identity is the one natural
            # choice, valid when A is already in the block form (the check says if not).
            q = zero_block_count(agent.A, rtol=rtol)
            ident = mixed_form_from_gamma(agent.A, agent.B, np.eye(agent.n), q=q)
            if ident.structure_residual() > 1e-10 * max(1.0, float(np.linalg.norm(agent.A))):
                raise GainError(
                    "`K` was given without `Gamma_x`, and A is not in the block form "
                    "blockdiag(A_S, A_F, A_ω); pass the `Gamma_x` your K refers to"
                )
            return ident, "the identity (A is already in the block form)"
        return mixed_form(agent.A, agent.B, rtol=rtol), (
            "SVD bases of ker A, ker A² and range A²; oscillator pairs from eigenvectors of "
            "the simple imaginary eigenvalues; pair scalings chosen with K"
        )

    def _design(
        self, agent: Agent, supplied: dict[str, Matrix], options: dict[str, Any]
    ) -> tuple[dict[str, Matrix], dict[str, str]]:
        if "P_d" in supplied and "K" not in supplied:
            raise GainError(
                "`P_d` was given without `K`; for the mixed class pass both (or neither, and "
                "the design chooses them together)"
            )
        form, how_gamma = self._form(agent, supplied)
        if "P_d" in supplied and supplied["P_d"].shape != (form.q, form.q):
            raise DimensionError(
                f"`P_d` must have shape ({form.q}, {form.q}): the agent has q = {form.q} Jordan "
                f"block(s) of size 2 at zero; got {supplied['P_d'].shape}"
            )
        how = {"Gamma_x": how_gamma}
        if "K" in supplied:
            K = supplied["K"]
            P_d = supplied["P_d"] if "P_d" in supplied else infer_P_d(form, K)
            how["K"] = "supplied"
            how["P_d"] = "supplied" if "P_d" in supplied else "implied by K_S1 = -B_S2ᵀ P_d"
            return {"K": K, "Gamma_x": form.Gamma_x, "P_d": P_d}, how
        result = design_K_mixed(
            agent.A,
            agent.B,
            form,
            target_decay=options["target_decay"],
            scale_oscillators="Gamma_x" not in supplied,
        )
        how["K"] = (
            f"searched the family (P_d, R, S, pair scalings) for slowest decay >= "
            f"{options['target_decay']} with the smallest fastest eigenvalue"
        )
        how["P_d"] = "chosen with K"
        if "Gamma_x" not in supplied:
            how["Gamma_x"] += " (rows of each oscillator pair scaled)"
        return {"K": result.K, "Gamma_x": result.Gamma_x, "P_d": result.P_d}, how

    tuning_names = ("r", "p", "rho")

    def tuning_start(self, base: Any) -> dict[str, float]:
        return {"r": 1.0, "p": 1.0, "rho": float(base.rho)}

    def tuning_gains(self, base: Any, values: dict[str, float]) -> dict[str, Any]:
        """``P_d → p P_d`` and the symmetric part of ``K B̃`` scaled by ``r``, its skew part
        kept (:func:`gains_from_family`), in the default design's block form."""
        form, R0, S0 = _family_parts(base)
        P_d = values["p"] * base.gains.P_d
        K = gains_from_family(form, P_d, values["r"] * R0, S0)
        return {"K": K, "Gamma_x": base.gains.Gamma_x, "P_d": P_d, "rho": values["rho"]}

    def check(self, agent: Agent, gains: dict[str, Matrix]) -> list[Check]:
        q = zero_block_count(agent.A, rtol=agent.report.tolerances.rank)
        form = mixed_form_from_gamma(agent.A, agent.B, gains["Gamma_x"], q=q)
        return check_K_mixed(agent.A, form, gains["K"], gains["P_d"])

    def feedback(self, agent: Agent, gains: dict[str, Matrix]) -> Matrix:
        return gains["K"] @ gains["Gamma_x"]
