"""Which of the paper's agent classes a model ``(A, B, C)`` belongs to, and why.

Three classes, tried in this order (the first that holds is the agent's ``kind``):

``"neutrally_stable"`` (Assumption 1)
    ``(A, B, C)`` controllable and observable, every eigenvalue of ``A`` in the closed left
    half plane, and those on the imaginary axis semisimple.
``"double_integrator"`` (Protocols 3 and 4)
    ``(A, B)`` similar to ``([[0, I_m], [0, 0]], [[0], [I_m]])``: ``n = 2m``, ``A² = 0`` and
    ``[AB, B]`` invertible; ``(A, C)`` observable.
``"mixed"`` (Assumption 2)
    ``(A, B, C)`` controllable and observable; the zero eigenvalue has geometric multiplicity
    ``m`` (the number of inputs) and no Jordan block larger than 2; every other eigenvalue is
    simple and purely imaginary.

All tests are invariant under similarity transforms and never use eigenvectors of a
defective eigenvalue: controllability and observability by PBH tests at each eigenvalue
cluster, semisimplicity by ``rank(A - λI) = rank((A - λI)²)``, and the zero-eigenvalue
structure by SVD ranks of ``A``, ``A²`` and ``A³``. Every rank decision carries its
singular-value gap; a decision with a singular value within a factor 10 of the threshold
is reported as ambiguous and makes the check fail. Ranks of powers are computed without
forming them (``rank M² = rank(M U)`` with ``U`` a basis of ``range M``), so every decision
is made at the scale of ``||A||``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._classification import KINDS, Check, ClassificationReport, Tolerances
from ._errors import DimensionError
from ._linalg import (
    AMBIGUITY_FACTOR,
    RankDecision,
    cluster_eigenvalues,
    power_ranks,
    rank_decision,
)
from ._validation import as_matrix

__all__ = [
    "KINDS",
    "Check",
    "ClassificationReport",
    "Tolerances",
    "check_shapes",
    "classify",
]


def check_shapes(
    A: Any, B: Any, C: Any | None
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Validate and return ``(A, B, C)`` as float arrays; ``C=None`` means ``I_n``."""
    A = as_matrix(A, "A")
    if A.shape[0] != A.shape[1]:
        raise DimensionError(f"`A` must be square; got shape {A.shape}")
    n = A.shape[0]
    B = as_matrix(B, "B")
    if B.shape[0] != n:
        raise DimensionError(
            f"`B` must have n={n} rows to match `A` {A.shape}; got shape {B.shape}"
        )
    if C is None:
        C = np.eye(n)
    else:
        C = as_matrix(C, "C")
        if C.shape[1] != n:
            raise DimensionError(
                f"`C` must have n={n} columns to match `A` {A.shape}; got shape {C.shape}"
            )
    return A, B, C


def _in_band(value: float, threshold: float) -> bool:
    """Whether ``value`` lies within :data:`AMBIGUITY_FACTOR` of ``threshold``: a decision
    ``value > threshold`` made there would change with the rounding of another machine."""
    return bool(threshold / AMBIGUITY_FACTOR < value < threshold * AMBIGUITY_FACTOR)


def _ambiguous_prefix(*decisions: RankDecision) -> str:
    return "numerically ambiguous: " if any(d.ambiguous for d in decisions) else ""


def _fmt(z: complex) -> str:
    z = complex(z)
    if abs(z.imag) < 1e-12 * max(1.0, abs(z)):
        return f"{z.real:.6g}"
    return f"{z.real:.6g}{z.imag:+.6g}j"


