"""``input_floor``: a settling time that no controller with saturated inputs can beat.

Let ``w`` satisfy ``wᵀA = 0``. For every agent, whatever its protocol and network,

    d/dt wᵀ(x_i - x_r) = wᵀB σ(u_i),    |wᵀB σ(u_i)| <= Σ_k |(Bᵀw)_k| s_k,

with ``s_k`` the saturation levels (the exosystem has ``wᵀx_r`` constant). So
``wᵀ(x_i - x_r)`` moves at a bounded rate, and bringing ``||x_i - x_r||`` from its initial
value to ``tol·E`` (``E = max_i ||x_i(0) - x_r(0)||``, the relative error's scale) takes at
least

    T_i(w) = (|wᵀ(x_i(0) - x_r(0))| - tol·E·||w||) / Σ_k |(Bᵀw)_k| s_k.

The floor is the largest ``T_i(w)`` over agents and over ``w``. With ``Z`` a basis of the
left null space of ``A`` and ``w = Z y``, the ratio's denominator is ``||M y||₁`` with
``M = diag(s) Bᵀ Z``; its largest values over ``||M y||₁ <= 1`` lie at the vertices of that
polytope, where ``M y`` has at least ``k - 1`` zero entries (``k`` = columns of ``Z``).
The vertices are enumerated once per agent model (``m`` is small), which makes the floor
exact when the agent is controllable and ``M`` is in general position, and a valid lower
bound in every case. Where ``A`` is invertible no such ``w`` exists, and the floor is 0.

For the paper's Example 2 the rows of ``A`` for ``x3, x4, x5`` vanish, and in coordinates
``q = B_S⁻¹ (x3, x4, x5)`` each ``q_k`` is driven by ``σ(u_k)`` alone: the floor is
``max_i ||q_i(0) - q_r(0)||_∞`` (minus the tolerance term).
"""

from __future__ import annotations

import functools
import itertools

import numpy as np
from numpy.typing import ArrayLike
from scipy import linalg

from ._agent import Agent
from ._errors import DimensionError
from ._saturation import saturation_levels

__all__ = ["input_floor"]

#: Relative tolerance of the rank decisions (left null space of A, vertex systems).
_RANK_RTOL = 1e-10


@functools.lru_cache(maxsize=32)
def _directions(A_bytes: bytes, B_bytes: bytes, n: int, m: int, levels: tuple[float, ...]):
    """Directions ``w`` (columns) at the polytope's vertices, scaled so that each has
    ``Σ_k |(Bᵀw)_k| s_k = 1``; an empty ``(n, 0)`` array when ``A`` is invertible."""
    A = np.frombuffer(A_bytes).reshape(n, n)
    B = np.frombuffer(B_bytes).reshape(n, m)
    Z = linalg.null_space(A.T, rcond=_RANK_RTOL)  # wᵀA = 0
    k = Z.shape[1]
    if k == 0:
        return np.zeros((n, 0))
    M = np.asarray(levels)[:, None] * (B.T @ Z)  # (m, k)
    found = []
    for rows in itertools.combinations(range(m), k - 1):
        sub = M[list(rows)] if rows else np.zeros((0, k))
        ys = linalg.null_space(sub, rcond=_RANK_RTOL) if rows else np.eye(k)
        if rows and ys.shape[1] != 1:  # not a vertex system in general position
            continue
        for y in ys.T:
            scale = float(np.abs(M @ y).sum())
            if scale > _RANK_RTOL * float(np.abs(M).max()):
                found.append(Z @ y / scale)
    return np.array(found).T if found else np.zeros((n, 0))


def input_floor(
    agent: Agent,
    errors: ArrayLike,
    *,
    saturation: float | ArrayLike = 1.0,
    tol: float = 1e-3,
) -> float:
    """A settling time no controller whose inputs saturate can beat, from these errors.

    Parameters
    ----------
    agent : Agent
        The agent model ``(A, B)``.
    errors : array_like, shape (N, n)
        Initial errors ``x_i(0) - x_r(0)``, one row per agent.
    saturation : float or array of shape (m,), default 1
        Saturation level(s) of ``σ``.
    tol : float, default 1e-3
        Relative synchronization error that defines settling (as in
        :meth:`Simulation.settling_time`).

    Returns
    -------
    float
        The floor (0 when ``A`` is invertible: then no functional of the state is held to
        a bounded rate). It holds for every protocol, gain and network: see the module
        documentation for the argument.

    Examples
    --------
    >>> import scalesync as ss
    >>> agent = ss.example(1).agent            # double integrator: velocity rate <= 1
    >>> ss.input_floor(agent, [[0.0, 50.0], [3.0, -20.0]], tol=1e-3)
    49.95
    """
    if not isinstance(agent, Agent):
        raise TypeError(f"`agent` must be a scalesync.Agent; got {type(agent).__name__}")
    E = np.asarray(errors, dtype=np.float64)
    n, m = agent.n, agent.m
    if E.ndim != 2 or E.shape[1] != n:
        raise DimensionError(f"`errors` must have shape (N, {n}); got {E.shape}")
    if not np.all(np.isfinite(E)):
        raise ValueError("`errors` has NaN or infinite entries")
    if not 0 < tol < 1:
        raise ValueError(f"`tol` must lie in (0, 1); got {tol!r}")
    level = saturation_levels(saturation, m)
    A = np.ascontiguousarray(agent.A, dtype=np.float64)
    B = np.ascontiguousarray(agent.B, dtype=np.float64)
    W = _directions(A.tobytes(), B.tobytes(), n, m, tuple(level.tolist()))
    if W.shape[1] == 0 or E.shape[0] == 0:
        return 0.0
    scale = float(np.linalg.norm(E, axis=1).max())
    reach = np.abs(E @ W) - tol * scale * np.linalg.norm(W, axis=0)  # (N, directions)
    return max(0.0, float(reach.max()))
