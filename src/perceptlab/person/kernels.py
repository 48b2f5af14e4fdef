"""Compiled loops of the region proposer (:mod:`perceptlab.person.proposals`), by Numba.

The numpy proposer makes about twenty passes over the points above the ground, each one
reading and writing memory; these loops make one pass over the image and one over those
points, with the same floating-point operations in the same order (no fused
multiply-add, no reassociation), so with a known ground plane they give the numpy path's
proposals bit for bit (tested). RANSAC's candidates and scores run in one loop too: the
same candidates and inlier counts, but its sums of products run in another order than
numpy's matrix products, so its planes agree with numpy's to about 1e-15.

:func:`available` says whether Numba is installed; the proposer falls back to its numpy
path when it is not. Each loop is compiled on its first call (a few seconds) and cached
on disk beside this file, so later processes load it instead.
"""

from __future__ import annotations

import numpy as np

try:
    import numba
except ImportError:  # the proposer's numpy path runs instead
    numba = None

__all__ = [
    "available",
    "pixel_cells",
    "cluster_points",
    "cluster_masks",
    "ransac_planes",
    "count_valid",
    "valid_points",
]


def available() -> bool:
    """Whether Numba is installed, so that the compiled loops can run."""
    return numba is not None


def _pixel_cells(depth, max_range, h_col, h_row, d, ground_tol, fixed_height, a_col, a_row,
                 offset, cell, n1, n2, rows, cols, cells, heights, hist):  # fmt: skip
    # the same operations as the numpy path, in its order: (column term + row term) *
    # depth, + d (heights) or + offset (the second axis), / cell, floor, to int32
    n_rows, width = depth.shape
    m1, m2 = n1 + 1, n2 + 1
    row_h, row_i, row_j = np.empty(width), np.empty(width, np.int32), np.empty(width, np.int32)
    above = np.empty(width, np.bool_)
    k = 0
    # consecutive points mostly fall into the same cell: count a run of them in a register
    # and add it when the cell changes (an add per point into memory would chain each
    # increment on the store before it)
    run_cell, run = 0, 0
    for r in range(n_rows):
        zr, hr, r0, r1 = depth[r], h_row[r], a_row[0, r], a_row[1, r]
        # every pixel of the row without a branch, so that the loop is vectorised
        for c in range(width):
            dz = np.float64(zr[c])
            row_h[c] = (h_col[c] + hr) * dz + d
            above[c] = (zr[c] > 0) & (zr[c] < max_range) & (row_h[c] >= ground_tol)
            row_i[c] = np.int32(np.floor((a_col[0, c] + r0) * dz / cell))
            row_j[c] = np.int32(np.floor(((a_col[1, c] + r1) * dz + offset) / cell))
        for c in range(width):
            if not above[c]:
                continue
            # off the grid (either side, read as unsigned): its extra row or column
            i = n1 if np.uint32(row_i[c]) > np.uint32(n1) else row_i[c]
            j = n2 if np.uint32(row_j[c]) > np.uint32(n2) else row_j[c]
            index = i * m2 + j
            if row_h[c] > fixed_height:  # structure: counted in the second grid
                index += m1 * m2
            if index != run_cell:
                hist[run_cell] += run
                run_cell, run = index, 0
            run += 1
            rows[k], cols[k], cells[k], heights[k] = r, c, index, row_h[c]
            k += 1
    hist[run_cell] += run
    return k


def _cluster_points(rows, cols, cells, heights, flat_depth, width, cell_id, n_labels,
                    ids, order, count, x0, x1, top):  # fmt: skip
    # every point's cluster by its cell (0: none), with the clusters' points, columns and
    # tops gathered over runs of one cluster (as in _pixel_cells); then a counting sort by
    # cluster that keeps the points of a cluster in row-major order, as a stable sort would
    k = len(rows)
    run_id, run, lo, hi, high = 0, 0, x0[0], x1[0], top[0]
    for t in range(k):
        c = cell_id[cells[t]]
        ids[t] = c
        if c != run_id:
            count[run_id] += run
            x0[run_id], x1[run_id] = min(x0[run_id], lo), max(x1[run_id], hi)
            top[run_id] = max(top[run_id], high)
            run_id, run, lo, hi, high = c, 0, x0[c], x1[c], top[c]
        run += 1
        lo, hi, high = min(lo, cols[t]), max(hi, cols[t] + 1), max(high, heights[t])
    count[run_id] += run
    x0[run_id], x1[run_id] = min(x0[run_id], lo), max(x1[run_id], hi)
    top[run_id] = max(top[run_id], high)
    start = np.zeros(n_labels, np.int64)
    total = 0
    for c in range(1, n_labels):
        start[c] = total
        total += count[c]
    o_sel, o_rows, o_cols, o_z = order
    for t in range(k):
        c = ids[t]
        if c != 0:
            s = start[c]
            pixel = rows[t] * width + cols[t]
            o_sel[s], o_rows[s], o_cols[s], o_z[s] = pixel, rows[t], cols[t], flat_depth[pixel]
            start[c] = s + 1
    return total


