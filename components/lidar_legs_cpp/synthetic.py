"""Synthetic legs ray-cast into real scans, to augment the training set.

leg_tracker's positive scans were cut out of their surroundings, so every real leg in them stands in
empty space. Drawing leg pairs (circles of a leg's radius, a stride apart) into the people-free real
scans gives positives in real clutter, with the scanner's own geometry, which is what a robot (and the
project's simulator) sees: people among furniture.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from components.lidar_legs_cpp.bags import ScanRecord


def cast_circle(scan: ScanRecord, cx: float, cy: float, r: float) -> np.ndarray:
    """The scan's ranges with a circle of radius r at (cx, cy) (laser frame) drawn in (nearest hit)."""
    ranges = scan.ranges.astype(np.float64).copy()
    a = scan.angle_min + scan.angle_increment * np.arange(len(ranges))
    b = np.cos(a) * cx + np.sin(a) * cy
    disc = b * b - (cx * cx + cy * cy - r * r)
    hit = disc >= 0
    t = np.where(hit, b - np.sqrt(np.where(hit, disc, 0.0)), np.inf)
    valid = np.isfinite(ranges) & (ranges >= scan.range_min) & (ranges <= scan.range_max)
    closer = hit & (t > scan.range_min) & (~valid | (t < ranges))
    ranges[closer] = t[closer]
    return ranges


def add_leg_pair(
    scan: ScanRecord,
    rng: np.random.Generator,
    max_distance: float = 5.0,
    noise: tuple[float, float] = (0.005, 0.025),
) -> tuple[ScanRecord, np.ndarray]:
    """A copy of `scan` with one person's two legs drawn in front of what it saw, and the legs' centres.

    The person stands in the scanner's field of view between 0.5 m and `max_distance`; each leg is a
    circle of radius 5-8 cm, the legs 10-45 cm apart centre to centre; the range noise added to the
    legs' readings has a standard deviation drawn from `noise` (metres): scanners differ (0.5-2.5 cm).
    """
    fov = scan.angle_increment * (len(scan.ranges) - 1)
    lo, hi = sorted((scan.angle_min, scan.angle_min + fov))
    bearing = rng.uniform(lo + 0.05, hi - 0.05)
    dist = rng.uniform(0.5, max_distance)
    sep = rng.uniform(0.10, 0.45)
    heading = rng.uniform(0, np.pi)
    px, py = dist * np.cos(bearing), dist * np.sin(bearing)
    centres = np.array(
        [
            [px + 0.5 * sep * np.cos(heading), py + 0.5 * sep * np.sin(heading)],
            [px - 0.5 * sep * np.cos(heading), py - 0.5 * sep * np.sin(heading)],
        ]
    )
    ranges = scan.ranges.astype(np.float64)
    before = ranges.copy()
    for cx, cy in centres:
        ranges = cast_circle(replace(scan, ranges=ranges), cx, cy, rng.uniform(0.05, 0.08))
    changed = ranges != before
    ranges[changed] += rng.normal(0.0, rng.uniform(*noise), int(changed.sum()))
    return replace(scan, ranges=ranges.astype(np.float32)), centres
