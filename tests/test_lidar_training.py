"""`mmr lidar train`'s pipeline on a small part of the real data: reproducible, and an honest report."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from components.lidar_legs_cpp import LegClassifier, feature_names
from components.lidar_legs_cpp.dataset import SegmentSet
from components.lidar_legs_cpp.training import (
    DEFAULT_DATA,
    Split,
    TrainParams,
    build_sets,
    precision_recall_curve,
    run,
    train,
)


def small_params() -> TrainParams:
    return TrainParams(
        train_bags=["positive_2_extracted.bag", "positive_3_extracted.bag"],
        holdout_bags=["positive_6_extracted.bag"],
        weak_count=15,
        max_depth=2,
        calibration_folds=2,
        synthetic_per_scan=0.1,
        target_false_per_scan=0.5,  # the small model's precision floor below is for this operating point
        hard_negative_copies=0,  # the default; test_hard_negatives covers them
    )


def test_training_is_reproducible_and_reports_held_out_figures(tmp_path: Path) -> None:
    if not (DEFAULT_DATA / "training_scans_res_0.33" / "negative_2.bag").exists():
        pytest.skip(f"real laser data not found at {DEFAULT_DATA}")
    a, b = tmp_path / "a" / "m.yml.gz", tmp_path / "b" / "m.yml.gz"
    ra = run(DEFAULT_DATA, a, small_params(), ablations=False)
    rb = run(DEFAULT_DATA, b, small_params(), ablations=False)
    ma, mb = LegClassifier.load(str(a)), LegClassifier.load(str(b))
    assert ma.threshold == mb.threshold
    assert ra["held_out"]["segments"] == rb["held_out"]["segments"]
    seg = ra["held_out"]["segments"]
    # the confusion matrix covers exactly the held-out segments
    assert seg["tp"] + seg["fn"] == ra["held_out"]["positives"]
    assert seg["fp"] + seg["tn"] == ra["held_out"]["negatives"]
    assert seg["precision"] == pytest.approx(seg["tp"] / (seg["tp"] + seg["fp"]))
    assert ra["training"]["synthetic_positives"] > 0
    # the held-out bag's own scenes: the same legs against the room around them, and the training bags'
    # rooms among the training negatives
    sc = ra["held_out"]["scenes"]
    assert sc["tp"] + sc["fn"] == ra["held_out"]["positives"]
    assert sc["fp"] + sc["tn"] > 10 * sc["scans"] > 0
    assert sc["recall"] == pytest.approx(seg["recall"])
    assert 0 < ra["training"]["scene_negatives"] < ra["training"]["negatives"]
    # the false legs in the scenes, counted again from the model and the held-out scenes' segments
    p = small_params()
    training, held, _scans, _neg = build_sets(DEFAULT_DATA, p)
    assert sc["fp"] == int((ma.margins(held.scene_negatives.features) > ma.threshold).sum())
    # the training split holds the people-free background and the training bags' scenes
    split = training.split(p)
    assert len(split.negatives.labels) == len(training.negatives.labels) + ra["training"]["scene_negatives"]
    assert any(src.endswith(":scene") for src in split.negatives.source)
    # whole bags are held out: none of the training bags is evaluated on
    assert not set(ra["params"]["train_bags"]) & set(ra["params"]["holdout_bags"])
    # even a small model separates legs from background on data it never saw
    assert seg["recall"] > 0.3 and seg["precision"] > 0.5
    # the operating points come from the same cross-validation: the model's threshold is the one of its
    # target, and allowing more false legs lowers the threshold and never loses a held-out leg
    points = ra["operating_points"]
    assert [o["target_false_per_scan"] for o in points] == [0.25, 0.5, 0.75, 1.0]
    # ... unless the scenes' cross-validated precision asks for a stricter one
    cal = ra["calibration"]
    assert cal["threshold_for_false_per_scan"] == pytest.approx(points[1]["threshold"])
    assert ma.threshold == pytest.approx(max(points[1]["threshold"], cal["threshold_for_scene_precision"]))
    if cal["threshold_for_scene_precision"] >= cal["threshold_for_false_per_scan"]:
        # the scenes' rule decided: the validation kept its precision
        assert cal["validation_scene_precision"] >= small_params().target_scene_precision
    assert [o["threshold"] for o in points] == sorted((o["threshold"] for o in points), reverse=True)
    assert [o["recall"] for o in points] == sorted(o["recall"] for o in points)
    assert points[0]["false_per_negative_scan"] <= points[-1]["false_per_negative_scan"]
    report = json.loads((tmp_path / "a" / "m_report.json").read_text())
    assert report["params"]["weak_count"] == 15
    assert "precision" in (tmp_path / "a" / "m_report.md").read_text()
    assert (tmp_path / "a" / "m_pr.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_precision_recall_curve_counts_every_threshold() -> None:
    class Margins:  # stands in for a trained classifier: known margins per row's first feature
        def margins(self, features: np.ndarray) -> np.ndarray:
            return features[:, 0].astype(np.float64)

    width = len(feature_names())
    pos = SegmentSet(np.array([[3.0] + [0.0] * (width - 1), [1.0] + [0.0] * (width - 1)], np.float32),
                     np.ones(2, np.int32))
    neg = SegmentSet(np.array([[2.0] + [0.0] * (width - 1), [0.0] * width], np.float32),
                     np.zeros(2, np.int32))
    precision, recall = precision_recall_curve(Margins(), Split(pos, neg))  # type: ignore[arg-type]
    # thresholds from the strictest: leg 3, not 2, leg 1, not 0
    assert precision.tolist() == pytest.approx([1.0, 0.5, 2 / 3, 0.5])
    assert recall.tolist() == [0.5, 0.5, 1.0, 1.0]


def test_missing_data_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="not found"):
        run(tmp_path, tmp_path / "m.yml.gz", small_params(), ablations=False)


def test_hard_negatives_are_weighted_up_reproducibly() -> None:
    # legs: feature 0 around 1; background around 0, and a few leg-like background rows around 0.8
    rng = np.random.default_rng(0)
    f = len(feature_names())
    legs = rng.normal(0.0, 0.1, (200, f)).astype(np.float32)
    legs[:, 0] += 1.0
    background = rng.normal(0.0, 0.1, (2000, f)).astype(np.float32)
    background[:40, 0] += 0.8
    pos, neg = SegmentSet(), SegmentSet()
    pos.extend(legs, np.ones(len(legs)), "legs")
    neg.extend(background, np.zeros(len(background)), "background")
    split = Split(pos, neg)
    p = TrainParams(weak_count=10, max_depth=2, hard_negatives=40, hard_negative_copies=3)
    plain = train(split, TrainParams(weak_count=10, max_depth=2, hard_negative_copies=0))
    a, b = train(split, p), train(split, p)
    assert np.array_equal(a.margins(background), b.margins(background))
    # the leg-like background rows count more in the second fit: they score lower than in a plain one
    assert a.margins(background[:40]).mean() < plain.margins(background[:40]).mean()