def _pbh(
    A: NDArray[np.float64],
    M: NDArray[np.float64],
    clusters: list[tuple[complex, int]],
    *,
    rtol: float,
    name: str,
    what: str,
    dual: bool,
) -> Check:
    """PBH test: ``[A - λI, M]`` (or ``[A - λI; M]`` when ``dual``) has rank n at each cluster."""
    n = A.shape[0]
    scale_base = max(
        1.0, float(np.linalg.norm(np.vstack([A, M]) if dual else np.hstack([A, M]), 2))
    )
    bad: list[complex] = []
    deficient = False
    worst = np.inf
    details: list[str] = []
    for mu, _ in clusters:
        shifted = A - mu * np.eye(n)
        pencil = np.vstack([shifted, M]) if dual else np.hstack([shifted, M])
        d = rank_decision(pencil, rtol=rtol, scale=scale_base + abs(mu))
        worst = min(worst, d.smallest_kept)
        if d.rank < n or d.ambiguous:
            deficient = deficient or d.rank < n
            bad.append(mu)
            details.append(f"at eigenvalue {_fmt(mu)}: {d.describe()}")
    if bad:
        verdict = "fails" if deficient else "is numerically ambiguous"
        return Check(name, False, f"{what} {verdict} (PBH test) " + "; ".join(details), tuple(bad))
    return Check(name, True, f"{what} (PBH margin: smallest singular value {worst:.2e})")


def _clusters(
    A: NDArray[np.float64], tol: Tolerances
) -> tuple[NDArray[np.complex128], list[tuple[complex, int]]]:
    eigs = np.linalg.eigvals(A).astype(np.complex128)
    scale = max(1.0, float(np.linalg.norm(A, 2)))
    groups = cluster_eigenvalues(eigs, tol=tol.cluster * scale)
    return eigs, [(complex(eigs[g].mean()), int(g.size)) for g in groups]


def _neutral_checks(
    A: NDArray[np.float64], clusters: list[tuple[complex, int]], tol: Tolerances
) -> list[Check]:
    n = A.shape[0]
    scale = max(1.0, float(np.linalg.norm(A, 2)))
    threshold = tol.imaginary * scale
    unstable = [mu for mu, _ in clusters if mu.real > threshold]
    unclear = [mu for mu, _ in clusters if _in_band(abs(mu.real), threshold)]
    if unclear:
        lhp = Check(
            "closed_left_half_plane",
            False,
            "numerically ambiguous: eigenvalue(s) "
            + ", ".join(_fmt(z) for z in unclear)
            + f" have |Re| within a factor {AMBIGUITY_FACTOR:g} of the imaginary-axis "
            f"threshold {threshold:.2e} (Tolerances.imaginary × max(1, ||A||)): they can be "
            "neither placed on the axis nor off it",
            tuple(unclear),
        )
    elif unstable:
        lhp = Check(
            "closed_left_half_plane",
            False,
            "eigenvalue(s) with positive real part: " + ", ".join(_fmt(z) for z in unstable),
            tuple(unstable),
        )
    else:
        lhp = Check("closed_left_half_plane", True, "every eigenvalue has Re <= 0")
    axis = [(mu, k) for mu, k in clusters if abs(mu.real) <= threshold]
    defective: list[complex] = []
    notes: list[str] = []
    for mu, k in axis:
        mu_axis = complex(0.0, mu.imag)
        shifted = A - mu_axis * np.eye(n)
        s = scale + abs(mu_axis)
        r1, r2 = power_ranks(shifted, 2, rtol=tol.rank, scale=s)
        geometric = n - r1.rank
        if r1.rank != r2.rank or r1.ambiguous or r2.ambiguous or geometric != k:
            defective.append(mu_axis)
            unclear_rank = "numerically ambiguous; " if r1.ambiguous or r2.ambiguous else ""
            notes.append(
                f"{_fmt(mu_axis)} ({unclear_rank}algebraic multiplicity {k}, geometric "
                f"{geometric}; A-λI {r1.describe()}; (A-λI)² {r2.describe()})"
            )
    if defective:
        semi = Check(
            "imaginary_axis_semisimple",
            False,
            "imaginary-axis eigenvalue(s) with a Jordan block: " + "; ".join(notes),
            tuple(defective),
        )
    elif axis:
        semi = Check(
            "imaginary_axis_semisimple",
            True,
            "imaginary-axis eigenvalues "
            + ", ".join(_fmt(complex(0, mu.imag)) for mu, _ in axis)
            + " are semisimple",
        )
    else:
        semi = Check("imaginary_axis_semisimple", True, "no eigenvalue on the imaginary axis")
    return [lhp, semi]


