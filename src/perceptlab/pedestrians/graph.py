"""The OpenPose-18 skeleton graph and ST-GCN's spatial-configuration partitioning.

Paper 002, sections 3.5 and 4.3 (Figure 4.9), after Yan et al. (2018). Nodes are the 18
keypoints of Figure 3.8; edges are OpenPose's limbs (the hips hang from the neck). The
neck is the centre. For a root node w, its neighbours v (w itself included) fall into
K = 3 subsets by their hop distance to the centre: the root subset (as far as w: w
itself), the centripetal subset (closer to the centre) and the centrifugal subset
(farther away). Each subset's adjacency is normalised by the neighbourhood size of its
root, so a graph convolution averages rather than sums.

Two layouts (``layout`` of :func:`partitions` and of ST-GCN):

- ``"yan"`` (the default): the graph and rule as Yan et al. describe them — the hips hang
  on the neck, (1, 8) and (1, 11), hop distances are exact; the subsets hold 18 / 17 / 17
  non-zeros.
- ``"openpose-reference"``: the reference code's ``Graph(layout='openpose',
  strategy='spatial')`` (yysijie/st-gcn, ``net/utils/graph.py``): the hips hang on the
  shoulders, (2, 8) and (5, 11), and hop distances are computed with ``max_hop = 1``, so
  every joint two or more hops from the neck is at distance infinity; two such
  neighbours then count as "equally far" and fall in the root subset (the reference's
  subset 1 is root-hop-1 plus closer-to-the-neck), which gives 18 / 25 / 9 non-zeros.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from perceptlab.sim.body import OPENPOSE18

NUM_NODES = 18
CENTER = 1  # neck
EDGES = (
    (0, 1),
    (1, 2),
    (2, 3),
    (3, 4),
    (1, 5),
    (5, 6),
    (6, 7),
    (1, 8),
    (8, 9),
    (9, 10),
    (1, 11),
    (11, 12),
    (12, 13),
    (0, 14),
    (14, 16),
    (0, 15),
    (15, 17),
)
SUBSETS = ("root", "centripetal", "centrifugal")
# yysijie/st-gcn's openpose layout: the same limbs except the hips, which hang on the
# shoulders (2, 8) and (5, 11) instead of the neck
REFERENCE_EDGES = tuple(
    (a, b) if (a, b) not in ((1, 8), (1, 11)) else {(1, 8): (2, 8), (1, 11): (5, 11)}[(a, b)]
    for a, b in EDGES
)
LAYOUTS = ("yan", "openpose-reference")


def adjacency(edges=EDGES, n: int = NUM_NODES) -> np.ndarray:
    """0-1 symmetric adjacency (n, n) without self-loops."""
    A = np.zeros((n, n))
    for a, b in edges:
        if not (0 <= a < n and 0 <= b < n) or a == b:
            raise ValueError(f"edge ({a}, {b}) is not between two distinct nodes of {n}")
        A[a, b] = A[b, a] = 1.0
    return A


def hop_distance(A: np.ndarray, source: int) -> np.ndarray:
    """Breadth-first hop count (n,) from ``source``; inf for unreachable nodes."""
    dist = np.full(len(A), np.inf)
    dist[source] = 0
    queue = deque([source])
    while queue:
        u = queue.popleft()
        for v in np.flatnonzero(A[u]):
            if dist[v] == np.inf:
                dist[v] = dist[u] + 1
                queue.append(v)
    return dist


def spatial_partitions(edges=EDGES, n: int = NUM_NODES, center: int = CENTER) -> np.ndarray:
    """Normalised partitioned adjacency ``A`` (3, n, n) of the spatial configuration rule.

    ``A[k, v, w]`` is the weight with which root w gathers neighbour v in subset k
    (root, centripetal, centrifugal); every column sums over k to 1 (each root averages
    its 1-neighbourhood, itself included). Used as ``x_out[w] = sum_v x[v] A[k, v, w]``.
    """
    A = adjacency(edges, n)
    hop = hop_distance(A, center)
    if np.isinf(hop).any():
        raise ValueError(f"graph is not connected to the centre node {center}")
    hood = A + np.eye(n)
    out = np.zeros((3, n, n))
    for w in range(n):
        for v in np.flatnonzero(hood[:, w]):
            k = 0 if hop[v] == hop[w] else (1 if hop[v] < hop[w] else 2)
            out[k, v, w] = 1.0
    return out / hood.sum(0)[None, None, :]


def reference_partitions(
    edges=REFERENCE_EDGES, n: int = NUM_NODES, center: int = CENTER, max_hop: int = 1
) -> np.ndarray:
    """The reference code's spatial partitions (3, n, n), rule for rule.

    Hop distances are BFS distances truncated at ``max_hop`` (beyond: inf); the adjacency
    of every pair within ``max_hop`` (self-loops included) is column-normalised. Subset 0
    is the root itself (hop 0); for a neighbour j of root i, subset 1 takes j when it is
    as far from the centre as i (inf == inf included) or farther (the reference's
    ``a_root + a_close``), subset 2 when it is nearer (``a_further``). Note the order:
    subset 1 here is centrifugal, where :func:`spatial_partitions` puts centripetal.
    """
    A = adjacency(edges, n)
    hop = np.full((n, n), np.inf)
    for s in range(n):
        d = hop_distance(A, s)
        hop[s] = np.where(d <= max_hop, d, np.inf)
    hood = (hop <= max_hop).astype(float)
    norm = hood / hood.sum(0)[None, :]
    out = np.zeros((3, n, n))
    for i in range(n):  # root
        for j in range(n):  # neighbour
            if hop[j, i] == 0:
                out[0, j, i] = norm[j, i]
            elif hop[j, i] == 1:
                if hop[j, center] >= hop[i, center]:  # inf >= inf: "as far", the root part
                    out[1, j, i] = norm[j, i]
                else:
                    out[2, j, i] = norm[j, i]
    return out


def partitions(layout: str = "yan") -> np.ndarray:
    """The spatial partitions (3, 18, 18) of ``layout`` ("yan" or "openpose-reference")."""
    if layout == "yan":
        return spatial_partitions()
    if layout == "openpose-reference":
        return reference_partitions()
    raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")


def node_names() -> tuple[str, ...]:
    """The 18 OpenPose keypoint names in node order (node i of the graph is name i)."""
    return OPENPOSE18
