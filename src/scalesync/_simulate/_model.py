"""The networked closed loop of the paper, vectorised over agents.

State layout (one flat vector, blocks stored agent-major so that ``block.reshape(N, n)``
gives one row per agent)::

    z = [ x (N·n) | x̂ (N·n), partial-state only | χ (N·n) | x_r (n) ]

Right-hand side, with ``σ = sat(χ Kᵀ)`` row-wise and ``L̄`` sparse:

    x'   = x Aᵀ + σ Bᵀ
    x̂'   = x̂ (A - FC)ᵀ + (L̄ σ) Bᵀ + (L̄ (y - y_r)) Fᵀ            (partial-state)
    χ'   = χ Aᵀ + σ Bᵀ + c L̄ (x - x_r - χ)                       (full-state)
    χ'   = χ Aᵀ + σ Bᵀ + c (x̂ - L̄ χ)                             (partial-state)
    x_r' = A x_r

with ``c`` the design's coupling gain (1 in the paper; see :func:`scalesync.design`).
These are Protocols 1-6 with ``ζ̂_i + ι_i χ_i = Σ_j ℓ̄_ij χ_j`` (and the same for σ): one
evaluation costs ``O(edges·(n + m + p) + N·n²)`` and has no loop over agents or edges.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import sparse

from .._design import Design
from .._network import Network
from .._saturation import saturation_levels

__all__ = ["ClosedLoop"]

#: Networks up to this size use a dense L̄ in the right-hand side.
_DENSE_MAX = 64

Vector = NDArray[np.float64]


def region_of(v: Vector) -> NDArray[np.int8]:
    """The region of each saturation argument over its level: -1 below -1, 1 above 1,
    0 between."""
    return (np.sign(v) * (np.abs(v) > 1.0)).astype(np.int8)


@dataclass(frozen=True, eq=False)
class ClosedLoop:
    """The closed loop of ``design`` on ``network``: right-hand side, Jacobian, layout.

    Parameters
    ----------
    design : Design
    network : Network
    saturation : float or array of shape (m,)
        Saturation level(s); the paper's is 1.
    """

    design: Design
    network: Network
    saturation: NDArray[np.float64] = field(default_factory=lambda: np.ones(1))

    def __post_init__(self) -> None:
        level = saturation_levels(self.saturation, self.design.agent.m)
        object.__setattr__(self, "saturation", level)
        Lbar = self.network.expanded_laplacian()
        object.__setattr__(self, "_Lbar", Lbar)
        F = self.design.gains.F
        if F is not None:
            object.__setattr__(self, "_AFC_T", (self.design.agent.A - F @ self.design.agent.C).T)
        # Small networks: a dense L̄ avoids the fixed cost of a sparse product (~10 µs).
        op = Lbar.toarray() if Lbar.shape[0] <= _DENSE_MAX else Lbar
        object.__setattr__(self, "_Lop", op)

    # ------------------------------------------------------------------ layout
    @property
    def partial(self) -> bool:
        return self.design.coupling == "partial"

    @property
    def n_agents(self) -> int:
        return self.network.n_agents

    @property
    def n(self) -> int:
        return self.design.agent.n

    @property
    def n_controller(self) -> int:
        """Controller states per agent: ``n`` (full-state) or ``2n`` (partial-state)."""
        return 2 * self.n if self.partial else self.n

    @property
    def size(self) -> int:
        return self.n_agents * (self.n + self.n_controller) + self.n

    def to_control(self, *, name: str = "network") -> Any:
        """This closed loop built in python-control from the exported controllers.

        N agents with saturated inputs (``agent{i}``), their controllers (``ctrl{i}``,
        from :meth:`Controller.to_control`), the exosystem (``exo``) and the network sums
        as ``control.interconnect`` connections; simulate it with python-control's own
        solvers. States: every ``x_i``, then every controller state, then ``x_r``, so the
        initial state for ``x0, controller0, xr0`` is
        ``np.concatenate([*x0, *controller0, xr0])``. Extra ``control``.
        """
        from .._control import closed_loop_to_control

        return closed_loop_to_control(self, name=name)

    def pack(self, x: Vector, xc: Vector, xr: Vector) -> Vector:
        """Flatten agents ``(N, n)``, controllers ``(N, n_c)`` and exosystem ``(n,)``."""
        N, n = self.n_agents, self.n
        parts = [x.reshape(N, n).ravel()]
        if self.partial:
            parts.append(xc[:, :n].ravel())
        parts.append(xc[:, -n:].ravel())
        parts.append(xr.ravel())
        return np.concatenate(parts)

    def unpack(self, z: Vector) -> tuple[Vector, Vector, Vector]:
        """Inverse of :meth:`pack`; also works on ``(size, T)`` arrays (returns time last)."""
        N, n = self.n_agents, self.n
        k = N * n
        x = z[:k].reshape(N, n, *z.shape[1:])
        if self.partial:
            xhat = z[k : 2 * k].reshape(N, n, *z.shape[1:])
            chi = z[2 * k : 3 * k].reshape(N, n, *z.shape[1:])
            xc = np.concatenate([xhat, chi], axis=1)
        else:
            xc = z[k : 2 * k].reshape(N, n, *z.shape[1:])
        return x, xc, z[-n:]

    # ------------------------------------------------------------------ dynamics
    def inputs(self, chi: Vector) -> Vector:
        """Unsaturated inputs ``u = χ Kᵀ`` for ``chi`` of shape ``(..., N, n)``."""
        return chi @ self.design.feedback.T

    def regions(self, z: Vector) -> NDArray[np.int8]:
        """Where each input of ``z`` is, shape ``(N, m)``: ``-1`` below its saturation
        level's negative, ``1`` above the level, ``0`` between (unsaturated)."""
        chi = self.unpack(z)[1][:, -self.n :]
        return region_of(self.inputs(chi) / self.saturation)

    def rhs(self, t: float, z: Vector) -> Vector:
        """``z'`` at ``z`` (the time ``t`` is unused: the system is autonomous)."""
        return self._rhs(z, None)

    def rhs_in(self, regions: NDArray[np.int8]) -> Any:
        """The right-hand side with every input held in ``regions`` (see :meth:`regions`):
        ``σ = u`` where a region is 0, ``±level`` where it is ``±1``. It is affine in
        ``z``, so smooth; it equals :meth:`rhs` wherever :meth:`regions` is ``regions``."""
        fixed = self._check_regions(regions).astype(np.float64)
        return lambda t, z: self._rhs(z, fixed)

    def _check_regions(self, regions: Any) -> NDArray[np.int8]:
        """``regions`` as an (N, m) array of -1, 0 and 1, or a ValueError that says so."""
        arr = np.asarray(regions)
        shape = (self.n_agents, self.design.agent.m)
        if arr.shape != shape or arr.dtype.kind not in "iuf" or not np.isin(arr, (-1, 0, 1)).all():
            raise ValueError(
                f"`regions` must be an array of shape {shape} with entries -1, 0 or 1 (as "
                f"ClosedLoop.regions returns); got shape {arr.shape}, dtype {arr.dtype}"
            )
        return arr.astype(np.int8)

    def _rhs(self, z: Vector, fixed: Vector | None) -> Vector:
        """:meth:`rhs`, with the saturation held in the regions ``fixed`` unless None."""
        d = self.design
        A, B, C = d.agent.A, d.agent.B, d.agent.C
        N, n = self.n_agents, self.n
        k = N * n
        Lbar = self._Lop  # type: ignore[attr-defined]
        c = d.coupling_gain
        x = z[:k].reshape(N, n)
        xr = z[-n:]
        out = np.empty_like(z)
        if self.partial:
            xhat = z[k : 2 * k].reshape(N, n)
            chi = z[2 * k : 3 * k].reshape(N, n)
        else:
            chi = z[k : 2 * k].reshape(N, n)
        u = chi @ d.feedback.T
        if fixed is None:
            sat = np.clip(u, -self.saturation, self.saturation)
        else:
            sat = np.where(fixed == 0.0, u, fixed * self.saturation)
        Bs = sat @ B.T
        out[:k] = (x @ A.T + Bs).ravel()
        if self.partial:
            F = d.gains.F
            assert F is not None
            p, m = C.shape[0], sat.shape[1]
            # one product with L̄ for the three network signals: ζ̄, Σ ℓ̄ σ and Σ ℓ̄ χ
            net = Lbar @ np.hstack([(x - xr) @ C.T, sat, chi])
            zeta_bar, L_sat, L_chi = net[:, :p], net[:, p : p + m], net[:, p + m :]
            out[k : 2 * k] = (xhat @ self._AFC_T + L_sat @ B.T + zeta_bar @ F.T).ravel()  # type: ignore[attr-defined]
            out[2 * k : 3 * k] = (chi @ A.T + Bs + c * (xhat - L_chi)).ravel()
        else:
            out[k : 2 * k] = (chi @ A.T + Bs + c * (Lbar @ (x - xr - chi))).ravel()
        out[-n:] = A @ xr
        return out

    def jacobian(self, t: float, z: Vector) -> sparse.csr_array:
        """Sparse Jacobian of :meth:`rhs` (exact where no input is exactly at saturation)."""
        chi = self.unpack(z)[1][:, -self.n :]
        u = chi @ self.design.feedback.T
        return self._jacobian((np.abs(u) < self.saturation).astype(np.float64))

    def jacobian_in(self, regions: NDArray[np.int8]) -> Any:
        """The (constant) Jacobian of :meth:`rhs_in` ``(regions)``, as ``jac(t, z)``."""
        jac = self._jacobian((self._check_regions(regions) == 0).astype(np.float64))
        return lambda t, z: jac

    def _jacobian(self, active: Vector) -> sparse.csr_array:
        """The Jacobian with the unsaturated inputs ``active`` (1.0, else 0.0; (N, m))."""
        d = self.design
        A, B, C = d.agent.A, d.agent.B, d.agent.C
        N, n = self.n_agents, self.n
        Lbar = sparse.csr_array(self._Lbar)  # type: ignore[attr-defined]
        I_N = sparse.identity(N, format="csr")
        # d sat / d chi for agent i: diag(active_i) K  -> block diagonal (N m × N n)
        K = d.feedback
        rows = np.repeat(np.arange(N * d.agent.m), n)
        cols = (
            (np.arange(N)[:, None, None] * n + np.arange(n)[None, None, :])
            .repeat(d.agent.m, axis=1)
            .ravel()
        )
        vals = (active[:, :, None] * K[None, :, :]).ravel()
        dsat = sparse.csr_array((vals, (rows, cols)), shape=(N * d.agent.m, N * n))
        kron = sparse.kron
        Bblk = kron(I_N, sparse.csr_array(B))
        dBs = Bblk @ dsat  # d(σ Bᵀ)/dχ, (N n × N n)
        IA = kron(I_N, sparse.csr_array(A))
        c = d.coupling_gain
        Ln = kron(Lbar, sparse.identity(n))
        xr_col = -c * Ln @ sparse.csr_array(np.kron(np.ones((N, 1)), np.eye(n)))
        Z = None
        if self.partial:
            F = d.gains.F
            assert F is not None
            LC = kron(Lbar, sparse.csr_array(F @ C))
            blocks = [
                [IA, Z, dBs, Z],
                [
                    LC,
                    kron(I_N, sparse.csr_array(A - F @ C)),
                    kron(Lbar, sparse.csr_array(B)) @ dsat,
                    -LC @ sparse.csr_array(np.kron(np.ones((N, 1)), np.eye(n))),
                ],
                [Z, c * sparse.identity(N * n), IA + dBs - c * Ln, Z],
                [Z, Z, Z, sparse.csr_array(A)],
            ]
        else:
            blocks = [
                [IA, dBs, Z],
                [c * Ln, IA + dBs - c * Ln, xr_col],
                [Z, Z, sparse.csr_array(A)],
            ]
        return sparse.csr_array(sparse.block_array(blocks, format="csr"))

    def linear_matrix(self) -> NDArray[np.float64]:
        """The dense matrix ``M`` with ``z' = M z`` while no input saturates (tests, small N)."""
        if self.size > 4000:
            raise ValueError(f"linear_matrix() is dense; size {self.size} is too large")
        z = np.zeros(self.size)
        return self.jacobian(0.0, z).toarray()
