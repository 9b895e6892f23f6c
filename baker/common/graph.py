"""Connected components of an undirected graph given as edge arrays, in numpy: the fans of
MikkTSpace's groups (baker.meshes.tangents), the UV charts of a mesh (baker.texels.charts.chart_ids,
baker.uvs.plan).  scipy.sparse.csgraph would do it too, but importing it costs a bake about
0.2–0.4 s, more than the components themselves at a million faces (start-up).

Hook and compress (Shiloach–Vishkin): every node points to a node of no larger index in its
component; each round hooks the root of the larger label of every edge still between two
trees under the smaller (np.minimum.at), then jumps pointers until every node points at its
root.  Every tree with an edge to another merges each round, so the trees with such edges at
least halve: O(log n) rounds of array passes.  A root is its component's smallest node.
"""

from __future__ import annotations

import numpy as np


def connected_components(n: int, a, b) -> tuple[int, np.ndarray]:
    """(count, labels (n,) int64) of the graph on nodes 0..n−1 with edges (a[i], b[i]):
    components numbered 0, 1, ... in the order of their smallest node, as
    `scipy.sparse.csgraph.connected_components` gives them once renumbered by first node."""
    a = np.asarray(a, dtype=np.int64).reshape(-1)
    b = np.asarray(b, dtype=np.int64).reshape(-1)
    if a.shape != b.shape:
        raise ValueError("connected_components: a and b must have one length")
    if len(a) and (min(a.min(), b.min()) < 0 or max(a.max(), b.max()) >= n):
        raise ValueError("connected_components: an edge names a node outside 0..n-1")
    root = np.arange(n, dtype=np.int64)
    while len(a):
        ra, rb = root[a], root[b]
        across = ra != rb
        if not across.all():
            a, b, ra, rb = a[across], b[across], ra[across], rb[across]
            if not len(a):
                break
        np.minimum.at(root, np.maximum(ra, rb), np.minimum(ra, rb))    # hook roots
        while True:                                                      # compress
            jumped = root[root]
            if np.array_equal(jumped, root):
                break
            root = jumped
    is_root = root == np.arange(n)
    rank = np.cumsum(is_root) - 1
    return int(is_root.sum()), rank[root]
