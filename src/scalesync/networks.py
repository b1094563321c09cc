"""Communication networks: :class:`~scalesync.Network` and seeded generators of rooted
directed networks (each in the class of Definition 1), and the paper's two networks."""

from ._network import (
    Network,
    erdos_renyi,
    forest,
    paper_network,
    path,
    random_tree,
    ring,
    scale_free,
    star,
)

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
