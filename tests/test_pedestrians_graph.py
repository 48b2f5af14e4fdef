"""OpenPose-18 graph and the spatial-configuration partitioning (paper 002, 4.3, Fig. 4.9)."""

import numpy as np
import pytest
import scipy.sparse.csgraph as csgraph

from perceptlab.pedestrians.graph import CENTER, EDGES, adjacency, hop_distance, spatial_partitions


def test_graph_is_a_tree_over_18_joints_centred_on_the_neck():
    A = adjacency()
    assert A.shape == (18, 18) and np.allclose(A, A.T) and A.sum() == 2 * 17
    assert CENTER == 1
    peer = csgraph.shortest_path(A, unweighted=True, indices=CENTER)  # scipy as the peer
    np.testing.assert_array_equal(hop_distance(A, CENTER), peer)


def test_partitions_sort_neighbours_by_distance_to_the_centre():
    P = spatial_partitions()
    assert P.shape == (3, 18, 18)
    np.testing.assert_allclose(P.sum(axis=(0, 1)), 1.0)  # every root averages its neighbourhood
    # right elbow (3): itself (root), right shoulder (2) nearer the neck, right wrist (4) farther
    assert np.flatnonzero(P[0, :, 3]).tolist() == [3]
    assert np.flatnonzero(P[1, :, 3]).tolist() == [2]
    assert np.flatnonzero(P[2, :, 3]).tolist() == [4]
    np.testing.assert_allclose(P[:, [2, 3, 4], 3].sum(), 1.0)
    assert np.allclose(P[1, :, 3][[2]], 1 / 3)
    # the neck has no centripetal neighbour; everything around it is centrifugal
    assert P[1, :, CENTER].sum() == 0
    assert sorted(np.flatnonzero(P[2, :, CENTER])) == [0, 2, 5, 8, 11]
    # a leaf (left ear, 17) only looks inwards
    assert P[2, :, 17].sum() == 0 and np.flatnonzero(P[1, :, 17]).tolist() == [15]
    assert np.allclose(np.diagonal(P[0]), [1 / (1 + adjacency()[w].sum()) for w in range(18)])


def test_bad_edges_are_rejected():
    with pytest.raises(ValueError, match="edge"):
        adjacency(((0, 0),))
    with pytest.raises(ValueError, match="not connected"):
        spatial_partitions(EDGES[:-1])


def _reference_graph_as_published():
    """yysijie/st-gcn net/utils/graph.py (layout 'openpose', strategy 'spatial',
    max_hop 1), transcribed with its own matrix-power hop distances."""
    n, center, max_hop = 18, 1, 1
    links = [(4, 3), (3, 2), (7, 6), (6, 5), (13, 12), (12, 11), (10, 9), (9, 8), (11, 5)]
    links += [(8, 2), (5, 1), (2, 1), (0, 1), (15, 0), (14, 0), (17, 15), (16, 14)]
    A = np.zeros((n, n))
    for i, j in links + [(i, i) for i in range(n)]:
        A[j, i] = A[i, j] = 1
    hop = np.zeros((n, n)) + np.inf
    reach = [np.linalg.matrix_power(A, d) for d in range(max_hop + 1)]
    for d in range(max_hop, -1, -1):
        hop[reach[d] > 0] = d
    adj = (hop <= max_hop).astype(float)
    norm = adj / adj.sum(0)
    out = []
    for h in range(max_hop + 1):
        root, close, further = (np.zeros((n, n)) for _ in range(3))
        for i in range(n):
            for j in range(n):
                if hop[j, i] == h:
                    if hop[j, center] == hop[i, center]:
                        root[j, i] = norm[j, i]
                    elif hop[j, center] > hop[i, center]:
                        close[j, i] = norm[j, i]
                    else:
                        further[j, i] = norm[j, i]
        out += [root] if h == 0 else [root + close, further]
    return np.stack(out)


def test_reference_layout_matches_the_reference_code_and_counts_18_25_9():
    from perceptlab.pedestrians.graph import REFERENCE_EDGES, partitions

    ref = partitions("openpose-reference")
    assert [(ref[k] > 0).sum() for k in range(3)] == [18, 25, 9]
    np.testing.assert_allclose(ref, _reference_graph_as_published())
    assert (2, 8) in REFERENCE_EDGES and (1, 8) not in REFERENCE_EDGES
    yan = partitions("yan")
    assert [(yan[k] > 0).sum() for k in range(3)] == [18, 17, 17]
    np.testing.assert_allclose(yan, spatial_partitions())
    with pytest.raises(ValueError, match="layout must be one of"):
        partitions("coco")
