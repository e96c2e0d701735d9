"""Synthetic depth images of boxes in front of a wall and above a floor, for tests and benchmarks.

Camera frame REP-103 (x forward, y left, z up); pixel (u, v) looks along (1, -(u - cx)/fx, -(v - cy)/fy), so
the depth of a pixel is the x at which its ray meets the first surface.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

Corners = tuple[Sequence[float], Sequence[float]]  # (lo, hi) corners of an axis-aligned box, metres


def render(
    boxes: Sequence[Corners],
    *,
    width: int = 640,
    height: int = 480,
    intrinsics: tuple[float, float, float, float] = (525.0, 525.0, 319.5, 239.5),
    wall: float = 3.0,
    floor: float | None = None,
    holes: float = 0.0,
    scale: float = 1000.0,
    seed: int = 0,
) -> np.ndarray:
    """A uint16 depth image (units per metre = scale, 0 = none) of `boxes` before a wall at range `wall`
    (metres) and above a floor at height `floor` (None: none), with a random fraction `holes` of pixels
    without depth."""
    fx, fy, cx, cy = intrinsics
    u, v = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    d = np.stack([np.ones_like(u), -(u - cx) / fx, -(v - cy) / fy], axis=-1)
    depth = np.full(u.shape, wall)
    if floor is not None:
        with np.errstate(divide="ignore"):
            t = np.where(d[..., 2] < 0, floor / d[..., 2], np.inf)
        depth = np.minimum(depth, t)
    for lo, hi in boxes:
        lo_, hi_ = np.asarray(lo, float), np.asarray(hi, float)
        with np.errstate(divide="ignore", invalid="ignore"):
            ta, tb = lo_ / d, hi_ / d
        t0 = np.minimum(ta, tb).max(axis=-1)
        t1 = np.maximum(ta, tb).min(axis=-1)
        hit = (t0 <= t1) & (t0 > 0)
        depth = np.where(hit & (t0 < depth), t0, depth)
    out = np.round(depth * scale).clip(0, 65535).astype(np.uint16)
    if holes > 0:
        out[np.random.default_rng(seed).random(out.shape) < holes] = 0
    return out


def pixel_box(
    lo: Sequence[float],
    hi: Sequence[float],
    *,
    margin: float = 0.0,
    intrinsics: tuple[float, float, float, float] = (525.0, 525.0, 319.5, 239.5),
) -> tuple[float, ...]:
    """The pixel box (x_min, y_min, x_max, y_max) of a box's front face, grown by `margin` of its size."""
    fx, fy, cx, cy = intrinsics
    x = lo[0]
    u0, u1 = cx - hi[1] * fx / x, cx - lo[1] * fx / x
    v0, v1 = cy - hi[2] * fy / x, cy - lo[2] * fy / x
    mu, mv = (u1 - u0) * margin, (v1 - v0) * margin
    return (u0 - mu, v0 - mv, u1 + mu, v1 + mv)
