"""Vectorised ray casting against the world's primitives (numpy: all rays x all primitives at once).

- `cast_2d`: a planar laser at height z: ranges (and what each beam hit) for every beam.
- `cast_3d`: a pinhole depth camera: depth along the optical axis (and what each pixel hit).
- `cast_2d_naive`: the same laser, one beam and one primitive at a time in plain Python; the benchmark's
  baseline and the tests' oracle.

A miss is `inf` with owner -2. Owners are the world's object indices (-1 for walls).
"""

from __future__ import annotations

import math

import numpy as np

from mmr.sim.world import Geometry

MISS = -2


def _rays_vs_circles(ox: np.ndarray, oy: np.ndarray, dx: np.ndarray, dy: np.ndarray,
                     circles: np.ndarray) -> np.ndarray:
    """Distance along rays o + s*d (d need not be unit) to the entry into each circle: (rays, circles)."""
    if len(circles) == 0:
        return np.full((len(dx), 0), np.inf)
    cx, cy, r = circles[:, 0], circles[:, 1], circles[:, 2]
    px = ox[:, None] - cx[None, :]
    py = oy[:, None] - cy[None, :]
    a = (dx * dx + dy * dy)[:, None]
    b = dx[:, None] * px + dy[:, None] * py
    c = px * px + py * py - (r * r)[None, :]
    disc = b * b - a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        s = (-b - np.sqrt(disc)) / a
    s[(disc < 0) | (s <= 1e-9) | (c <= 0)] = np.inf  # no hit, behind, or the origin is inside
    return s


