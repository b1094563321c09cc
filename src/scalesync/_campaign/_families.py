"""The network families a campaign draws from, with their parameters."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import _network as networks
from .._network import Network

__all__ = ["FAMILIES", "Family"]


@dataclass(frozen=True)
class Family:
    """A generator of networks of any size ``N`` from a seed and parameters."""

    build: Callable[[int, np.random.SeedSequence, dict[str, Any]], Network]
    params: tuple[str, ...]
    sizes: tuple[int, ...] | None = None  # None: any size
    description: str = ""


def _paper(N: int, seed: np.random.SeedSequence, p: dict[str, Any]) -> Network:
    return networks.paper_network(1 if N == 3 else 2)


def _tree(N: int, seed: np.random.SeedSequence, p: dict[str, Any]) -> Network:
    extra = round(float(p.get("extra_edges_per_agent", 1.0)) * N)
    return networks.random_tree(N, extra_edges=extra, seed=seed)


def _forest(N: int, seed: np.random.SeedSequence, p: dict[str, Any]) -> Network:
    roots = max(1, min(N, int(p.get("n_roots", 3))))
    extra = round(float(p.get("extra_edges_per_agent", 0.5)) * N)
    return networks.forest(N, n_roots=roots, extra_edges=extra, seed=seed)


def _scale_free(hubs: str) -> Callable[[int, np.random.SeedSequence, dict[str, Any]], Network]:
    def build(N: int, seed: np.random.SeedSequence, p: dict[str, Any]) -> Network:
        return networks.scale_free(N, m=int(p.get("m", 2)), hubs=hubs, seed=seed)

    return build


def _erdos_renyi(N: int, seed: np.random.SeedSequence, p: dict[str, Any]) -> Network:
    mean_degree = float(p.get("mean_degree", 3.0 * np.log(max(N, 2))))
    return networks.erdos_renyi(N, min(1.0, mean_degree / max(N - 1, 1)), seed=seed)


FAMILIES: dict[str, Family] = {
    "paper": Family(_paper, (), (3, 10), "the paper's networks 1 (N=3) and 2 (N=10)"),
    "path": Family(lambda N, s, p: networks.path(N), (), None, "directed path"),
    "ring": Family(lambda N, s, p: networks.ring(N), (), None, "directed ring"),
    "star": Family(
        lambda N, s, p: networks.star(N, direction=str(p.get("direction", "out"))),
        ("direction",),
        None,
        "star around the root",
    ),
    "random_tree": Family(_tree, ("extra_edges_per_agent",), None, "random tree + extra edges"),
    "forest": Family(_forest, ("n_roots", "extra_edges_per_agent"), None, "several roots"),
    "scale_free": Family(_scale_free("send"), ("m",), None, "preferential attachment"),
    "scale_free_receive": Family(
        _scale_free("receive"), ("m",), None, "preferential attachment, hubs listen"
    ),
    "erdos_renyi": Family(_erdos_renyi, ("mean_degree",), None, "G(N, p) conditioned rooted"),
}