def _cluster_masks(rows, cols, start, count, chosen, boxes, offsets, masks):
    # each chosen cluster's mask in its box, row-major, at its offset in one buffer
    for m in range(len(chosen)):
        c = chosen[m]
        x0, y0, w = boxes[m, 0], boxes[m, 1], boxes[m, 2] - boxes[m, 0]
        for p in range(start[c], start[c] + count[c]):
            masks[offsets[m] + (rows[p] - y0) * w + (cols[p] - x0)] = True


def _plane_inliers(plane, xyz, m, threshold):
    n0, n1, n2, d = plane[0], plane[1], plane[2], plane[3]
    count = 0
    for t in range(m):
        count += abs(n0 * xyz[0, t] + n1 * xyz[1, t] + n2 * xyz[2, t] + d) < threshold
    return count


def _ransac_planes(xyz, triples, up, cos_tilt, threshold, n_preview, n_finalists, planes, moments):
    # candidates through three points (normal facing up, plausible tilt, camera above),
    # scored on the first n_preview points, the n_finalists best (ties: the earlier) on
    # all; the winner's inliers' moments [p, 1] [p, 1]^T. Returns the candidates' number.
    c = 0
    for it in range(len(triples)):
        i0, i1, i2 = triples[it, 0], triples[it, 1], triples[it, 2]
        a = xyz[:, i1] - xyz[:, i0]
        b = xyz[:, i2] - xyz[:, i0]
        n = np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                      a[0] * b[1] - a[1] * b[0]])  # fmt: skip
        norm = np.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
        if not norm > 1e-9:
            continue
        n /= norm
        if up[0] * n[0] + up[1] * n[1] + up[2] * n[2] < 0:
            n = -n
        d = -(n[0] * xyz[0, i0] + n[1] * xyz[1, i0] + n[2] * xyz[2, i0])
        if up[0] * n[0] + up[1] * n[1] + up[2] * n[2] > cos_tilt and d > 0:
            planes[c, :3], planes[c, 3] = n, d
            c += 1
    if c == 0:
        return 0
    m = xyz.shape[1]
    preview = np.empty(c, np.int64)
    for j in range(c):
        preview[j] = _plane_inliers(planes[j], xyz, min(n_preview, m), threshold)
    finalists = np.argsort(-preview, kind="mergesort")[:n_finalists]  # stable
    best, most = finalists[0], -1
    for j in finalists:
        count = _plane_inliers(planes[j], xyz, m, threshold)
        if count > most:
            best, most = j, count
    moments[:] = 0.0
    n0, n1, n2, d = planes[best, 0], planes[best, 1], planes[best, 2], planes[best, 3]
    p = np.empty(4)
    p[3] = 1.0
    for t in range(m):
        if abs(n0 * xyz[0, t] + n1 * xyz[1, t] + n2 * xyz[2, t] + d) < threshold:
            p[:3] = xyz[:, t]
            for u in range(4):
                for v in range(4):
                    moments[u, v] += p[u] * p[v]
    return c


def _count_valid(depth, max_range):
    # a count per column (at most H: 32 bits), so that the loop over a row is vectorised
    n = np.zeros(depth.shape[1], np.int32)
    for r in range(depth.shape[0]):
        z = depth[r]
        for c in range(depth.shape[1]):
            n[c] += (z[c] > 0) & (z[c] < max_range)
    return n.astype(np.int64).sum()