def _rays_vs_boxes_2d(ox: np.ndarray, oy: np.ndarray, dx: np.ndarray, dy: np.ndarray,
                      boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Slab test in each box's frame: (t_enter, t_exit) in xy, plus the local origin and direction."""
    c, s = np.cos(boxes[:, 2]), np.sin(boxes[:, 2])
    px = ox[:, None] - boxes[None, :, 0]
    py = oy[:, None] - boxes[None, :, 1]
    lox, loy = c * px + s * py, -s * px + c * py
    ldx, ldy = c * dx[:, None] + s * dy[:, None], -s * dx[:, None] + c * dy[:, None]
    hx, hy = boxes[:, 3], boxes[:, 4]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_x, inv_y = 1.0 / ldx, 1.0 / ldy
        t1x, t2x = (-hx - lox) * inv_x, (hx - lox) * inv_x
        t1y, t2y = (-hy - loy) * inv_y, (hy - loy) * inv_y
    # A ray parallel to a slab: inside it for all s (or never).
    par_x, par_y = ldx == 0, ldy == 0
    in_x, in_y = np.abs(lox) <= hx, np.abs(loy) <= hy
    tminx = np.where(par_x, np.where(in_x, -np.inf, np.inf), np.minimum(t1x, t2x))
    tmaxx = np.where(par_x, np.where(in_x, np.inf, -np.inf), np.maximum(t1x, t2x))
    tminy = np.where(par_y, np.where(in_y, -np.inf, np.inf), np.minimum(t1y, t2y))
    tmaxy = np.where(par_y, np.where(in_y, np.inf, -np.inf), np.maximum(t1y, t2y))
    return np.maximum(tminx, tminy), np.minimum(tmaxx, tmaxy), lox, loy


def _nearest(dists: list[np.ndarray], owners: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    d = np.concatenate(dists, axis=1)
    o = np.concatenate(owners)
    if d.shape[1] == 0:
        return np.full(d.shape[0], np.inf), np.full(d.shape[0], MISS, dtype=np.int32)
    k = np.argmin(d, axis=1)
    best = d[np.arange(d.shape[0]), k]
    owner = np.where(np.isfinite(best), o[k], MISS).astype(np.int32)
    return best, owner


def cast_2d(geom: Geometry, origin: tuple[float, float, float], angles: np.ndarray,
            max_range: float) -> tuple[np.ndarray, np.ndarray]:
    """A horizontal laser at `origin` (x, y, z) casting beams at world `angles` (radians).

    Returns (ranges in metres, inf where nothing within max_range; owner per beam)."""
    ox, oy, oz = origin
    n = len(angles)
    dx, dy = np.cos(angles), np.sin(angles)
    oxv, oyv = np.full(n, ox), np.full(n, oy)
    cyl = geom.cyl[(geom.cyl[:, 3] <= oz) & (geom.cyl[:, 4] >= oz)]
    cyl_owner = geom.cyl_owner[(geom.cyl[:, 3] <= oz) & (geom.cyl[:, 4] >= oz)]
    sel = (geom.box[:, 5] <= oz) & (geom.box[:, 6] >= oz)
    boxes, box_owner = geom.box[sel], geom.box_owner[sel]
    d_cyl = _rays_vs_circles(oxv, oyv, dx, dy, cyl)
    if len(boxes):
        tmin, tmax, _, _ = _rays_vs_boxes_2d(oxv, oyv, dx, dy, boxes)
        d_box = np.where((tmax >= tmin) & (tmin > 1e-9), tmin, np.inf)
    else:
        d_box = np.full((n, 0), np.inf)
    ranges, owner = _nearest([d_cyl, d_box], [cyl_owner, box_owner])
    far = ranges > max_range
    ranges[far], owner[far] = np.inf, MISS
    return ranges, owner


def cast_3d(geom: Geometry, origin: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rays o + s*dirs (dirs: (n, 3), world frame); returns (s of the first hit or inf, owner).

    With dirs scaled so that their component along the optical axis is 1, s is the depth."""
    ox, oy, oz = (float(v) for v in origin)
    n = len(dirs)
    dx, dy, dz = dirs[:, 0], dirs[:, 1], dirs[:, 2]
    oxv, oyv = np.full(n, ox), np.full(n, oy)
    dists, owners = [], []
    cyl = geom.cyl
    if len(cyl):
        side = _rays_vs_circles(oxv, oyv, dx, dy, cyl)
        z = oz + side * dz[:, None]
        side[(z < cyl[None, :, 3]) | (z > cyl[None, :, 4])] = np.inf
        dists.append(side)
        owners.append(geom.cyl_owner)
        for zc in (3, 4):  # bottom and top caps
            with np.errstate(divide="ignore", invalid="ignore"):
                s = (cyl[None, :, zc] - oz) / dz[:, None]
            hx = ox + s * dx[:, None] - cyl[None, :, 0]
            hy = oy + s * dy[:, None] - cyl[None, :, 1]
            s = np.where((s > 1e-9) & (hx * hx + hy * hy <= (cyl[None, :, 2] ** 2)), s, np.inf)
            dists.append(s)
            owners.append(geom.cyl_owner)
    if len(geom.box):
        box = geom.box
        tmin, tmax, _, _ = _rays_vs_boxes_2d(oxv, oyv, dx, dy, box)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / dz[:, None]
            t1, t2 = (box[None, :, 5] - oz) * inv, (box[None, :, 6] - oz) * inv
        flat = (dz == 0)[:, None]
        inside_z = (box[None, :, 5] <= oz) & (box[None, :, 6] >= oz)
        tminz = np.where(flat, np.where(inside_z, -np.inf, np.inf), np.minimum(t1, t2))
        tmaxz = np.where(flat, np.where(inside_z, np.inf, -np.inf), np.maximum(t1, t2))
        t0, t_1 = np.maximum(tmin, tminz), np.minimum(tmax, tmaxz)
        dists.append(np.where((t_1 >= t0) & (t0 > 1e-9), t0, np.inf))
        owners.append(geom.box_owner)
    # The floor (z = 0) belongs to nobody in particular: owner WALL.
    with np.errstate(divide="ignore", invalid="ignore"):
        floor = np.where(dz < 0, -oz / dz, np.inf)
    dists.append(floor[:, None])
    owners.append(np.array([-1], dtype=np.int32))
    return _nearest(dists, owners)


def cast_3d_level(geom: Geometry, origin: np.ndarray, yaw: float, a: np.ndarray,
                  b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A level camera (no pitch or roll) at `origin` facing `yaw`: the ray of pixel (row i, column j) is
    o + s * R(yaw) (1, a[j], b[i]), so s is the depth. The horizontal part of a ray depends on its column
    only, so the 2D intersections are computed once per column and the heights checked per pixel: the
    same result as `cast_3d` for a level camera, many times faster. Returns (depth, owner), (rows, cols)."""
    ox, oy, oz = (float(v) for v in origin)
    c, s_ = math.cos(yaw), math.sin(yaw)
    dx, dy = c - s_ * a, s_ + c * a  # per column
    w, h = len(a), len(b)
    oxv, oyv = np.full(w, ox), np.full(w, oy)
    bz = b[:, None, None]  # (rows, 1, 1)
    dists, owners = [], []
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_b = 1.0 / bz
        cyl = geom.cyl
        if len(cyl):
            cx, cy, r = cyl[:, 0], cyl[:, 1], cyl[:, 2]
            px, py = ox - cx, oy - cy
            aa = (dx * dx + dy * dy)[:, None]
            bb = dx[:, None] * px[None, :] + dy[:, None] * py[None, :]
            cc = (px * px + py * py - r * r)[None, :]
            disc = bb * bb - aa * cc
            sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
            s_in, s_out = (-bb - sq) / aa, (-bb + sq) / aa  # (cols, n); NaN where the column misses
            z_in = oz + s_in[None] * bz  # (rows, cols, n)
            hit = (s_in[None] > 1e-9) & (z_in >= cyl[:, 3]) & (z_in <= cyl[:, 4])
            side = np.where(hit, s_in[None], np.inf)
            dists.append(side.reshape(h * w, -1))
            owners.append(geom.cyl_owner)
            for zc in (3, 4):
                sc = (cyl[:, zc] - oz) * inv_b  # (rows, 1, n)
                ok = (sc > 1e-9) & (sc >= s_in[None]) & (sc <= s_out[None])
                dists.append(np.where(ok, sc, np.inf).reshape(h * w, -1))
                owners.append(geom.cyl_owner)
        if len(geom.box):
            box = geom.box
            tmin, tmax, _, _ = _rays_vs_boxes_2d(oxv, oyv, dx, dy, box)  # (cols, m)
            t1, t2 = (box[:, 5] - oz) * inv_b, (box[:, 6] - oz) * inv_b  # (rows, 1, m)
            inside_z = (box[:, 5] <= oz) & (box[:, 6] >= oz)
            flat = bz == 0
            tminz = np.where(flat, np.where(inside_z, -np.inf, np.inf), np.minimum(t1, t2))
            tmaxz = np.where(flat, np.where(inside_z, np.inf, -np.inf), np.maximum(t1, t2))
            t0 = np.maximum(tmin[None], tminz)
            t_1 = np.minimum(tmax[None], tmaxz)
            dists.append(np.where((t_1 >= t0) & (t0 > 1e-9), t0, np.inf).reshape(h * w, -1))
            owners.append(geom.box_owner)
        floor = np.where(b < 0, -oz / b, np.inf)  # (rows,)
    dists.append(np.broadcast_to(floor[:, None], (h, w)).reshape(h * w, 1))
    owners.append(np.array([-1], dtype=np.int32))
    depth, owner = _nearest(dists, owners)
    return depth.reshape(h, w), owner.reshape(h, w)


def cast_2d_naive(geom: Geometry, origin: tuple[float, float, float], angles: np.ndarray,
                  max_range: float) -> np.ndarray:
    """The same laser as `cast_2d`, one beam and one primitive at a time (baseline and oracle)."""
    ox, oy, oz = origin
    out = np.full(len(angles), np.inf)
    for i, a in enumerate(angles):
        dx, dy = math.cos(a), math.sin(a)
        best = math.inf
        for (cx, cy, r, z0, z1) in geom.cyl:
            if not z0 <= oz <= z1:
                continue
            px, py = ox - cx, oy - cy
            b = dx * px + dy * py
            c = px * px + py * py - r * r
            disc = b * b - c
            if disc >= 0 and c > 0:
                s = -b - math.sqrt(disc)
                if 1e-9 < s < best:
                    best = s
        for (bx, by, yaw, hx, hy, z0, z1) in geom.box:
            if not z0 <= oz <= z1:
                continue
            co, si = math.cos(yaw), math.sin(yaw)
            px, py = ox - bx, oy - by
            lox, loy = co * px + si * py, -si * px + co * py
            ldx, ldy = co * dx + si * dy, -si * dx + co * dy
            lo, hi = -math.inf, math.inf
            ok = True
            for o_, d_, h_ in ((lox, ldx, hx), (loy, ldy, hy)):
                if d_ == 0:
                    if abs(o_) > h_:
                        ok = False
                    continue
                t1, t2 = (-h_ - o_) / d_, (h_ - o_) / d_
                lo, hi = max(lo, min(t1, t2)), min(hi, max(t1, t2))
            if ok and hi >= lo and 1e-9 < lo < best:
                best = lo
        out[i] = best if best <= max_range else math.inf
    return out
