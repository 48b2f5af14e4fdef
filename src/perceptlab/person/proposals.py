"""Depth region proposals, paper 000 section III (after the candidate generator of its [7]).

depth image -> point cloud -> ground plane by RANSAC -> each point labelled *ground*,
*object* or *fixed structure* (persons stand on the ground and have free space above
their heads, so anything reaching above ``fixed_height`` is structure, not a candidate)
-> object points projected onto a 2D histogram in the ground plane -> connected clusters
of cells -> each cluster back-projected to its encasing image box -> a background-free
depth patch (the box's depth crop plus the cluster's mask).

All lengths in metres, depth images (H, W) float in metres with 0 = no return, boxes
``(x0, y0, x1, y1)`` in pixels, half-open. The plane is ``(n, d)`` in the camera frame
with unit normal ``n`` pointing up, so the height of a point ``p`` is ``n . p + d``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from perceptlab.sim import PinholeCamera

GROUND, OBJECT, STRUCTURE = 1, 2, 3  # point labels (0: no return)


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


def plane_from_pose(T_cw: np.ndarray) -> tuple[np.ndarray, float]:
    """The world floor z = 0 as a camera-frame plane (n, d), n pointing up (world +z)."""
    n = T_cw[:3, :3] @ np.array([0.0, 0.0, 1.0])
    return n, float(-n @ T_cw[:3, 3])


class _ValidPoints:
    """The camera-frame points of the valid pixels of a depth image, built on demand.

    A pinhole camera's ray through pixel (row, col) is ``(u[col], v[row], 1)``, so a point
    is ``depth * (u, v, 1)``; RANSAC only looks at a few thousand of them, so only those
    are built. ``len`` and fancy indexing behave like the (N, 3) array ``pts[valid]``,
    with the same float64 values.
    """

    def __init__(self, u: np.ndarray, v: np.ndarray, depth: np.ndarray, valid: np.ndarray):
        self.u, self.v, self.width = u, v, depth.shape[1]
        self.flat = np.flatnonzero(valid)
        self.depth = depth.ravel()

    def __len__(self) -> int:
        return len(self.flat)

    def __getitem__(self, idx) -> np.ndarray:
        k = self.flat[idx]
        d = self.depth[k].astype(float)
        rows, cols = np.divmod(k, self.width)
        return np.stack([self.u[cols] * d, self.v[rows] * d, d], axis=-1)


def _ray_dot(u: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """(H, W) dot products of every pixel's ray ``(u, v, 1)`` with the 3-vector ``a``."""
    return (u * a[0])[None, :] + (v * a[1] + a[2])[:, None]


def _cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of two 3-vectors, term for term the same, without its array set-up."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def _dilate3(padded: np.ndarray) -> np.ndarray:
    """3x3 binary dilation of ``padded[1:-1, 1:-1]`` (its one-cell frame must be False)."""
    h, w = padded.shape[0] - 2, padded.shape[1] - 2
    out = np.zeros((h, w), bool)
    for dy in range(3):
        for dx in range(3):
            out |= padded[dy : dy + h, dx : dx + w]
    return out


