"""Communication networks: the :class:`Network` type and seeded generators."""

from ._generators import (
    erdos_renyi,
    forest,
    paper_network,
    path,
    random_tree,
    ring,
    scale_free,
    star,
)
from ._network import Network

__all__ = [
    "Network",
    "erdos_renyi",
    "forest",
    "paper_network",
    "path",
    "random_tree",
    "ring",
    "scale_free",
    "star",
]
