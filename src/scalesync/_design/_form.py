"""What a controller in the general form of Problem 1 does with its matrices: one base for
the continuous-time :class:`~scalesync.Controller` and the sampled
:class:`~scalesync.DiscreteController`."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._saturation import saturate
from ._checks import Matrix

__all__ = ["ControllerForm"]


class ControllerForm:
    """What a controller in the general form of Problem 1 does with its matrices, in
    continuous time (:class:`Controller`) and on a digital clock (``DiscreteController``):
    its first four matrices ``(X, Y, Z, W)`` in :attr:`_matrices` map ``x_c``, ``σ(u)``,
    ``ζ̄`` and ``ζ̂``; ``F_c``, ``H_c`` and ``E_c`` give ``u`` and ``ξ``."""

    _matrices: ClassVar[tuple[str, ...]]
    F_c: Matrix
    H_c: Matrix
    E_c: Matrix
    saturation: float

    def __post_init__(self) -> None:
        for name in self._matrices:
            arr = np.array(getattr(self, name), dtype=np.float64)
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    @property
    def n_c(self) -> int:
        """Dimension of the controller state ``x_c``."""
        return int(getattr(self, self._matrices[0]).shape[0])

    def input(self, x_c: ArrayLike) -> NDArray[np.float64]:
        """The control input ``u = F_c x_c`` (before saturation)."""
        return self.F_c @ np.asarray(x_c, dtype=np.float64)

    def message(self, x_c: ArrayLike) -> NDArray[np.float64]:
        """What the agent sends to its neighbours: ``ξ = H_c x_c + E_c σ(u)``."""
        x_c = np.asarray(x_c, dtype=np.float64)
        return self.H_c @ x_c + self.E_c @ saturate(self.input(x_c), self.saturation)

    def _affine(
        self, x_c: ArrayLike, zeta_bar: ArrayLike, zeta_hat: ArrayLike
    ) -> NDArray[np.float64]:
        """``X x_c + Y σ(F_c x_c) + Z ζ̄ + W ζ̂`` with the first four matrices."""
        X, Y, Z, W = (getattr(self, k) for k in self._matrices[:4])
        x_c = np.asarray(x_c, dtype=np.float64)
        sat_u = saturate(self.input(x_c), self.saturation)
        return (
            X @ x_c
            + Y @ sat_u
            + Z @ np.asarray(zeta_bar, dtype=np.float64)
            + W @ np.asarray(zeta_hat, dtype=np.float64)
        )

    def to_dict(self) -> dict[str, Any]:
        raise NotImplementedError

    def save(self, path: str | Path) -> Path:
        """Write :meth:`to_dict` as JSON to ``path`` (atomically) and return the path."""
        from .._files import atomic_path

        path = Path(path)
        with atomic_path(path, suffix=".json") as tmp:
            tmp.write_text(json.dumps(self.to_dict(), indent=2))
        return path
