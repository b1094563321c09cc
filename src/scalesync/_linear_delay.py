"""``linear_delay_margin``: the delay at which the linear-regime loop is lost.

While no input saturates, the loop with a uniform input delay or a uniform communication
delay ``τ`` (see :class:`scalesync.Delay` for what each delays) is the linear delay
equation ``z' = A_0 z + A_1 z(t - τ)`` in ``z_i = (x_i - x_r, x_c,i)``. Both matrices
reach agent ``j`` from agent ``i``'s rows only over a link ``j → i``, so its
characteristic matrix ``s I - A_0 - A_1 e^{-sτ}`` is block triangular in the network's
strongly connected components, and its roots are those of the diagonal blocks: the
blocks of :func:`scalesync.linear_sampling_margin` (one per ``(ι_i, in-degree)`` outside
every cycle, one per cycle-carrying component). On a network without cycles the margin
depends on the in-degrees present, not on ``N``.

A block's margin is the smallest delay at which it has a characteristic root on the
imaginary axis. The undelayed block is stable, and the roots of a retarded equation move
continuously with ``τ`` and none come from infinity, so it is stable for every smaller
delay. A root ``s = jω`` with ``z = e^{-jωτ}`` makes ``jω`` an eigenvalue of
``A_0 + z A_1`` and ``-jω`` one of ``A_0 + z̄ A_1`` (real matrices), so
``(A_0 + z A_1) ⊕ (A_0 + z^{-1} A_1)`` is singular: a quadratic eigenvalue problem in
``z`` of dimension ``rows²`` (Chen, Gu and Nett, 1995). Its solutions on the unit circle
give every crossing frequency ``ω`` and the delays ``(-arg z + 2πk)/ω`` at which a root
sits at ``jω``; each is then refined to machine accuracy on ``A_0 + e^{-jθ} A_1``.

That costs ``(2 rows²)³``, so it is used on blocks of up to ``MAX_DELAY_ROWS`` rows. A
larger component without a root is taken mode by mode: its matrices are
``I ⊗ X + L_c ⊗ E`` in its Laplacian ``L_c``, block triangular under ``L_c``'s Schur
vectors, so its roots are those of ``X + μ E`` over the eigenvalues ``μ`` of ``L_c``
(complex for directed cycles): one agent block of in-degree ``μ`` each, the paper's own
decomposition. A larger component with a root in it (whose controller differs) is
refused.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import linalg, optimize

from ._design import Design
from ._linear_margin import _Block, assemble, check_pair, diagonal_blocks, too_large
from ._network import Network

__all__ = ["LinearDelayMargin", "linear_delay_margin"]

Array = NDArray[np.float64]
CArray = NDArray[np.complexfloating[Any, Any]] | Array

KINDS = ("input", "communication")
#: The largest block: its quadratic eigenvalue problem has ``2 rows²`` eigenvalues (a
#: second at 21 rows, some 15 seconds at 30).
MAX_DELAY_ROWS = 30
#: A solution ``z`` of the quadratic problem within this of the unit circle, and an
#: eigenvalue ``λ`` of ``A_0 + z A_1`` with ``|Re λ|`` within this of ``max(|λ|, 1)``, is
#: a candidate crossing (on the balanced block). Each candidate is then kept only where
#: the characteristic matrix is singular to :data:`RESIDUAL`, so these may be loose.
UNIT_TOL, AXIS_TOL = 1e-4, 1e-4
#: A crossing is kept when the smallest singular value of ``jωI - A_0 - A_1 e^{-jωτ}``
#: is at most this times its largest (a root computed to about the square root of the
#: rounding, as a repeated one is, passes; a point off the roots does not).
RESIDUAL = 1e-6
#: A repeated root's unrefined candidates scatter by up to about ``SAME`` (relative; 1.4e-5
#: for Example 2's communication delay), and near it a point off the root can be singular
#: far below the rounding. So the first refined candidate singular to ``EXACT`` within
#: ``SAME`` of the first candidate gives the crossing; without one, the most singular
#: candidate within a hundredth of that. A refinement that merged two branches is not
#: singular to ``EXACT`` (about 1e-10).
SAME, EXACT = 1e-3, 1e-13
#: Eigenvalues this close (relative to the balanced block's scale, well above the square
#: root of the rounding) are one cluster: a repeated root, split by the rounding. A
#: cluster that merges two branches refines to a point off the roots, which
#: :data:`RESIDUAL` then refuses.
CLUSTER = 1e-6
#: A margin row (:func:`scalesync.margin`) carries the bound only when its networks'
#: blocks cost at most about this many flops (some twenty seconds here): Example 1 on a
#: 1000-agent random tree takes a few seconds, Example 2's 57 modes on a 100-agent one
#: minutes.
ROW_WORK = 2e10


@dataclass(frozen=True)
class LinearDelayMargin:
    """The linear-regime delay margin of one design on one network.

    Attributes
    ----------
    delay : float
        ``τ*``: the smallest uniform delay (of ``kind``) at which the linear-regime loop
        has a characteristic root on the imaginary axis; below it small disagreements die
        out (``inf``: none at any delay; 0: the undelayed loop is not stable, which a
        designed protocol's never is on a network). The saturated loop may need a shorter delay
        from large disagreements (see :func:`scalesync.margin`).
    frequency : float
        ``ω*``: the root ``jω*`` at ``τ*``, the angular frequency at which the loop
        starts to oscillate (``nan`` when ``delay`` is ``inf`` or 0).
    kind : {"input", "communication"}
        Which delay.
    agents : tuple of int
        The agents whose diagonal block has that root (every agent of that ``ι`` and
        in-degree, or of that strongly connected component); empty for ``inf``.
    in_degree : float
        Their largest ``ℓ̄_ii = ι_i + Σ_j a_ij`` (``nan`` for ``inf``).
    blocks : int
        How many distinct diagonal blocks were computed.
    """

    delay: float
    frequency: float
    kind: str
    agents: tuple[int, ...] = field(repr=False)
    in_degree: float
    blocks: int


def _parts(design: Design) -> tuple[Array, tuple[tuple[Array, ...], ...]]:
    """The continuous loop's pieces for :func:`._linear_margin.assemble`: ``A``, and per
    controller (non-root, root) ``B F_c``, ``C_c C``, ``A_c + B_c F_c`` and
    ``D_c (H_c + E_c F_c)``."""
    A, B, C = design.agent.A, design.agent.B, design.agent.C
    rows = []
    for root in (False, True):
        c = design.controller(root=root)
        rows.append((B @ c.F_c, c.C_c @ C, c.A_c + c.B_c @ c.F_c,
                     c.D_c @ (c.H_c + c.E_c @ c.F_c)))  # fmt: skip
    return A, tuple(rows)


def _unimodular(A0: CArray, A1: CArray) -> CArray:
    """The solutions ``z`` (normalised to ``|z| = 1``) near the unit circle of
    ``det((A_0 + z A_1) ⊕ (Ā_0 + z^{-1} Ā_1)) = 0``, times ``z``: the quadratic
    ``K_0 + z K_1 + z² K_2`` with ``K_0 = I ⊗ Ā_1``, ``K_1 = A_0 ⊗ I + I ⊗ Ā_0``,
    ``K_2 = A_1 ⊗ I``, linearised as a generalised eigenvalue problem (the bar is the
    complex conjugate: a root ``jω`` of ``A_0 + z A_1`` is one ``-jω`` of
    ``Ā_0 + z̄ Ā_1``)."""
    r = A0.shape[0]
    eye, q = np.eye(r), r * r
    K0 = np.kron(eye, A1.conj())
    K1 = np.kron(A0, eye) + np.kron(eye, A0.conj())
    K2 = np.kron(A1, eye)
    zero, one = np.zeros((q, q)), np.eye(q)
    pencil_a = np.block([[zero, one], [K0, K1]])
    pencil_b = np.block([[one, zero], [zero, -K2]])
    alpha, beta = linalg.eig(pencil_a, pencil_b, right=False, homogeneous_eigvals=True)
    finite = np.abs(beta) > 1e-12 * np.abs(alpha)
    z = alpha[finite] / beta[finite]
    z = z[np.abs(np.abs(z) - 1.0) < UNIT_TOL]
    return np.asarray(z / np.abs(z), dtype=np.complex128)


def _refine(A0: CArray, A1: CArray, theta: float, omega: float) -> tuple[float, float]:
    """The crossing near ``(θ, ω)`` to machine accuracy: where the eigenvalues of
    ``A_0 + e^{-jθ} A_1`` nearest ``jω`` have zero real part (Brent's method in ``θ``).
    A repeated root is computed only to about the square root of the rounding, so the
    mean of its cluster is used, which is accurate. The candidate itself when no sign
    change brackets it."""
    scale = float(np.abs(A0).max() + np.abs(A1).max())

    def nearest(t: float) -> complex:
        lam = linalg.eigvals(A0 + np.exp(-1j * t) * A1)
        near = lam[np.argmin(np.abs(lam - 1j * omega))]
        return complex(lam[np.abs(lam - near) <= CLUSTER * scale].mean())

    for width in (1e-6, 1e-4):
        lo, hi = theta - width * max(theta, 1.0), theta + width * max(theta, 1.0)
        if nearest(lo).real * nearest(hi).real < 0.0:
            t = float(optimize.brentq(lambda t: nearest(t).real, lo, hi, xtol=1e-15, rtol=1e-15))
            return t, float(nearest(t).imag)
    return theta, omega


def _singular(A0: CArray, A1: CArray, tau: float, omega: float) -> float:
    """``σ_min / σ_max`` of the characteristic matrix ``sI - A_0 - A_1 e^{-sτ}`` at
    ``s = jω``: 0 at a characteristic root."""
    s = 1j * omega
    sv = linalg.svdvals(s * np.eye(A0.shape[0]) - A0 - A1 * np.exp(-s * tau))
    return float(sv[-1] / sv[0])


def _delay(theta: float, omega: float) -> float:
    """The smallest ``τ > 0`` with ``ωτ = θ`` modulo ``2π`` (``z = e^{-jθ}``)."""
    return float((theta if omega > 0 else -theta) % (2 * math.pi) / abs(omega))


def block_margin(A0: CArray, A1: CArray) -> tuple[float, float]:
    """``(τ*, ω*)`` of ``z' = A_0 z + A_1 z(t - τ)`` (real or complex matrices): the
    smallest delay with a characteristic root ``±jω*`` (``(0, nan)`` when ``A_0 + A_1``
    is not stable, ``(inf, nan)`` when no delay gives an imaginary root).

    Both matrices are first balanced by one diagonal similarity (the roots stay), so
    that a hub's large in-degree does not swamp its slow crossing. Every candidate from
    the quadratic problem is refined; candidates, refined or as found, count only where
    the characteristic matrix is singular to :data:`RESIDUAL`, and of those within
    :data:`SAME` of the first crossing the most singular gives it."""
    if linalg.eigvals(A0 + A1).real.max() >= 0.0:
        return 0.0, math.nan
    _, (scaling, _) = linalg.matrix_balance(np.abs(A0) + np.abs(A1), permute=False,
                                           separate=True)  # fmt: skip
    A0 = A0 * scaling[None, :] / scaling[:, None]
    A1 = A1 * scaling[None, :] / scaling[:, None]
    fits = []
    for z in _unimodular(A0, A1):
        for lam in linalg.eigvals(A0 + z * A1):
            if abs(lam.real) > AXIS_TOL * max(abs(lam), 1.0) or lam.imag == 0.0:
                continue
            found = float(-np.angle(z)) % (2 * math.pi), float(lam.imag)  # z = e^{-jθ}
            refined = _refine(A0, A1, *found)
            for (theta, omega), polished in ((refined, refined != found), (found, False)):
                if omega != 0.0:
                    tau = _delay(theta, omega)
                    fits.append((tau, _singular(A0, A1, tau, omega), abs(omega), polished))
    roots = [f for f in fits if f[1] <= RESIDUAL]
    if not roots:
        return math.inf, math.nan
    # the first crossing: a repeated root scatters its unrefined candidates (by up to
    # about SAME), so a refined one that is a root to rounding is taken when there is
    # one that near the first candidate; else the most singular of those near it
    first = min(f[0] for f in roots)
    exact = [f for f in roots if f[3] and f[1] <= EXACT and f[0] <= first * (1 + SAME)]
    near = [f for f in roots if f[0] <= first * (1 + 1e-2 * SAME)]
    tau, _, omega, _ = min(exact, key=lambda f: f[0]) if exact else min(near, key=lambda f: f[1])
    return tau, omega


def _modes(block: _Block) -> list[_Block]:
    """A component without a root as one block per eigenvalue ``μ`` of its Laplacian
    ``L_c`` (in-degrees less the links inside it): its matrices are ``I ⊗ X + L_c ⊗ E``
    (``X`` an agent's own loop, ``E`` what its differences feed), block triangular under
    the Schur vectors of ``L_c`` with diagonal blocks ``X + μ E``: an agent block of
    in-degree ``μ``. Of each conjugate pair one (their roots are conjugate); repeated
    eigenvalues once."""
    Lc = np.diag(block.in_degree) - block.inside
    mu = linalg.eigvals(Lc)  # of a real matrix: real ones exactly, the others in pairs
    distinct = np.unique(np.round(mu[mu.imag >= 0.0], 12))
    return [_Block(block.agents, np.zeros(1), np.array([m]), np.zeros((1, 1))) for m in distinct]


def _problems(design: Design, blocks: Sequence[_Block]) -> list[tuple[int, _Block]]:
    """The eigenvalue problems of ``blocks``, each with its block's index: the block
    itself, or for a component of more than ``MAX_DELAY_ROWS`` rows (which has no root,
    see :func:`_refused`) one per mode."""
    w = design.agent.A.shape[0] + design.controller().n_c
    return [(i, part) for i, b in enumerate(blocks)
            for part in (_modes(b) if len(b.iota) > 1 and len(b.iota) * w > MAX_DELAY_ROWS
                         else [b])]  # fmt: skip


def _crossing(
    design: Design, blocks: Sequence[_Block], kind: str, problems: list[tuple[int, _Block]]
) -> LinearDelayMargin:
    """:func:`linear_delay_margin` on the diagonal blocks of a network, from their
    :func:`_problems`."""
    plant, rows = _parts(design)
    found = [(*block_margin(*assemble(plant, rows, part, late=kind)), i) for i, part in problems]
    delay, omega, i = min(found, key=lambda f: f[0])
    if math.isinf(delay):
        return LinearDelayMargin(math.inf, math.nan, kind, (), math.nan, len(blocks))
    block = blocks[i]
    top = float(np.max(block.iota + block.in_degree))
    return LinearDelayMargin(float(delay), float(omega), kind, block.agents, top, len(blocks))


def _refused(design: Design, blocks: Sequence[_Block]) -> str:
    """Why ``blocks`` can't be taken (``""`` when they can): a component with a root and
    more than ``MAX_DELAY_ROWS`` rows, whose modes do not separate."""
    rooted = [b for b in blocks if b.iota.any() and len(b.iota) > 1]
    if not rooted:
        return ""
    return too_large(design, rooted, limit=MAX_DELAY_ROWS,
                     cost="with a root in it, one quadratic eigenvalue problem of twice its "
                     "rows squared")  # fmt: skip


def linear_delay_margin(
    design: Design, network: Network, *, kind: str = "input"
) -> LinearDelayMargin:
    """The longest uniform input or communication delay at which the linear-regime loop
    still synchronizes: the first delay with a characteristic root on the imaginary axis.

    Exact (see the module notes): on a network without cycles it needs one small
    eigenvalue problem per distinct ``(ι_i, in-degree)``, whatever ``N``; a component
    with cycles needs one, or one per eigenvalue of its Laplacian when it is large. It
    bounds :func:`scalesync.margin` from above for disagreements that never saturate.

    Parameters
    ----------
    design : Design
    network : Network
    kind : {"input", "communication"}, default "input"
        Which delay (as :class:`scalesync.Delay`'s ``input`` or ``communication``; the
        other is zero).

    Returns
    -------
    LinearDelayMargin

    Raises
    ------
    ValueError
        For another ``kind``, or when a strongly connected component of the network that
        contains a root has more than ``MAX_DELAY_ROWS`` rows (its agents times
        ``n + n_c``). Larger components without a root are taken mode by mode.

    Examples
    --------
    >>> import scalesync as ss
    >>> d = ss.design(ss.example(1).agent)
    >>> m = ss.linear_delay_margin(d, ss.networks.path(100), kind="communication")
    >>> round(m.delay, 6), round(m.frequency, 6)
    (1.570796, 1.0)
    """
    check_pair(design, network)
    if kind not in KINDS:
        raise ValueError(f"`kind` must be one of {KINDS}; got {kind!r}")
    blocks = diagonal_blocks(network)
    why = _refused(design, blocks)
    if why:
        raise ValueError(why)
    return _crossing(design, blocks, kind, _problems(design, blocks))


def _work(design: Design, problems: list[tuple[int, _Block]]) -> float:
    """About how many flops :func:`_crossing` spends on ``problems``: ``(2 r²)³`` per
    quadratic problem of ``r`` rows (complex ones, the modes, four times that)."""
    w = design.agent.A.shape[0] + design.controller().n_c
    total = 0.0
    for _, part in problems:
        rows = len(part.iota) * w
        total += (4.0 if np.iscomplexobj(part.in_degree) else 1.0) * (2.0 * rows * rows) ** 3
    return total


def smallest_linear_delay_margin(design: Design, networks: Sequence[Network], kind: str) -> float:
    """The smallest :func:`linear_delay_margin` over ``networks`` (``nan`` when one's
    cycles join too many agents for it, or when their blocks would cost more than
    ``ROW_WORK`` flops). The margin of their blocks together: an agent block of an
    ``(ι, in-degree)`` that several networks share is computed once."""
    each = [diagonal_blocks(net) for net in networks]
    if any(_refused(design, blocks) for blocks in each):
        return math.nan
    union: dict[object, _Block] = {}
    for blocks in each:
        for b in blocks:
            single = len(b.iota) == 1 and not b.inside.any()
            union.setdefault((float(b.iota[0]), float(b.in_degree[0])) if single else id(b), b)
    blocks = list(union.values())
    problems = _problems(design, blocks)
    if _work(design, problems) > ROW_WORK:
        return math.nan
    return _crossing(design, blocks, kind, problems).delay
