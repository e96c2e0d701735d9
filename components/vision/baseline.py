"""The 3D box steps of vision/box3d.hpp written in numpy (and scipy's connected components): the baseline the
benchmark times the C++/PCL core against, on the same boxes. Same parameters (a `_vision.BoxParams`), same
steps: grid sampling, RANSAC floor among the lowest points, grid-neighbour outlier removal, organised
Euclidean clustering (neighbours within 2 cells), the centre-weighted dominant cluster, part merging, the
axis-aligned box. The RANSAC samples differ from PCL's, so the two agree to the floor's inlier band.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

WINDOW = 2


def extract_box_numpy(
    depth: np.ndarray,
    scale: float,
    k: tuple[float, float, float, float],
    box: tuple[float, float, float, float],
    p,
    rng: np.random.Generator | None = None,
):
    """(center, extent) in the camera frame, or None; see the module docstring."""
    rng = rng or np.random.default_rng(0)
    fx, fy, cx, cy = k
    h, w = depth.shape
    x0, y0, x1, y1 = box
    sw, sh = (x1 - x0) * p.shrink, (y1 - y0) * p.shrink
    u0, v0 = max(0, math.floor(x0 + sw)), max(0, math.floor(y0 + sh))
    u1, v1 = min(w, math.ceil(x1 - sw)), min(h, math.ceil(y1 - sh))
    if u1 <= u0 or v1 <= v0:
        return None
    stride = 1
    while p.max_samples > 0 and math.ceil((u1 - u0) / stride) * math.ceil((v1 - v0) / stride) > p.max_samples:
        stride += 1
    patch = depth[v0:v1:stride, u0:u1:stride]
    z = patch / scale if depth.dtype == np.uint16 else patch.astype(np.float64)
    rows, cols = z.shape
    uu = u0 + stride * np.arange(cols)[None, :]
    vv = v0 + stride * np.arange(rows)[:, None]
    valid = (z >= p.min_depth) & (z <= p.max_depth)
    pts = np.stack([z, -(uu - cx) * z / fx, -(vv - cy) * z / fy], axis=-1)
    if valid.sum() < p.min_cluster_points:
        return None
    median = float(np.median(z[valid]))
    noise = p.depth_noise_a + p.depth_noise_b * median**2

    # floor
    up = np.asarray(p.up, float) / np.linalg.norm(p.up)
    idx = np.flatnonzero(valid)
    flat = pts.reshape(-1, 3)
    if p.floor_min_fraction > 0 and idx.size >= 30:
        heights = flat[idx] @ up
        low = idx[np.argsort(heights)[: max(30, int(p.floor_search_fraction * idx.size))]]
        dist = p.floor_distance + noise
        best, best_n = None, -1
        q = flat[low]
        for _ in range(p.floor_iterations):
            a, b, c = q[rng.choice(len(q), 3, replace=False)]
            n = np.cross(b - a, c - a)
            norm = np.linalg.norm(n)
            if norm < 1e-12:
                continue
            n /= norm
            if math.acos(min(1.0, abs(float(n @ up)))) > p.floor_max_tilt:
                continue
            count = int((np.abs((q - a) @ n) < dist).sum())
            if count > best_n:
                best, best_n = (n, a), count
        if best is not None:
            n, a = best
            if n @ up < 0:
                n = -n
            s = (flat[idx] - a) @ n
            on, below = s.__abs__() < dist, s < -dist
            others = idx.size - on.sum()
            r = np.sort(flat[idx][on, 0])
            first, last = len(r) // 20, len(r) - 1 - len(r) // 20
            if (
                on.sum() >= p.floor_min_fraction * idx.size
                and others > 0
                and below.sum() <= p.floor_max_below * others
                and r[last] - r[first] >= p.floor_min_depth_span
                and (np.diff(r[first : last + 1]) <= p.floor_max_gap).all()
            ):
                valid.reshape(-1)[idx[s < dist]] = False
    if valid.sum() < p.min_cluster_points:
        return None

    # grid neighbours within tolerance
    step = stride / min(fx, fy)
    src, dst = [], []
    neighbours = np.zeros((rows, cols), int)
    ia = np.arange(rows * cols).reshape(rows, cols)  # flat index of each grid cell
    for dr in range(-WINDOW, WINDOW + 1):
        for dc in range(-WINDOW, WINDOW + 1):
            if (dr, dc) <= (0, 0):
                continue
            a = (slice(max(0, -dr), rows - max(0, dr)), slice(max(0, -dc), cols - max(0, dc)))
            b = (slice(max(0, dr), rows - max(0, -dr)), slice(max(0, dc), cols - max(0, -dc)))
            pa, pb = pts[a], pts[b]
            zz = np.minimum(pa[..., 0], pb[..., 0])
            tol = np.maximum(p.cluster_tolerance, 2.5 * step * zz) + p.noise_factor * (
                p.depth_noise_a + p.depth_noise_b * zz**2
            )
            near = valid[a] & valid[b] & (((pa - pb) ** 2).sum(-1) < tol**2)
            neighbours[a] += near
            neighbours[b] += near
            src.append(ia[a][near])
            dst.append(ia[b][near])
    keep = (valid & (neighbours >= p.outlier_min_neighbours)).reshape(-1)
    s, d = np.concatenate(src), np.concatenate(dst)
    m = keep[s] & keep[d]
    graph = coo_matrix((np.ones(m.sum()), (s[m], d[m])), shape=(rows * cols, rows * cols))
    _, labels = connected_components(graph, directed=False)
    labels = np.where(keep, labels, -1)
    ids, counts = np.unique(labels[keep], return_counts=True)
    ids = ids[counts >= p.min_cluster_points]
    if ids.size == 0:
        return None
    weight = 1.0 - p.centre_weight * np.minimum(1.0, np.abs(uu - 0.5 * (x0 + x1)) / max(0.5, 0.5 * (x1 - x0)))
    weight = np.broadcast_to(weight, (rows, cols)).reshape(-1)
    scores = np.array([weight[labels == i].sum() for i in ids])
    chosen = labels == ids[int(np.argmax(scores))]
    if p.merge_distance > 0:
        grown = True
        while grown:
            grown = False
            sel = flat[chosen]
            for i in ids:
                part = labels == i
                if chosen[part].any():
                    continue
                d2 = ((flat[part][:, None, :] - sel[None, :, :]) ** 2).sum(-1)
                if d2.min() < p.merge_distance**2:
                    chosen |= part
                    grown = True
                    sel = flat[chosen]
    sel = flat[chosen]
    lo, hi = sel.min(0), sel.max(0)
    return (lo + hi) / 2, hi - lo
