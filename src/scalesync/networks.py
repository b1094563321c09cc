"""Communication networks: :class:`~scalesync.Network` and seeded generators of rooted
directed networks (each in the class of Definition 1), and the paper's two networks:
:func:`paper_network`, :func:`path`, :func:`ring`, :func:`star`, :func:`random_tree`,
:func:`forest`, :func:`scale_free`, :func:`erdos_renyi`."""

from ._network import *  # noqa: F403  (the public names of the private package)
from ._network import __all__ as __all__