def _valid_points(draw, depth, max_range, u, v, xyz, start, need):
    # the drawn pixels that have a return, as points depth * (u, v, 1), until ``need``
    flat, width = depth.ravel(), depth.shape[1]
    t = start
    for p in draw:
        if t == start + need:
            break
        z = flat[p]
        if z > 0 and z < max_range:
            dz = np.float64(z)
            xyz[0, t], xyz[1, t], xyz[2, t] = u[p % width] * dz, v[p // width] * dz, dz
            t += 1
    return t - start


if numba is not None:
    # no fastmath: the loops must round exactly as numpy does
    _pixel_cells_jit = numba.njit(cache=True, nogil=True)(_pixel_cells)
    _cluster_points_jit = numba.njit(cache=True, nogil=True)(_cluster_points)
    _cluster_masks_jit = numba.njit(cache=True, nogil=True)(_cluster_masks)
    _plane_inliers = numba.njit(cache=True, nogil=True)(_plane_inliers)
    _ransac_planes_jit = numba.njit(cache=True, nogil=True)(_ransac_planes)
    _count_valid_jit = numba.njit(cache=True, nogil=True)(_count_valid)
    _valid_points_jit = numba.njit(cache=True, nogil=True)(_valid_points)


def _require() -> None:
    if numba is None:
        raise RuntimeError("perceptlab.person.kernels needs numba (pip install numba)")


def pixel_cells(depth, max_range, h_terms, d, ground_tol, fixed_height, a_terms, offset, cell,
                grid, out):  # fmt: skip
    """The points above the ground band and their ground-histogram cells, in one pass.

    ``depth`` (H, W) float32 in metres, valid where in (0, ``max_range``). A pixel's
    height is ``(h_col[c] + h_row[r]) * depth + d`` with ``h_terms = (h_col (W,), h_row
    (H,))``; one at least ``ground_tol`` high gets the cell ``(floor(a0 / cell), floor((a1
    + offset) / cell))`` of its in-plane coordinates ``a = (a_col[:, c] + a_row[:, r]) *
    depth`` (``a_terms = (a_col (2, W), a_row (2, H))``), clipped to the extra row and
    column of the ``grid = (n1, n2)``; structure (higher than ``fixed_height``) goes to a
    second grid behind the first. ``out = (points, hist)``: ``points`` four arrays of H*W
    (int32 row, int32 column, int32 flat cell index, float64 height) and ``hist``
    2*(n1+1)*(n2+1) int64 (zeroed), which receive the points in row-major order and the
    histogram. Returns the number of points written.
    """
    _require()
    (h_col, h_row), (a_col, a_row), (n1, n2) = h_terms, a_terms, grid
    points, hist = out
    return _pixel_cells_jit(depth, np.float32(max_range), h_col, h_row, float(d),
                            float(ground_tol), float(fixed_height), a_col, a_row,
                            float(offset), float(cell), int(n1), int(n2),
                            *points, hist)  # fmt: skip


def cluster_points(points, depth, cell_id, n_labels, out):
    """The clustered points sorted by cluster, and each cluster's columns and top.

    ``points``: the four arrays (k,) that :func:`pixel_cells` wrote from ``depth`` (H, W);
    ``cell_id``: flat cell index -> cluster id (0: none, below ``n_labels``). ``out = (ids
    (k,) int32, order, count, x0, x1 (n_labels,) int64, top (n_labels,) float64)``:
    ``order`` four arrays (k,) of intp, int32, int32 and float32; count zeroed, x0 at
    least the image width, x1 zero, top -inf. They receive every point's cluster; the
    clustered points' pixel indices, rows, columns and depths grouped by cluster
    (row-major within each); the points per cluster (``count[0]``: those of none); the
    clusters' first and one-past-last columns and highest point. Returns how many
    points are clustered (the length of ``order`` that is filled).
    """
    _require()
    ids, order, *summary = out
    return _cluster_points_jit(*points, depth.ravel(), depth.shape[1], cell_id, int(n_labels),
                               ids, tuple(order), *summary)  # fmt: skip


def cluster_masks(rows, cols, start, count, chosen, boxes):
    """The masks of the ``chosen`` clusters: from the points' ``rows`` and ``cols`` sorted
    by :func:`cluster_points` (each cluster's ``start`` and ``count`` in them) and the
    chosen clusters' ``boxes`` (m, 4) int64 ``(x0, y0, x1, y1)``, m new bool arrays
    (y1-y0, x1-x0) (views of one buffer)."""
    _require()
    heights, widths = boxes[:, 3] - boxes[:, 1], boxes[:, 2] - boxes[:, 0]
    offsets = np.concatenate([[0], np.cumsum(heights * widths)])
    buffer = np.zeros(int(offsets[-1]), bool)
    _cluster_masks_jit(rows, cols, start, count, chosen, boxes, offsets, buffer)
    shapes = zip(offsets.tolist(), heights.tolist(), widths.tolist())
    return [buffer[o : o + h * w].reshape(h, w) for o, h, w in shapes]


def ransac_planes(xyz, triples, up, cos_tilt, threshold, n_preview, n_finalists):
    """The RANSAC of :func:`perceptlab.person.ground.ransac_ground_plane` after its sample,
    in one loop: ``xyz`` (3, m) float64 points, ``triples`` (iterations, 3) the indices of
    each candidate's three points. Returns the winning plane [n, d] (4,) and its inliers'
    moments [p, 1] [p, 1]^T (4, 4), or None when no candidate is plausible."""
    _require()
    planes, moments = np.empty((len(triples), 4)), np.empty((4, 4))
    xyz = np.ascontiguousarray(xyz, np.float64)
    found = _ransac_planes_jit(xyz, np.ascontiguousarray(triples), np.asarray(up, np.float64),
                               float(cos_tilt), float(threshold), int(n_preview),
                               int(n_finalists), planes, moments)  # fmt: skip
    return None if found == 0 else moments


def count_valid(depth, max_range) -> int:
    """Pixels of ``depth`` (H, W) float32 with a return: in (0, ``max_range``)."""
    _require()
    return int(_count_valid_jit(depth, np.float32(max_range)))


def valid_points(draw, depth, max_range, u, v, xyz, start, need) -> int:
    """Writes the pixels of ``draw`` (flat indices, in order) that have a return, as
    camera-frame points ``depth * (u[col], v[row], 1)``, into the columns of ``xyz`` (3, m)
    from ``start`` on, at most ``need`` of them; returns how many it wrote."""
    _require()
    return int(_valid_points_jit(draw, depth, np.float32(max_range), u, v, xyz, int(start),
                                 int(need)))  # fmt: skip
