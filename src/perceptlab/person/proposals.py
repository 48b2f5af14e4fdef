"""Depth region proposals, paper 000 section III (after the candidate generator of its [7]).

depth image -> point cloud -> ground plane by RANSAC -> each point labelled *ground*,
*object* or *fixed structure* (persons stand on the ground and have free space above
their heads, so anything reaching above ``fixed_height`` is structure, not a candidate)
-> object points projected onto a 2D histogram in the ground plane -> connected clusters
of cells -> each cluster back-projected to its encasing image box -> a background-free
depth patch (the box's depth crop plus the cluster's mask).

All lengths in metres, depth images (H, W) float in metres with 0 = no return, boxes
``(x0, y0, x1, y1)`` in pixels, half-open. The plane is ``(n, d)`` in the camera frame
with unit normal ``n`` pointing up, so the height of a point ``p`` is ``n . p + d``
(estimated in :mod:`perceptlab.person.ground`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from perceptlab.person.ground import _cross3, _ImagePoints, plane_from_pose, ransac_ground_plane
from perceptlab.scratch import Scratch
from perceptlab.sim import PinholeCamera

__all__ = [
    "GROUND",
    "OBJECT",
    "STRUCTURE",
    "Proposal",
    "RegionProposer",
    "label_points",
    "match_persons",
    "plane_from_pose",
    "proposal_recall",
    "ransac_ground_plane",
]

GROUND, OBJECT, STRUCTURE = 1, 2, 3  # point labels (0: no return)
_SQUARE3 = np.ones((3, 3), np.uint8)


@dataclass
class Proposal:
    """One region of interest: its image ``box``, the cluster ``mask`` inside the box
    (bool, (y1-y0, x1-x0)), the number of points and their mean depth (m)."""

    box: tuple[int, int, int, int]
    mask: np.ndarray
    n_points: int
    mean_depth: float

    def patch(self, depth: np.ndarray) -> np.ndarray:
        """The background-free depth patch: the box's crop, zero outside the cluster."""
        x0, y0, x1, y1 = self.box
        return np.where(self.mask, depth[y0:y1, x0:x1], 0).astype(depth.dtype)


def _ray_dot(u: np.ndarray, v: np.ndarray, a: np.ndarray, out=None) -> np.ndarray:
    """(H, W) dot products of every pixel's ray ``(u, v, 1)`` with the 3-vector ``a``."""
    return np.add((u * a[0])[None, :], (v * a[1] + a[2])[:, None], out=out)


def _grid_clusters(counts: np.ndarray, structure: np.ndarray, min_cell_points: int):
    """Clusters of the ground histogram, (n1, n2) int32 ids from 1 (0: none): the
    8-connected cells with at least ``min_cell_points`` object points that are not
    within one cell of a structure cell (``counts``, ``structure``: (n1, n2) counts).

    One cell of margin, because a wall's lower points can fall into the cell beside its
    top points (perspective, depth noise), and must not survive as an "object": a 3x3
    binary dilation with nothing beyond the grid. OpenCV's dilation and its Wu labelling
    give the same grids as ``scipy.ndimage``'s (Wu numbers the clusters in raster order
    of their first cell, as ``ndimage.label`` does), in a fifth of the time."""
    fixed = cv2.dilate((structure > 0).view(np.uint8), _SQUARE3).view(bool)
    occupied = (counts >= min_cell_points) & ~fixed
    return cv2.connectedComponentsWithAlgorithm(occupied.view(np.uint8), 8, cv2.CV_32S, cv2.CCL_WU)[
        1
    ]


def label_points(
    heights: np.ndarray, valid: np.ndarray, *, ground_tol: float = 0.1, fixed_height: float = 2.3
) -> np.ndarray:
    """Point labels (same shape): GROUND below ``ground_tol``, STRUCTURE above
    ``fixed_height``, OBJECT in between, 0 where there is no return."""
    lab = np.full(np.shape(heights), OBJECT, np.uint8)
    lab[heights > fixed_height] = STRUCTURE
    lab[heights < ground_tol] = GROUND  # ground wins where the two bounds overlap
    lab[~np.asarray(valid, bool)] = 0
    return lab