def _double_integrator_checks(
    A: NDArray[np.float64], B: NDArray[np.float64], tol: Tolerances
) -> list[Check]:
    n, m = B.shape
    out = [
        Check(
            "n_equals_2m",
            n == 2 * m,
            f"n = {n}, m = {m}"
            + ("" if n == 2 * m else f": a double integrator has n = 2m = {2 * m}"),
        )
    ]
    scale = max(1.0, float(np.linalg.norm(A, 2)))
    r2 = power_ranks(A, 2, rtol=tol.rank, scale=scale)[1]
    ok = r2.rank == 0 and not r2.ambiguous
    out.append(
        Check(
            "A_squared_zero",
            ok,
            _ambiguous_prefix(r2)
            + f"A² has {r2.describe()}"
            + ("" if ok else "; a double integrator has A² = 0"),
            ()
            if ok
            else tuple(complex(z) for z in np.linalg.eigvals(A) if abs(z) > tol.cluster * scale),
        )
    )
    return out


def _mixed_checks(
    A: NDArray[np.float64],
    m: int,
    eigenvalues: NDArray[np.complex128],
    clusters: list[tuple[complex, int]],
    tol: Tolerances,
) -> list[Check]:
    n = A.shape[0]
    scale = max(1.0, float(np.linalg.norm(A, 2)))
    # ranks of A, A², A³, and of higher powers until they stop changing: the last is n
    # minus the zero eigenvalue's algebraic multiplicity, counted without eigenvalues
    ranks = power_ranks(A, max(3, n), rtol=tol.rank, scale=scale, stop_when_stable=True)
    ranks += [ranks[-1]] * (3 - len(ranks))  # stable before A³: the higher powers agree
    r1, r2, r3 = ranks[:3]
    out: list[Check] = []
    geometric = n - r1.rank
    out.append(
        Check(
            "zero_geometric_multiplicity",
            geometric == m and not r1.ambiguous,
            _ambiguous_prefix(r1)
            + f"dim ker A = {geometric} (A has {r1.describe()}); Assumption 2 needs m = {m}",
            () if geometric == m else (0j,),
        )
    )
    ok3 = r2.rank == r3.rank and not (r2.ambiguous or r3.ambiguous)
    out.append(
        Check(
            "zero_jordan_blocks_at_most_2",
            ok3,
            _ambiguous_prefix(r2, r3)
            + f"rank A² = {r2.rank}, rank A³ = {r3.rank} (A²: {r2.describe()}; A³: "
            f"{r3.describe()})"
            + ("" if ok3 else ": the zero eigenvalue has a Jordan block of size 3 or more"),
            () if ok3 else (0j,),
        )
    )
    q = r1.rank - r2.rank
    algebraic = n - ranks[-1].rank
    near_zero = np.sort_complex(eigenvalues[np.abs(eigenvalues) <= tol.cluster * scale])
    if near_zero.size != algebraic or any(d.ambiguous for d in ranks[3:]):
        # eigenvalues that eig puts next to zero but the ranks do not count as zero: an
        # eigenvalue too small to tell from zero at these tolerances
        by_size = near_zero[np.argsort(-np.abs(near_zero))]
        extra = by_size[: max(near_zero.size - algebraic, 0)]
        which = (
            "eigenvalue(s) " + ", ".join(_fmt(z) for z in extra) + " can be told neither from "
            "zero nor from it: move them away from zero or set them exactly to zero"
            if extra.size
            else "the rank decisions of the higher powers are themselves ambiguous"
        )
        out.append(
            Check(
                "zero_algebraic_multiplicity",
                False,
                f"numerically ambiguous: A has {near_zero.size} eigenvalue(s) within "
                f"{tol.cluster * scale:.2e} of zero (Tolerances.cluster × max(1, ||A||)) but "
                f"the ranks of its powers count {algebraic} zero eigenvalue(s) (A^{len(ranks)}: "
                f"{ranks[-1].describe()}); {which}",
                tuple(complex(z) for z in extra) or (0j,),
            )
        )
    else:
        out.append(
            Check(
                "zero_algebraic_multiplicity",
                ok3 and algebraic == m + q,
                f"algebraic multiplicity {algebraic} = m + q with q = {q} Jordan block(s) of "
                "size 2"
                if ok3 and algebraic == m + q
                else f"algebraic multiplicity {algebraic}; Assumption 2 needs m + q = {m + q} "
                f"(m = {m} inputs, q = {q} Jordan block(s) of size 2)",
            )
        )
    others = [(mu, k) for mu, k in clusters if abs(mu) > tol.cluster * scale]
    off_axis = [mu for mu, _ in others if abs(mu.real) > tol.imaginary * scale]
    repeated = [mu for mu, k in others if k > 1]
    ok_other = not off_axis and not repeated
    detail = "non-zero eigenvalues " + (
        ", ".join(_fmt(complex(0, mu.imag)) for mu, _ in others) if others else "none"
    )
    if off_axis:
        detail = "eigenvalue(s) off the imaginary axis: " + ", ".join(_fmt(z) for z in off_axis)
    elif repeated:
        detail = "repeated non-zero eigenvalue(s): " + ", ".join(_fmt(z) for z in repeated)
    else:
        detail += " are simple and purely imaginary"
    out.append(
        Check("other_eigenvalues_simple_imaginary", ok_other, detail, tuple(off_axis + repeated))
    )
    return out


