"""The training set of the leg classifier, from leg_tracker's labelled real scans.

Positives: in the positive bags, every segment whose centroid lies within `match_radius` of a leg label
(labels are cluster centroids, written just before their scan). Negatives: every segment of the
people-free bag, and the segments of the positive bags that lie on their scanner's still background
(`scene_background`). The other segments of positive bags are not used: the labels only cover an arc in
front of the scanner, so an unlabelled segment that moves may well be a leg. Features are computed by the
C++ core.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from components.lidar_legs_cpp import _lidar_legs
from components.lidar_legs_cpp.bags import ScanRecord, iter_scans, iter_scans_and_labels

POSITIVE_TOPIC = "/training_scan"
LABEL_TOPIC = "/leg_cluster_positions"
NEGATIVE_TOPICS = ("/left_scan", "/rear_scan", "/right_scan")


@dataclass
class SegmentSet:
    """Segments' features with their labels and where they came from."""

    features: np.ndarray = field(
        default_factory=lambda: np.zeros((0, len(_lidar_legs.feature_names())), np.float32)
    )
    labels: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    source: list[str] = field(default_factory=list)  # "bag:topic" of each row

    def extend(self, features: np.ndarray, labels: np.ndarray, source: str) -> None:
        self.features = np.concatenate([self.features, features.astype(np.float32)])
        self.labels = np.concatenate([self.labels, labels.astype(np.int32)])
        self.source.extend([source] * len(labels))

    def __add__(self, other: SegmentSet) -> SegmentSet:
        out = SegmentSet(
            np.concatenate([self.features, other.features]),
            np.concatenate([self.labels, other.labels]),
            self.source + other.source,
        )
        return out


@dataclass
class LabelledScan:
    scan: ScanRecord
    labels: np.ndarray  # (k, 2) leg centroids, laser frame


def scan_features(scan: ScanRecord, jump_distance: float, min_points: int) -> tuple[np.ndarray, np.ndarray]:
    """(features (m, F), centroids (m, 2)) of a scan's segments, from the C++ core."""
    feats, centroids, _beams = _lidar_legs.scan_features(
        scan.ranges,
        scan.angle_min,
        scan.angle_increment,
        scan.range_min,
        scan.range_max,
        jump_distance,
        min_points,
    )
    return feats, centroids


def labelled_scans(bag: Path) -> list[LabelledScan]:
    """The scans of a positive bag with the labels written just before each."""
    out: list[LabelledScan] = []
    pending = np.zeros((0, 2))
    for kind, item in iter_scans_and_labels(bag, POSITIVE_TOPIC, LABEL_TOPIC):
        if kind == "labels":
            pending = item  # type: ignore[assignment]
        else:
            out.append(LabelledScan(item, pending))  # type: ignore[arg-type]
            pending = np.zeros((0, 2))
    return out


def match_segments(centroids: np.ndarray, labels: np.ndarray, radius: float) -> np.ndarray:
    """Index of the segment matched to each label (-1: none within `radius`), nearest first, one-to-one."""
    match = np.full(len(labels), -1, dtype=int)
    if len(labels) == 0 or len(centroids) == 0:
        return match
    d = np.hypot(centroids[None, :, 0] - labels[:, None, 0], centroids[None, :, 1] - labels[:, None, 1])
    taken: set[int] = set()
    for flat in np.argsort(d, axis=None):
        li, si = np.unravel_index(flat, d.shape)
        if d[li, si] > radius:
            break
        if match[li] < 0 and si not in taken:
            match[li] = si
            taken.add(int(si))
    return match


def positive_segments(
    scans: Iterable[LabelledScan], source: str, match_radius: float, jump_distance: float, min_points: int
) -> tuple[SegmentSet, int, int]:
    """Matched leg segments of a positive bag's scans (`labelled_scans`). Returns (set, labels matched,
    labels in all)."""
    out = SegmentSet()
    matched = total = 0
    rows = []
    for ls in scans:
        feats, cents = scan_features(ls.scan, jump_distance, min_points)
        m = match_segments(cents, ls.labels, match_radius)
        total += len(m)
        matched += int((m >= 0).sum())
        rows.extend(feats[i] for i in m if i >= 0)
    if rows:
        out.extend(np.stack(rows), np.ones(len(rows)), f"{source}:{POSITIVE_TOPIC}")
    return out, matched, total


def negative_scans(bag: Path, holdout_fraction: float) -> tuple[list[ScanRecord], list[ScanRecord]]:
    """(training, held-out) scans of the people-free bag: per topic, the last `holdout_fraction` of its
    time span is held out (consecutive scans are near duplicates, so a random split would leak)."""
    train: list[ScanRecord] = []
    held: list[ScanRecord] = []
    for topic in NEGATIVE_TOPICS:
        scans = list(iter_scans(bag, topic))
        if not scans:
            continue
        t0, t1 = scans[0].t, scans[-1].t
        cut = t1 - holdout_fraction * (t1 - t0)
        for s in scans:
            (held if s.t > cut else train).append(s)
    return train, held