@dataclass
class RegionProposer:
    """The candidate generator as an estimator: ``propose(depth) -> list[Proposal]``.

    ``cell`` is the ground-histogram cell size (m), ``min_cell_points`` the points a
    cell needs to count as occupied, ``min_points`` / ``min_top`` drop clusters with too
    few points or lower than ``min_top`` m. ``plane`` None estimates the ground by RANSAC
    on every frame (seeded by ``seed``); a known plane (n, d) skips it.

    A proposer writes each frame's arrays into memory it keeps (a
    :class:`~perceptlab.scratch.Scratch` stack), so a frame allocates little: one proposer
    per thread.
    """

    camera: PinholeCamera
    cell: float = 0.1
    min_cell_points: int = 3
    min_points: int = 40
    min_top: float = 0.4
    ground_tol: float = 0.1
    fixed_height: float = 2.3
    max_range: float = 12.0
    seed: int = 0
    # per-column and per-row ray coordinates (u, v) of the camera, computed once; the
    # arrays a frame's pipeline writes into, kept across frames
    _uv: tuple | None = field(default=None, init=False, repr=False, compare=False)
    _scratch: Scratch = field(default_factory=Scratch, init=False, repr=False, compare=False)

    def _pixel_rays(self) -> tuple[np.ndarray, np.ndarray]:
        """``(u (W,), v (H,))``: the ray through pixel (row, col) is (u[col], v[row], 1)."""
        if self._uv is None:
            cam = self.camera
            self._uv = (
                (np.arange(cam.width) - cam.cx) / cam.fx,
                (np.arange(cam.height) - cam.cy) / cam.fy,
            )
        return self._uv

    def _valid(self, depth) -> tuple[np.ndarray, np.ndarray]:
        """``depth`` as float32 (H, W), checked against the camera, and its valid pixels
        (an array of the open scratch frame)."""
        depth = np.asarray(depth, np.float32)
        cam = self.camera
        if depth.shape != (cam.height, cam.width):
            raise ValueError(f"depth shape {depth.shape} != camera {(cam.height, cam.width)}")
        ws = self._scratch
        valid = np.greater(depth, 0, out=ws.empty(depth.shape, bool))
        with ws.frame():
            valid &= np.less(depth, self.max_range, out=ws.empty(depth.shape, bool))
        return depth, valid

    def _ransac(self, depth, valid) -> tuple[np.ndarray, float]:
        u, v = self._pixel_rays()
        rng = np.random.default_rng(self.seed)
        return ransac_ground_plane(_ImagePoints(u, v, depth, valid), rng, scratch=self._scratch)

    def ground_plane(self, depth: np.ndarray) -> tuple[np.ndarray, float]:
        """The ground plane (n, d) that ``propose`` estimates by RANSAC for this frame."""
        with self._scratch.frame():
            return self._ransac(*self._valid(depth))

    def propose(self, depth: np.ndarray, plane=None, *, return_labels: bool = False):
        """Region proposals of one depth frame (H, W) in metres; see the module docstring.

        With ``return_labels`` also returns the per-pixel point labels and cluster ids.
        """
        # the frame's arrays live on the proposer's stack (what it returns is new)
        with self._scratch.frame() as ws:
            depth, valid = self._valid(depth)
            if plane is None:
                plane = self._ransac(depth, valid)
            n, d = plane
            n = np.asarray(n, float)
            # every per-pixel quantity is depth times a ray's dot product: no (H, W, 3) cloud
            u, v = self._pixel_rays()
            heights = _ray_dot(u, v, n, out=ws.empty(depth.shape))
            heights *= depth  # in place: the same products as depth * ray_dot, one buffer
            heights += d
            # points above the ground band (object or fixed structure): the label image's
            # ``labels >= OBJECT`` without building it (it is built only when asked for)
            above = np.greater_equal(heights, self.ground_tol, out=ws.empty(depth.shape, bool))
            above &= valid
            points, ids = self._clusters(depth, heights, above, n)
            props = self._boxes(depth, heights, points, ids)
            if not return_labels:
                return props
            labels = label_points(
                heights, valid, ground_tol=self.ground_tol, fixed_height=self.fixed_height
            )
        clusters = np.zeros(depth.shape, np.int32)
        clusters.ravel()[points] = ids
        return props, labels, clusters

    def _clusters(self, depth, heights, above: np.ndarray, n: np.ndarray):
        """The clustered object points from the ground histogram of object points;
        ``above`` (H, W): the points above the ground band. Returns their flat pixel
        indices (ascending, so in row-major order) and cluster ids (>= 1), new arrays."""
        # two in-plane axes: the camera's viewing direction and the right, both flattened
        e1 = np.array([0.0, 0.0, 1.0]) - n[2] * n
        e1 /= np.linalg.norm(e1)
        e2 = _cross3(n, e1)
        r = self.max_range
        n1, n2 = int(np.ceil(r / self.cell)), int(np.ceil(2 * r / self.cell))
        m1, m2 = n1 + 1, n2 + 1  # the grid with one more row and column: the points off it
        u, v = self._pixel_rays()
        with self._scratch.frame() as ws:
            # the object and structure points' pixels; indices stay intp, since np.take
            # converts any other index type into a new array first (and with mode "clip"
            # it writes into ``out`` directly)
            sel = np.flatnonzero(above)
            k, width = len(sel), depth.shape[1]
            rows = np.floor_divide(sel, width, out=ws.empty(k, np.intp))
            cols = np.multiply(rows, width, out=ws.empty(k, np.intp))
            np.subtract(sel, cols, out=cols)
            # ground-plane cell of every object or structure point: a ray's dot product
            # with an axis is a column's term plus a row's (the same sums as _ray_dot)
            ij = ws.empty((2, k), np.int32)
            with ws.frame():
                col_terms = np.multiply.outer([e1[0], e2[0]], u)
                a = np.take(col_terms, cols, axis=1, mode="clip", out=ws.empty((2, k)))
                row_terms = np.multiply.outer([e1[1], e2[1]], v) + [[e1[2]], [e2[2]]]
                with ws.frame():
                    a += np.take(row_terms, rows, axis=1, mode="clip", out=ws.empty((2, k)))
                with ws.frame():
                    a *= np.take(depth.ravel(), sel, mode="clip", out=ws.empty(k, np.float32))
                a[1] += r
                a /= self.cell
                # within a few grid sizes of it (depths are under max_range): 32 bits hold them
                np.copyto(ij, np.floor(a, out=a), casting="unsafe")
            # an index off the grid goes to its extra row or column: read as unsigned, a
            # negative one is past the grid's end too
            np.minimum(ij.view(np.uint32), np.array([[n1], [n2]], np.uint32),
                       out=ij.view(np.uint32))  # fmt: skip
            cell = np.multiply(ij[0], m2, out=ws.empty(k, np.intp))  # an index: intp
            cell += ij[1]
            # the structure points (labelled STRUCTURE) are counted in a second grid behind
            # the first, so that one histogram holds both
            with ws.frame():
                point_h = np.take(heights.ravel(), sel, mode="clip", out=ws.empty(k))
                structure = np.greater(point_h, self.fixed_height, out=ws.empty(k, bool))
                np.add(cell, m1 * m2, out=cell, where=structure)
            hist = np.bincount(cell, minlength=2 * m1 * m2).reshape(2, m1, m2)[:, :n1, :n2]
            # a point's cluster by its cell; off the grid and in the structure grid: none (0)
            cell_id = ws.empty((2, m1, m2), np.int32)
            cell_id[0, :n1, :n2] = _grid_clusters(hist[0], hist[1], self.min_cell_points)
            cell_id[0, n1], cell_id[0, :, n2], cell_id[1] = 0, 0, 0
            ids = np.take(cell_id.ravel(), cell, mode="clip", out=ws.empty(k, np.int32))
            keep = np.greater(ids, 0, out=ws.empty(k, bool))
            return sel[keep], ids[keep]

    def _boxes(self, depth, heights, points: np.ndarray, ids: np.ndarray):
        """Proposals of the clusters with enough points reaching high enough, from the
        clustered points' flat indices ``points`` (ascending) and ids ``ids``.

        A stable sort by id puts each cluster's points together, still in row-major
        order, so its first and last point give the box's rows, segment reductions its
        columns and top, and its points alone its mask and mean depth: no pass over the
        id image (cheaper than ``ndimage.find_objects``' scan of it)."""
        count = np.bincount(ids)
        end = np.cumsum(count)
        start = end - count
        top = np.full(len(count), -np.inf)
        x0, x1 = np.zeros(len(count), np.int64), np.zeros(len(count), np.int64)
        nonempty = np.flatnonzero(count)
        # ids are fewer than the grid's cells: as 16-bit keys numpy sorts them by radix
        key = ids.astype(np.uint16) if len(count) <= 1 << 16 else ids
        order = np.argsort(key, kind="stable")
        k, width = len(points), depth.shape[1]
        props = []
        with self._scratch.frame() as ws:
            pts = np.take(points, order, mode="clip", out=ws.empty(k, points.dtype))
            rows = np.floor_divide(pts, width, out=ws.empty(k, pts.dtype))
            cols = np.multiply(rows, width, out=ws.empty(k, pts.dtype))
            np.subtract(pts, cols, out=cols)
            if len(nonempty):
                seg = start[nonempty]
                with ws.frame():
                    point_h = np.take(heights.ravel(), pts, mode="clip", out=ws.empty(k))
                    top[nonempty] = np.maximum.reduceat(point_h, seg)
                x0[nonempty] = np.minimum.reduceat(cols, seg)
                x1[nonempty] = np.maximum.reduceat(cols, seg) + 1
            # each cluster's depths in row-major order, as depth[box][mask] would give them
            depths = np.take(depth.ravel(), pts, mode="clip", out=ws.empty(k, np.float32))
            for c in np.flatnonzero((count >= max(self.min_points, 1)) & (top >= self.min_top)):
                seg = slice(start[c], end[c])
                y0, y1 = int(rows[start[c]]), int(rows[end[c] - 1]) + 1
                box = (int(x0[c]), y0, int(x1[c]), y1)
                w = box[2] - box[0]
                mask = np.zeros((y1 - y0) * w, bool)
                mask[(rows[seg] - y0) * w + (cols[seg] - box[0])] = True
                mask = mask.reshape(y1 - y0, w)
                props.append(Proposal(box, mask, int(count[c]), float(depths[seg].mean())))
        return props


