"""The OpenPose-18 skeleton graph and ST-GCN's spatial-configuration partitioning.

Paper 002, sections 3.5 and 4.3 (Figure 4.9), after Yan et al. (2018). Nodes are the 18
keypoints of Figure 3.8; edges are OpenPose's limbs (the hips hang from the neck). The
neck is the centre. For a root node w, its neighbours v (w itself included) fall into
K = 3 subsets by their hop distance to the centre: the root subset (as far as w: w
itself), the centripetal subset (closer to the centre) and the centrifugal subset
(farther away). Each subset's adjacency is normalised by the neighbourhood size of its
root, so a graph convolution averages rather than sums.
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


def node_names() -> tuple[str, ...]:
    return OPENPOSE18