def ransac_ground_plane(
    points: np.ndarray,
    rng: np.random.Generator,
    *,
    iterations: int = 80,
    threshold: float = 0.04,
    n_sample: int = 4000,
    up_hint=(0.0, -1.0, 0.0),
    max_tilt_deg: float = 30.0,
):
    """Fit the ground plane to camera-frame ``points`` (N, 3) by RANSAC; returns (n, d).

    ``points`` is an array, or anything with ``len`` and index-array lookup giving rows.

    Candidate planes through three random points are kept only if their normal is
    within ``max_tilt_deg`` of ``up_hint`` (the camera's up, -y in OpenCV axes, for a
    robot camera looking roughly level) and the camera is above them. The plane with
    most inliers (|height| < ``threshold``) among ``n_sample`` random points is refined
    by least squares on its inliers. ValueError if no plausible plane is found.
    """
    n_pts = len(points)
    if n_pts < 3:
        raise ValueError(f"ransac_ground_plane: need at least 3 points, got {n_pts}")
    # only the sampled points are converted (a frame has ~2e5 points, RANSAC needs 4e3)
    sub = np.asarray(points[rng.choice(n_pts, min(n_sample, n_pts), replace=False)], float)
    up = np.asarray(up_hint, float) / np.linalg.norm(up_hint)
    cos_tilt = np.cos(np.deg2rad(max_tilt_deg))
    tri = sub[rng.integers(0, len(sub), (iterations, 3))]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(normals, axis=1)
    ok = norm > 1e-9
    normals[ok] /= norm[ok, None]
    normals *= np.sign(normals @ up)[:, None] + (normals @ up == 0)[:, None]
    d = -np.einsum("ij,ij->i", normals, tri[:, 0])
    ok &= (normals @ up > cos_tilt) & (d > 0)  # plausible tilt, camera above the plane
    if not ok.any():
        raise ValueError("ransac_ground_plane: no plausible ground plane among the samples")
    # one product scores every candidate: [n, d] . [p, 1] is the height of p above the
    # plane (n, d), and with candidates as rows the inliers are counted along rows
    cand = np.flatnonzero(ok)
    ext = np.empty((len(sub), 4))
    ext[:, :3], ext[:, 3] = sub, 1.0
    heights = np.column_stack([normals[cand], d[cand]]) @ ext.T
    inlier = np.abs(heights, out=heights) < threshold
    # the comparison's bytes summed as 16-bit counts: cheaper than counting booleans into
    # int64, and the same integers while they fit
    wide = len(sub) > np.iinfo(np.uint16).max
    counts = inlier.view(np.uint8).sum(1, dtype=np.int64 if wide else np.uint16)
    inl = sub[inlier[int(np.argmax(counts))]]
    centroid = inl.mean(0)
    n = np.linalg.svd(inl - centroid, full_matrices=False)[2][-1]
    n = n if n @ up > 0 else -n
    return n, float(-n @ centroid)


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
    # per-column and per-row ray coordinates (u, v) of the camera, computed once
    _uv: tuple | None = field(default=None, init=False, repr=False, compare=False)

    def _pixel_rays(self) -> tuple[np.ndarray, np.ndarray]:
        """``(u (W,), v (H,))``: the ray through pixel (row, col) is (u[col], v[row], 1)."""
        if self._uv is None:
            cam = self.camera
            self._uv = (
                (np.arange(cam.width) - cam.cx) / cam.fx,
                (np.arange(cam.height) - cam.cy) / cam.fy,
            )
        return self._uv

    def propose(self, depth: np.ndarray, plane=None, *, return_labels: bool = False):
        """Region proposals of one depth frame (H, W) in metres; see the module docstring.

        With ``return_labels`` also returns the per-pixel point labels and cluster ids.
        """
        depth = np.asarray(depth, np.float32)
        cam = self.camera
        if depth.shape != (cam.height, cam.width):
            raise ValueError(f"depth shape {depth.shape} != camera {(cam.height, cam.width)}")
        valid = (depth > 0) & (depth < self.max_range)
        # every per-pixel quantity is depth times a ray's dot product: no (H, W, 3) cloud
        u, v = self._pixel_rays()
        if plane is None:
            rng = np.random.default_rng(self.seed)
            plane = ransac_ground_plane(_ValidPoints(u, v, depth, valid), rng)
        n, d = plane
        n = np.asarray(n, float)
        heights = _ray_dot(u, v, n)
        heights *= depth  # in place: the same products as depth * ray_dot, one buffer
        heights += d
        # points above the ground band (object or fixed structure): the label image's
        # ``labels >= OBJECT`` without building it (it is built only when asked for)
        above = heights >= self.ground_tol
        above &= valid
        points, ids = self._clusters(u, v, depth, heights, above, n)
        props = self._boxes(depth, heights, points, ids)
        if not return_labels:
            return props
        labels = label_points(
            heights, valid, ground_tol=self.ground_tol, fixed_height=self.fixed_height
        )
        clusters = np.zeros(depth.shape, np.int32)
        clusters.ravel()[points] = ids
        return props, labels, clusters

    def _clusters(self, u, v, depth, heights, above: np.ndarray, n: np.ndarray):
        """The clustered object points from the ground histogram of object points;
        ``above`` (H, W): the points above the ground band. Returns their flat pixel
        indices (ascending, so in row-major order) and cluster ids (>= 1)."""
        # two in-plane axes: the camera's viewing direction and the right, both flattened
        e1 = np.array([0.0, 0.0, 1.0]) - n[2] * n
        e1 /= np.linalg.norm(e1)
        e2 = _cross3(n, e1)
        r = self.max_range
        n1, n2 = int(np.ceil(r / self.cell)), int(np.ceil(2 * r / self.cell))
        m1, m2 = n1 + 1, n2 + 1  # the grid with one more row and column: the points off it

        # ground-plane cell of every object or structure point, in one pass over them; the
        # ray dot products are gathered per column and repeated per row (the same sums as
        # _ray_dot): the points come in row-major order, so a row's term is the same for
        # its run of points, whose bounds a binary search of the row starts finds
        sel = np.flatnonzero(above)
        h_img, width = depth.shape
        per_image_row = np.diff(np.searchsorted(sel, np.arange(h_img + 1) * width))
        cols = sel - np.repeat(np.arange(h_img) * width, per_image_row)
        a = np.take(np.multiply.outer([e1[0], e2[0]], u), cols, axis=1)
        a += np.repeat(np.multiply.outer([e1[1], e2[1]], v) + [[e1[2]], [e2[2]]],
                       per_image_row, axis=1)  # fmt: skip
        a *= depth.ravel()[sel]
        a[1] += r
        a /= self.cell
        # the indices are within a few grid sizes (depths are under max_range): 32 bits hold them
        ij = np.floor(a, out=a).astype(np.int32)
        # an index off the grid goes to its extra row or column: read as unsigned, a
        # negative one is past the grid's end too
        np.minimum(ij.view(np.uint32), np.array([[n1], [n2]], np.uint32), out=ij.view(np.uint32))
        cell = ij[0] * m2 + ij[1]
        # the structure points (labelled STRUCTURE) are counted in a second grid behind
        # the first, so that one histogram holds both
        np.add(cell, m1 * m2, out=cell, where=heights.ravel()[sel] > self.fixed_height)
        hist = np.bincount(cell, minlength=2 * m1 * m2).reshape(2, m1, m2)[:, :n1, :n2]
        fixed = np.zeros((n1 + 2, n2 + 2), bool)
        fixed[1:-1, 1:-1] = hist[1] > 0
        # one cell of margin: a wall's lower points can fall into the cell beside its top
        # points (perspective, depth noise), and must not survive as an "object"; a 3x3
        # binary dilation, written as the OR of the nine shifted grids
        occupied = (hist[0] >= self.min_cell_points) & ~_dilate3(fixed)
        comp, _ = ndimage.label(occupied, structure=np.ones((3, 3)))
        # a point's cluster by its cell; off the grid and in the structure grid: none (0)
        cell_id = np.zeros((2, m1, m2), np.int32)
        cell_id[0, :n1, :n2] = comp
        ids = cell_id.ravel()[cell]
        keep = ids > 0
        return sel[keep], ids[keep]

    def _boxes(self, depth, heights, points: np.ndarray, ids: np.ndarray):
        """Proposals of the clusters with enough points reaching high enough, from the
        clustered points' flat indices ``points`` (ascending) and ids ``ids``.

        A stable sort by id puts each cluster's points together, still in row-major
        order, so its first and last point give the box's rows, segment reductions its
        columns and top, and its points alone its mask and mean depth: no pass over the
        id image (cheaper than ``ndimage.find_objects``' scan of it)."""
        count = np.bincount(ids)
        # ids are fewer than the grid's cells: as 16-bit keys numpy sorts them by radix
        key = ids.astype(np.uint16) if len(count) <= 1 << 16 else ids
        pts = points[np.argsort(key, kind="stable")]
        end = np.cumsum(count)
        start = end - count
        width = depth.shape[1]
        rows = pts // width
        cols = pts - rows * width
        top = np.full(len(count), -np.inf)
        x0, x1 = np.zeros(len(count), np.int64), np.zeros(len(count), np.int64)
        nonempty = np.flatnonzero(count)
        if len(nonempty):
            seg = start[nonempty]
            top[nonempty] = np.maximum.reduceat(heights.ravel()[pts], seg)
            x0[nonempty] = np.minimum.reduceat(cols, seg)
            x1[nonempty] = np.maximum.reduceat(cols, seg) + 1
        # each cluster's depths in row-major order, as depth[box][mask] would give them
        depths = depth.ravel()[pts]
        props = []
        for k in np.flatnonzero((count >= max(self.min_points, 1)) & (top >= self.min_top)):
            seg = slice(start[k], end[k])
            y0, y1 = int(rows[start[k]]), int(rows[end[k] - 1]) + 1
            box = (int(x0[k]), y0, int(x1[k]), y1)
            w = box[2] - box[0]
            mask = np.zeros((y1 - y0) * w, bool)
            mask[(rows[seg] - y0) * w + (cols[seg] - box[0])] = True
            mask = mask.reshape(y1 - y0, w)
            props.append(Proposal(box, mask, int(count[k]), float(depths[seg].mean())))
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