def match_persons(proposals, instance: np.ndarray, person_ids, *, min_cover: float = 0.5):
    """Which proposal found which person (greedy, one each), paper 000 section V-E.

    ``instance`` (H, W) is the rendered instance mask, ``person_ids`` the instance ids
    of the persons (a person's chair may share its id). A proposal covers a person if
    its mask holds at least ``min_cover`` of the person's visible pixels and the person
    is the largest instance inside it. Returns (labels (P,) 0/1 per proposal,
    matched person id or -1 per proposal, number of persons with a visible pixel).
    """
    person_ids = [int(p) for p in person_ids]
    visible = {p: int((instance == p).sum()) for p in person_ids}
    labels = np.zeros(len(proposals), int)
    matched = np.full(len(proposals), -1)
    taken: set[int] = set()
    for i, pr in enumerate(proposals):
        x0, y0, x1, y1 = pr.box
        inst = instance[y0:y1, x0:x1][pr.mask]
        ids, counts = np.unique(inst[inst > 0], return_counts=True)
        if not len(ids):
            continue
        top = int(ids[np.argmax(counts)])
        if top in visible and top not in taken and counts.max() >= min_cover * visible[top]:
            labels[i], matched[i] = 1, top
            taken.add(top)
    return labels, matched, sum(v > 0 for v in visible.values())


def proposal_recall(matched_per_frame, n_persons_per_frame) -> float:
    """Share of the visible persons of all frames that some proposal covers."""
    found = sum(int((np.asarray(m) >= 0).sum()) for m in matched_per_frame)
    total = int(np.sum(n_persons_per_frame))
    if total == 0:
        raise ValueError("proposal_recall: the frames hold no visible person")
    return found / total
