"""baker.common.graph.connected_components against scipy's (an independent implementation)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components as scipy_components

from baker.common.graph import connected_components


def _scipy_by_first_node(n, a, b):
    graph = coo_matrix((np.ones(len(a), dtype=np.int8), (a, b)), shape=(n, n))
    count, label = scipy_components(graph, directed=False)
    _, first, inverse = np.unique(label, return_index=True, return_inverse=True)
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first)] = np.arange(len(first))
    return count, rank[inverse.reshape(-1)]


@pytest.mark.parametrize("n, edges, seed", [(1, 0, 0), (10, 0, 1), (50, 30, 2), (1000, 700, 3),
                                            (1000, 3000, 4), (20000, 19000, 5)])
def test_matches_scipy_on_random_graphs(n, edges, seed):
    rng = np.random.default_rng(seed)
    a, b = rng.integers(0, n, edges), rng.integers(0, n, edges)
    count, label = connected_components(n, a, b)
    want_count, want = _scipy_by_first_node(n, a, b)
    assert count == want_count
    np.testing.assert_array_equal(label, want)


def test_long_paths_and_stars_in_shuffled_order():
    """The shapes that need the most rounds: a path whose nodes are numbered at random, and a
    star; self-loops and repeated edges change nothing."""
    rng = np.random.default_rng(7)
    n = 50_000
    order = rng.permutation(n)
    a, b = order[:-1], order[1:]                       # one path through every node
    hub = np.zeros(99, dtype=np.int64) + n + 5
    leaves = n + 6 + np.arange(99)
    a = np.r_[a, hub, leaves[:3], 17, 17]
    b = np.r_[b, leaves, leaves[:3], 17, order[0]]
    count, label = connected_components(n + 200, a, b)
    want_count, want = _scipy_by_first_node(n + 200, a, b)
    assert count == want_count
    np.testing.assert_array_equal(label, want)
    assert (label[:n] == 0).all() and len(np.unique(label[n + 5:n + 105])) == 1


def test_bad_edges():
    with pytest.raises(ValueError, match="outside"):
        connected_components(3, [0], [3])
    with pytest.raises(ValueError, match="one length"):
        connected_components(3, [0, 1], [2])
