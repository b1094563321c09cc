"""Each agent's random numbers: three streams of Park-Miller's minimal standard generator.

A sampled run draws each agent's jitter (stream 0), noise (stream 1) and link failures
(stream 2) from its own streams, seeded by the host from the run's seed: the numbers an
agent draws do not depend on the order in which agents are processed, and the compiled
kernel and plain Python draw the same ones. Everything after the ``kernel`` line is kernel
code (see :mod:`._cache`).
"""

from __future__ import annotations

import math

from numba import njit

__all__: list[str] = []

# --- kernel ---

#: Park-Miller's minimal standard generator, for each agent's jitter: its products stay
#: below 2^47, exact in float64, so the compiled kernel and plain Python draw the same.
MODULUS = 2147483647.0
MULTIPLIER = 48271.0


@njit(cache=True, inline="always")
def uniform(rng, i, k):
    """The next number of agent i's stream k (0: jitter, 1: noise, 2: links), uniform
    on (0, 1)."""
    rng[i, k] = (rng[i, k] * MULTIPLIER) % MODULUS
    return rng[i, k] / MODULUS


@njit(cache=True, inline="always")
def draw(rng, i, jitter):
    """The next jitter of agent i, uniform on [0, jitter)."""
    if jitter <= 0.0:
        return 0.0
    return jitter * uniform(rng, i, 0)


@njit(cache=True, inline="always")
def normal(rng, i):
    """A standard normal number from agent i's noise stream (Box-Muller)."""
    u1 = uniform(rng, i, 1)
    u2 = uniform(rng, i, 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)