def background(per_scan: Iterable[np.ndarray], source: str) -> SegmentSet:
    """Segments' features of people-free scans (one (m, F) array per scan), all labelled background."""
    out = SegmentSet()
    feats = list(per_scan)
    if feats:
        f = np.concatenate(feats)
        out.extend(f, np.zeros(len(f)), source)
    return out


def negative_segments(
    scans: Iterable[ScanRecord], jump_distance: float, min_points: int, source: str
) -> SegmentSet:
    return background((scan_features(s, jump_distance, min_points)[0] for s in scans), source)


@dataclass
class SceneBackground:
    """The background segments of a positive bag's scenes, found by background subtraction."""

    segments: SegmentSet  # segments whose readings lie on the bag's background: walls, furniture
    unknown: int  # segments neither matched to a label nor on the background (people outside the
    # labelled arc, the extraction's cut-out, background pieces half hidden by a passer-by)
    labelled_on_background: int  # matched leg segments the test would call background: a person who
    # stood in the same beams for most of the bag (few; they stay positives)
    on_background: float  # share of the bag's valid readings within tolerance of the background


def _valid_ranges(scan: ScanRecord) -> np.ndarray:
    r = np.asarray(scan.ranges, dtype=np.float64).copy()
    r[~np.isfinite(r) | (r < scan.range_min) | (r > scan.range_max)] = np.nan
    return r


def scene_background(
    scans: list[LabelledScan],
    source: str,
    *,
    match_radius: float,
    jump_distance: float,
    min_points: int,
    percentile: float,
    tolerance: float,
    share: float,
    min_on_background: float,
    min_returns: float,
) -> SceneBackground:
    """The background segments of a bag recorded by a scanner that stood still.

    leg_tracker's positive bags label only the legs inside an arc, but their scans hold the whole room
    around it. Where the scanner stood still, each beam's background is the `percentile` (a far one:
    a person standing in a beam for a while must not become the background) of its valid readings over
    the bag; a segment not matched to a label is background when at least `share` of its readings lie
    within `tolerance` of their beams' background. A beam has a background only when it returns in at
    least `min_returns` of the scans: one that rarely does (leg_tracker cut the room out around the
    labelled arc, leaving only the legs) would take whatever passed through it, often a leg, for the
    background. Everything else is left unknown, not used: a moving or half-hidden segment may be a
    person the labels do not cover.

    Raises ValueError when fewer than `min_on_background` of the bag's readings lie on its background:
    the scanner moved and the bag's scenes have no single background.
    """
    if not scans:
        return SceneBackground(SegmentSet(), 0, 0, 0.0)
    beams = len(scans[0].scan.ranges)
    if any(len(ls.scan.ranges) != beams for ls in scans):
        raise ValueError(f"{source}: scans of different lengths, not one scanner standing still")
    ranges = np.stack([_valid_ranges(ls.scan) for ls in scans])
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # beams that never return: an all-NaN column
        background_range = np.nanpercentile(ranges, percentile, axis=0)
    valid = np.isfinite(ranges)
    background_range[valid.mean(axis=0) < min_returns] = np.nan
    with np.errstate(invalid="ignore"):
        on = np.abs(ranges - background_range) < tolerance
    on_background = float(on[valid].mean()) if valid.any() else 0.0
    if on_background < min_on_background:
        raise ValueError(
            f"{source}: only {on_background:.0%} of the readings lie within {tolerance} m of the bag's "
            f"background (at least {min_on_background:.0%} needed): the scanner moved, so the bag's "
            "scenes give no background segments"
        )
    rows: list[np.ndarray] = []
    unknown = labelled_on = 0
    for k, ls in enumerate(scans):
        s = ls.scan
        feats, centroids, first_last = _lidar_legs.scan_features(
            s.ranges, s.angle_min, s.angle_increment, s.range_min, s.range_max, jump_distance, min_points
        )
        matched = {int(i) for i in match_segments(centroids, ls.labels, match_radius) if i >= 0}
        for j, (first, last) in enumerate(np.asarray(first_last).reshape(-1, 2)):
            idx = np.arange(first, last + 1) if first <= last else np.r_[first:beams, 0 : last + 1]
            idx = idx[valid[k, idx]]
            is_background = len(idx) > 0 and on[k, idx].mean() >= share
            if j in matched:
                labelled_on += bool(is_background)
            elif is_background:
                rows.append(feats[j])
            else:
                unknown += 1
    out = SegmentSet()
    if rows:
        out.extend(np.stack(rows), np.zeros(len(rows)), f"{source}:scene")
    return SceneBackground(out, unknown, labelled_on, on_background)
