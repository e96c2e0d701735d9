"""The background of positive bags' scenes (dataset.scene_background): what stands still is background,
what moves or is labelled is not, and a scanner that moved is refused."""

from __future__ import annotations

import numpy as np
import pytest

from components.lidar_legs_cpp import feature_names
from components.lidar_legs_cpp.bags import ScanRecord
from components.lidar_legs_cpp.dataset import LabelledScan, labelled_scans, scene_background
from components.lidar_legs_cpp.training import DEFAULT_DATA

BEAMS = 360
INC = np.radians(0.5)
ANGLE_MIN = -INC * (BEAMS - 1) / 2
KW = dict(match_radius=0.03, jump_distance=0.13, min_points=3, percentile=90.0, tolerance=0.05, share=0.8,
          min_on_background=0.5, min_returns=0.5)


def _disc(ranges: np.ndarray, cx: float, cy: float, r: float) -> None:
    """Ray-casts a disc (a leg or a chair leg) into `ranges`, in place."""
    for i in range(BEAMS):
        a = ANGLE_MIN + i * INC
        d = np.array([np.cos(a), np.sin(a)])
        b = d @ np.array([cx, cy])
        disc = b * b - (cx * cx + cy * cy - r * r)
        if disc >= 0 and b - np.sqrt(disc) > 0:
            ranges[i] = min(ranges[i], b - np.sqrt(disc))


def _scene(k: int, rng: np.random.Generator, moving_x: float | None, wall: float = 4.0,
           wall_sector: float = 60.0) -> np.ndarray:
    """A room: a wall `wall` m ahead (within +-`wall_sector` degrees; nothing beyond), a chair leg standing
    at (2, -1), and a person's leg at (moving_x, 1) when given; 5 mm range noise."""
    angles = ANGLE_MIN + INC * np.arange(BEAMS)
    ranges = np.full(BEAMS, np.inf)
    ahead = np.abs(angles) < np.radians(wall_sector)
    ranges[ahead] = wall / np.cos(angles[ahead])
    _disc(ranges, 2.0, -1.0, 0.03)
    if moving_x is not None:
        _disc(ranges, moving_x, 1.0, 0.06)
    return (ranges + rng.normal(0.0, 0.005, BEAMS)).astype(np.float32)


def _scan(ranges: np.ndarray, t: float, labels: list[tuple[float, float]] = ()) -> LabelledScan:
    rec = ScanRecord(t, "laser", ranges, ANGLE_MIN, INC, 0.05, 10.0)
    return LabelledScan(rec, np.array(labels, float).reshape(-1, 2))


def test_what_stands_still_is_background_and_what_moves_is_not() -> None:
    rng = np.random.default_rng(0)
    # a person walks across the room in 40 scans: at each place for one scan only
    scans = [_scan(_scene(k, rng, 1.0 + 0.05 * k), 0.1 * k) for k in range(40)]
    bg = scene_background(scans, "room", **KW)
    assert bg.on_background > 0.9
    width = bg.segments.features[:, feature_names().index("width")]
    # the chair leg, in every scan (the rest: pieces of the wall between the shadows)
    assert int((width < 0.08).sum()) == len(scans)
    # the walking leg is never background: one unknown segment per scan
    assert bg.unknown == len(scans)
    assert bg.labelled_on_background == 0


def test_a_labelled_leg_is_never_taken_as_background() -> None:
    rng = np.random.default_rng(1)
    # a person standing still for the whole bag is background by the test of the readings, unless labelled
    still = [_scan(_scene(k, rng, 1.5), 0.1 * k) for k in range(20)]
    unlabelled = scene_background(still, "room", **KW)
    labelled = scene_background([_scan(s.scan.ranges, s.scan.t, [(1.5 - 0.06 * 2 / np.pi, 1.0)])
                                 for s in still], "room", **KW)
    assert len(labelled.segments.labels) == len(unlabelled.segments.labels) - len(still)
    assert labelled.labelled_on_background == len(still)


def test_a_person_standing_for_a_while_is_not_background() -> None:
    rng = np.random.default_rng(3)
    # a person stands at one place for 60 % of the bag, then walks on: the background behind is the wall
    scans = [_scan(_scene(k, rng, 1.5 if k < 24 else 0.5 + 0.05 * (k - 24)), 0.1 * k) for k in range(40)]
    bg = scene_background(scans, "room", **KW)
    assert bg.unknown == len(scans)  # the person's leg, in every scan
    width = bg.segments.features[:, feature_names().index("width")]
    assert int((width < 0.08).sum()) == len(scans)  # the chair leg, still background


def test_beams_that_rarely_return_have_no_background() -> None:
    rng = np.random.default_rng(4)
    # the wall covers +-10 degrees only; a leg at (1.5, 1), 34 degrees left, stands there in 20 % of the
    # scans: its beams return only then, so its readings are all those beams ever saw
    scans = [_scan(_scene(k, rng, 1.5 if k % 5 == 0 else None, wall_sector=10.0), 0.1 * k) for k in range(40)]
    bg = scene_background(scans, "room", **KW)
    assert bg.unknown == len(scans) // 5
    loose = scene_background(scans, "room", **{**KW, "min_returns": 0.0})
    assert loose.unknown == 0  # without the rule, the leg would be taken for background


def test_a_scanner_that_moved_is_refused() -> None:
    rng = np.random.default_rng(2)
    # the robot drives towards the wall: no reading stays where it was
    scans = [_scan(_scene(k, rng, None, wall=4.0 - 0.1 * k), 0.1 * k) for k in range(20)]
    with pytest.raises(ValueError, match=r"drive: only .* the scanner moved"):
        scene_background(scans, "drive", **KW)


def test_the_real_positive_bags_have_a_background() -> None:
    bag = DEFAULT_DATA / "training_scans_res_0.33" / "positive_6_extracted.bag"
    if not bag.exists():
        pytest.skip(f"real laser data not found at {bag}")
    scans = labelled_scans(bag)
    bg = scene_background(scans, bag.name, **KW)
    # the room around the labelled arc: walls and furniture, about 25 segments in every scan
    assert bg.on_background > 0.8
    assert len(bg.segments.labels) > 20 * len(scans)
    # a leg is rarely where the background test would put it (legs that stood still; they stay legs)
    labels = sum(len(s.labels) for s in scans)
    assert bg.labelled_on_background < 0.05 * labels
