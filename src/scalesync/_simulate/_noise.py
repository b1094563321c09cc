"""``Noise``: what the sampled agents read is noisy, and their plants are disturbed.

Measurement noise enters where a digital controller reads its sensors: at its samples.
Each sample of each agent's ``ζ̄`` (its relative output measurement) gets independent
Gaussian noise. Process noise is a random input disturbance ``w_i``, drawn afresh at each
of the agent's samples and held until the next, as its input is: the agent runs
``x_i' = A x_i + B (σ(u_i) + w_i)``, while its controller knows only ``σ(u_i)``. Both are
drawn from the run's seed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Noise"]


def _intensity(value: Any, name: str) -> float:
    if isinstance(value, str | bool | np.bool_):
        raise ValueError(f"`{name}` must be a number >= 0 (a standard deviation); got {value!r}")
    try:
        out = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"`{name}` must be a number >= 0 (a standard deviation); got {value!r}"
        ) from exc
    if not (np.isfinite(out) and out >= 0.0):
        raise ValueError(
            f"`{name}` must be a finite number >= 0 (a standard deviation); got {value!r}"
        )
    return out


@dataclass(frozen=True)
class Noise:
    """Additive measurement noise on what each agent reads at its samples, and process
    noise on its plant's input.

    Parameters
    ----------
    measurement : float, default 0
        Standard deviation of the Gaussian noise added to every component of every
        sample of ``ζ̄_i`` (an agent's relative output measurement), independently; in the
        units of ``y``.
    process : float, default 0
        Standard deviation of the Gaussian disturbance ``w_i`` on every input channel of
        every agent, drawn at each of its samples and held until the next: the agent
        runs ``x_i' = A x_i + B (σ(u_i) + w_i)``. In the units of ``u``; a white
        disturbance of intensity ``q`` sampled every ``h`` corresponds to
        ``process = sqrt(q / h)``.

    Notes
    -----
    Noise needs ``sampling=``: it enters at the samples. With noise the synchronization
    error no longer goes to 0; it enters a band and stays there. ``sim.noise_band()``
    measures that band and when the error entered it.

    Examples
    --------
    >>> import scalesync as ss
    >>> ss.Noise(measurement=1e-3)
    Noise(measurement=0.001, process=0.0)
    """

    measurement: float = 0.0
    process: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "measurement", _intensity(self.measurement, "measurement"))
        object.__setattr__(self, "process", _intensity(self.process, "process"))

    def settings(self) -> dict[str, Any]:
        """What a result records about the noise."""
        return {"measurement": self.measurement, "process": self.process}
