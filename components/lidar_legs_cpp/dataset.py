"""The training set of the leg classifier, from leg_tracker's labelled real scans.

Positives: in the positive bags, every segment whose centroid lies within `match_radius` of a leg label
(labels are cluster centroids, written just before their scan). Other segments of positive bags are
not used: the labels only cover an arc in front of the scanner, so an unlabelled segment there may
well be a leg. Negatives: every segment of the people-free bag. Features are computed by the C++ core.
"""

from __future__ import annotations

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
    bags: Iterable[Path], match_radius: float, jump_distance: float, min_points: int
) -> tuple[SegmentSet, int, int]:
    """Matched leg segments of positive bags. Returns (set, labels matched, labels in all)."""
    out = SegmentSet()
    matched = total = 0
    for bag in bags:
        rows = []
        for ls in labelled_scans(bag):
            feats, cents = scan_features(ls.scan, jump_distance, min_points)
            m = match_segments(cents, ls.labels, match_radius)
            total += len(m)
            matched += int((m >= 0).sum())
            rows.extend(feats[i] for i in m if i >= 0)
        if rows:
            out.extend(np.stack(rows), np.ones(len(rows)), f"{bag.name}:{POSITIVE_TOPIC}")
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
