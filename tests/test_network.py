"""Networks: the paper's conventions, Definition 1, generators, and scale."""

import networkx as nx
import numpy as np
import pytest
from scipy import sparse

import scalesync as ss
from scalesync import networks


def test_laplacian_convention_rows_sum_to_zero_in_degree_on_diagonal():
    # a_10 = 2 (1 receives from 0), a_21 = 3, a_20 = 0.5
    net = ss.Network.from_edges(3, [(0, 1, 2.0), (1, 2, 3.0), (0, 2, 0.5)], roots=[0])
    L = net.laplacian().toarray()
    np.testing.assert_allclose(L.sum(axis=1), 0.0)
    np.testing.assert_allclose(np.diag(L), [0.0, 2.0, 3.5])
    assert L[1, 0] == -2.0 and L[2, 1] == -3.0 and L[0, 1] == 0.0
    Lbar = net.expanded_laplacian().toarray()
    np.testing.assert_allclose(Lbar - L, np.diag([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(net.in_degree, [0.0, 2.0, 3.5])


def test_three_constructors_agree():
    edges = [(0, 1, 1.5), (1, 2, 1.0), (2, 0, 0.25), (0, 2, 2.0)]
    a = ss.Network.from_edges(3, edges, roots=[0])
    adj = np.zeros((3, 3))
    for j, i, w in edges:
        adj[i, j] = w
    b = ss.Network.from_adjacency(adj, roots=[0])
    g = nx.DiGraph()
    g.add_weighted_edges_from(edges)
    c = ss.Network.from_networkx(g, roots=[0])
    for net in (b, c):
        np.testing.assert_array_equal(net.adjacency.toarray(), a.adjacency.toarray())
    back = ss.Network.from_networkx(a.to_networkx(), roots=[0])
    np.testing.assert_array_equal(back.adjacency.toarray(), adj)


def test_networkx_labels_and_undirected_graphs():
    g = nx.Graph()
    g.add_edge("a", "b")
    g.add_edge("b", "c")
    net = ss.Network.from_networkx(g, roots=["c"])
    assert net.labels == ("a", "b", "c") and net.roots == (2,)
    assert net.n_edges == 4
    with pytest.raises(ss.NetworkError, match=r"root\(s\) \['z'\] are not nodes"):
        ss.Network.from_networkx(g, roots=["z"])


def test_eigenvalues_of_expanded_laplacian_have_positive_real_part():
    for net in (networks.paper_network(1), networks.paper_network(2)):
        assert net.eigenvalues().real.min() > 0
    # paper network 2: min Re λ(L̄) ≈ 0.077 (the settling-time floor of the notes)
    assert networks.paper_network(2).eigenvalues().real.min() == pytest.approx(0.077, abs=5e-3)


def test_several_roots_without_spanning_tree_are_valid():
    net = ss.Network.from_edges(4, [(0, 1), (2, 3)], roots=[0, 2])
    assert net.unreachable().size == 0
    # no spanning tree: L has a double zero eigenvalue; L̄ is still invertible
    L = net.laplacian().toarray()
    assert np.sum(np.abs(np.linalg.eigvals(L)) < 1e-12) == 2
    assert np.linalg.eigvals(net.expanded_laplacian().toarray()).real.min() > 0


def test_unreachable_nodes_are_listed_with_a_fix():
    with pytest.raises(
        ss.NetworkError, match=r"2 node\(s\) are not reachable .* 2, 3.*add an edge"
    ) as info:
        ss.Network.from_edges(4, [(0, 1), (2, 3), (3, 2)], roots=[0])
    assert info.value.unreachable == (2, 3)


@pytest.mark.parametrize(
    ("edges", "roots", "match"),
    [
        ([(0, 1, -1.0)], [0], r"negative weight -1"),
        ([(0, 1, np.nan)], [0], r"weights must be finite"),
        ([(1, 1, 1.0), (0, 1, 1.0)], [0], r"self-loop at node 1"),
        ([(0, 1), (0, 1)], [0], r"appears more than once"),
        ([(0, 5)], [0], r"outside 0\.\.1"),
        ([(0, 1)], [], r"root set is empty"),
        ([(0, 1)], [7], r"not nodes of a network with N=2"),
    ],
)
def test_bad_edges(edges, roots, match):
    with pytest.raises(ss.NetworkError, match=match):
        ss.Network.from_edges(2, edges, roots=roots)


def test_bad_adjacency():
    with pytest.raises(ss.NetworkError, match=r"self-loops are not allowed"):
        ss.Network.from_adjacency([[1.0, 0.0], [1.0, 0.0]], roots=[0])
    with pytest.raises(ss.NetworkError, match=r"non-negative; a_10 = -2"):
        ss.Network.from_adjacency([[0.0, 0.0], [-2.0, 0.0]], roots=[0])
    with pytest.raises(ss.NetworkError, match=r"NaN or inf"):
        ss.Network.from_adjacency([[0.0, 0.0], [np.nan, 0.0]], roots=[0])
    with pytest.raises(ss.DimensionError, match=r"square matrix"):
        ss.Network.from_adjacency(np.zeros((2, 3)), roots=[0])
    with pytest.raises(ss.DimensionError, match=r"\(j, i\) or \(j, i, w\)"):
        ss.Network.from_edges(2, [(0, 1, 1.0, 4.0)], roots=[0])


def test_paper_networks_as_documented():
    n1 = networks.paper_network(1)
    src, dst, _ = n1.edges()
    assert sorted(zip(src.tolist(), dst.tolist(), strict=True)) == [(0, 1), (1, 2), (2, 0)]
    n2 = networks.paper_network(2)
    assert n2.n_agents == 10 and n2.n_edges == 15 and n2.roots == (0,)
    with pytest.raises(ValueError, match="networks 1 and 2"):
        networks.paper_network(3)


GENERATORS = {
    "path": lambda N, s: networks.path(N),
    "ring": lambda N, s: networks.ring(N),
    "star": lambda N, s: networks.star(N),
    "star_both": lambda N, s: networks.star(N, direction="both"),
    "random_tree": lambda N, s: networks.random_tree(N, extra_edges=N, seed=s),
    "scale_free": lambda N, s: networks.scale_free(N, m=2, seed=s),
    "scale_free_receive": lambda N, s: networks.scale_free(N, m=2, hubs="receive", seed=s),
    "erdos_renyi": lambda N, s: networks.erdos_renyi(N, 3 * np.log(N) / N, seed=s),
    "forest": lambda N, s: networks.forest(N, n_roots=3, extra_edges=N // 2, seed=s),
}


@pytest.mark.parametrize("family", sorted(GENERATORS))
@pytest.mark.parametrize("N", [5, 200])
def test_generators_are_rooted_and_seeded(family, N):
    net = GENERATORS[family](N, 3)
    again = GENERATORS[family](N, 3)
    assert net.n_agents == N and net.unreachable().size == 0
    assert (net.adjacency != again.adjacency).nnz == 0
    assert net.adjacency.diagonal().max() == 0.0
    assert np.all(net.adjacency.data == 1.0)


def test_different_seeds_give_different_networks():
    a = networks.random_tree(100, extra_edges=50, seed=1)
    b = networks.random_tree(100, extra_edges=50, seed=2)
    assert (a.adjacency != b.adjacency).nnz > 0


def test_random_generators_require_a_seed():
    with pytest.raises(ValueError, match="`seed` is required"):
        networks.random_tree(10)


def test_scale_free_has_hubs():
    net = networks.scale_free(20000, m=2, seed=0)
    out_degree = np.asarray(net.adjacency.sum(axis=0)).ravel()
    # preferential attachment: the largest hub is far above the mean out-degree (≈ 2)
    assert out_degree.max() > 50
    listen = networks.scale_free(20000, m=2, hubs="receive", seed=0)
    assert listen.in_degree.max() > 50


def test_forest_keeps_the_trees_apart():
    net = networks.forest(50, n_roots=4, extra_edges=40, seed=0)
    assert net.roots == (0, 1, 2, 3)
    assert net.in_degree[:4].max() == 0.0


def test_erdos_renyi_too_sparse_is_explained():
    with pytest.raises(ss.NetworkError, match=r"increase `p`"):
        networks.erdos_renyi(200, 0.001, seed=0, max_tries=3)


def test_a_million_agents_sparse_throughout():
    net = networks.random_tree(10**6, extra_edges=2 * 10**6, seed=0)
    assert net.n_agents == 10**6 and net.n_edges > 2.9 * 10**6
    Lbar = net.expanded_laplacian()
    assert sparse.issparse(Lbar) and Lbar.nnz == net.n_edges + 10**6
    with pytest.raises(ValueError, match="too large"):
        net.eigenvalues()


def test_settling_floor():
    net = networks.paper_network(2)
    lam = net.eigenvalues().real.min()
    assert net.settling_floor(1e-3) == pytest.approx(np.log(1e3) / lam)
    assert net.settling_floor(1e-3) == pytest.approx(90, abs=1)  # the floor of the notes
    with pytest.raises(ValueError, match=r"`tol` must lie in \(0, 1\)"):
        net.settling_floor(2.0)
    big = networks.random_tree(6000, extra_edges=6000, seed=0)
    floor = big.settling_floor(1e-3)
    assert floor is None or floor > 0


@pytest.mark.parametrize(
    "make",
    [
        lambda s: ss.networks.scale_free(300, m=2, seed=s),
        lambda s: ss.networks.scale_free(300, m=2, hubs="receive", seed=s),
        lambda s: ss.networks.random_tree(200, extra_edges=150, seed=s),
        lambda s: ss.networks.forest(150, n_roots=3, extra_edges=40, seed=s),
    ],
)
def test_spectral_radius_bound_holds_and_sees_hubs_that_receive(make):
    for seed in range(3):
        net = make(seed)
        radius = np.abs(np.linalg.eigvals(net.expanded_laplacian().toarray())).max()
        bound = net.spectral_radius_bound()
        assert radius <= bound * (1 + 1e-12)
        # never looser than the row bound, and as good as the column bound
        inn, out = net.in_degree, net.out_degree
        assert bound <= (2 * inn + net.iota).max()
        assert bound <= (inn + net.iota + out).max()
    if net.in_degree.max() > 3 * net.out_degree.max():  # hubs receive: within 1.5× of ρ
        assert bound < 1.5 * radius