def classify(
    A: Any, B: Any, C: Any | None = None, *, tolerances: Tolerances | None = None
) -> ClassificationReport:
    """Classify the agent model ``x' = A x + B sat(u)``, ``y = C x``.

    Parameters
    ----------
    A, B : array_like
        System and input matrices, shapes ``(n, n)`` and ``(n, m)``.
    C : array_like, optional
        Output matrix, shape ``(p, n)``; omitted means full-state coupling (``C = I``).
    tolerances : Tolerances, optional
        Thresholds of the numerical decisions; see :class:`Tolerances`.

    Returns
    -------
    ClassificationReport
        Every check of every class, passed or failed, with its numbers.

    Raises
    ------
    DimensionError
        If the shapes are inconsistent.
    ValueError
        If an entry is complex, NaN or infinite.

    Examples
    --------
    >>> import scalesync as ss
    >>> report = ss.classify([[0, 1], [0, 0]], [[0], [1]], [[1, 0]])
    >>> report.kind
    'double_integrator'
    >>> report.classes
    ('double_integrator', 'mixed')
    """
    A, B, C = check_shapes(A, B, C)
    if tolerances is not None and not isinstance(tolerances, Tolerances):
        raise TypeError(
            f"`tolerances` must be a scalesync.Tolerances; got {type(tolerances).__name__}"
        )
    tol = tolerances or Tolerances()
    n, m = B.shape
    eigs, clusters = _clusters(A, tol)
    ctrb = _pbh(
        A, B, clusters, rtol=tol.rank, name="controllable", what="(A, B) controllable", dual=False
    )
    obsv = _pbh(
        A, C, clusters, rtol=tol.rank, name="observable", what="(C, A) observable", dual=True
    )
    checks = {
        "neutrally_stable": (ctrb, obsv, *_neutral_checks(A, clusters, tol)),
        "double_integrator": (*_double_integrator_checks(A, B, tol), ctrb, obsv),
        "mixed": (ctrb, obsv, *_mixed_checks(A, m, eigs, clusters, tol)),
    }
    classes = tuple(k for k in KINDS if all(c.passed for c in checks[k]))
    return ClassificationReport(
        kind=classes[0] if classes else None,
        classes=classes,
        checks=checks,
        eigenvalues=eigs,
        n_states=n,
        n_inputs=m,
        n_outputs=C.shape[0],
        tolerances=tol,
    )
