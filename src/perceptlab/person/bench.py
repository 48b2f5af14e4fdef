"""``make bench`` for paper 000: region-proposal time per 512x424 frame on one core.

The paper's preprocessing (point cloud, ground plane, labels, ground histogram,
clusters, boxes) takes 4 ms on one CPU core in C++; this measures our numpy version on
twin frames, single-threaded, as the median over frames and repeats.
"""

from __future__ import annotations

import time

import numpy as np


def run(quick: bool = False) -> dict:
    from threadpoolctl import threadpool_limits

    from perceptlab.person.proposals import RegionProposer
    from perceptlab.person.scenes import KINECT2
    from perceptlab.person.twin import full_frame, person_identities

    rng = np.random.default_rng(0)
    shapes = person_identities(4, rng)
    frames = [full_frame(shapes, rng) for _ in range(2 if quick else 6)]
    proposer = RegionProposer(KINECT2)
    times, n_props = [], []
    with threadpool_limits(limits=1):
        for _ in range(2 if quick else 5):
            for fr in frames:
                t0 = time.perf_counter()
                props = proposer.propose(fr.depth)
                times.append(time.perf_counter() - t0)
                n_props.append(len(props))
        known = []
        for fr in frames:
            from perceptlab.person.proposals import plane_from_pose

            t0 = time.perf_counter()
            proposer.propose(fr.depth, plane_from_pose(fr.T_cw))
            known.append(time.perf_counter() - t0)
    return {
        "proposal_ms_per_frame_512x424_1core": round(1000 * float(np.median(times)), 2),
        "proposal_ms_known_plane": round(1000 * float(np.median(known)), 2),
        "proposals_per_frame": float(np.mean(n_props)),
        "frames": len(frames),
        "paper_ms": 4.0,
    }
