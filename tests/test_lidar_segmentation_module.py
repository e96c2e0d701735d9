"""The pybind11 module of the LIDAR core, on crafted scans and on a real bag."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from components.lidar_legs_cpp import segment_scan

BAGS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "laser" / "leg_tracker"


def test_segments_a_crafted_scan():
    ranges = np.full(181, 2.0, dtype=np.float32)
    ranges[80:90] = 1.0  # an object in front of the wall
    ranges[100] = np.nan
    points, beams = segment_scan(ranges, -math.pi / 2, math.pi / 180, 0.05, 10.0)
    assert [len(b) for b in beams] == [80, 10, 90]
    assert beams[1][0] == 80 and beams[1][-1] == 89
    # the object's points are 1 m from the sensor
    assert np.allclose(np.hypot(points[1][:, 0], points[1][:, 1]), 1.0)


def test_rejects_a_scan_with_unusable_geometry():
    with pytest.raises(ValueError, match="range_max"):
        segment_scan(np.ones(10, dtype=np.float32), 0.0, 0.01, 1.0, 1.0)


def test_segments_a_real_bag():
    bag = BAGS / "training_scans_res_0.33" / "positive_6_extracted.bag"
    if not bag.exists():
        pytest.skip(f"real laser data not found at {bag}")
    from rosbags.rosbag1 import Reader
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS1_NOETIC)
    counts = []
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == "/training_scan"]
        for i, (conn, _t, raw) in enumerate(reader.messages(connections=conns)):
            scan = typestore.deserialize_ros1(raw, conn.msgtype)
            _points, beams = segment_scan(
                np.asarray(scan.ranges, dtype=np.float32),
                scan.angle_min,
                scan.angle_increment,
                scan.range_min,
                scan.range_max,
            )
            assert all(len(b) >= 3 for b in beams)
            counts.append(len(beams))
            if i >= 20:
                break
    assert len(counts) == 21
    assert min(counts) >= 2  # a room seen by a 270-degree scanner is never one segment


def test_features_and_committed_model_on_real_bags():
    pos_bag = BAGS / "training_scans_res_0.33" / "positive_7_extracted.bag"
    neg_bag = BAGS / "training_scans_res_0.33" / "negative_2.bag"
    if not (pos_bag.exists() and neg_bag.exists()):
        pytest.skip(f"real laser data not found under {BAGS}")
    from components.lidar_legs_cpp import LegClassifier, feature_names
    from components.lidar_legs_cpp.bags import iter_scans
    from components.lidar_legs_cpp.dataset import labelled_scans, match_segments, scan_features
    from components.lidar_legs_cpp.detector import DEFAULT_MODEL

    clf = LegClassifier.load(str(DEFAULT_MODEL))
    legs = []
    for ls in labelled_scans(pos_bag)[::5]:
        feats, cents = scan_features(ls.scan, 0.13, 3)
        assert feats.shape == (len(cents), len(feature_names())) and np.isfinite(feats).all()
        legs.extend(feats[i] for i in match_segments(cents, ls.labels, 0.03) if i >= 0)
    background = [scan_features(s, 0.13, 3)[0] for s in list(iter_scans(neg_bag, "/rear_scan"))[-40:]]
    leg_margins = clf.margins(np.stack(legs))
    bg_margins = clf.margins(np.concatenate(background))
    assert len(legs) > 50
    # a held-out bag (positive_7) and held-out background scans (the end of negative_2)
    assert (leg_margins > clf.threshold).mean() > 0.5
    assert (bg_margins > clf.threshold).mean() < 0.05
    width = feature_names().index("width")
    assert 0.05 < np.median(np.stack(legs)[:, width]) < 0.3  # a leg is about a hand's breadth wide
