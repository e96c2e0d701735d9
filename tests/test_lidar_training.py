"""`mmr lidar train`'s pipeline on a small part of the real data: reproducible, and an honest report."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from components.lidar_legs_cpp import LegClassifier
from components.lidar_legs_cpp.training import DEFAULT_DATA, TrainParams, run


def small_params() -> TrainParams:
    return TrainParams(
        train_bags=["positive_2_extracted.bag", "positive_3_extracted.bag"],
        holdout_bags=["positive_6_extracted.bag"],
        weak_count=15,
        max_depth=2,
        calibration_folds=2,
        synthetic_per_scan=0.1,
        target_false_per_scan=0.5,  # the small model's precision floor below is for this operating point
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
    # whole bags are held out: none of the training bags is evaluated on
    assert not set(ra["params"]["train_bags"]) & set(ra["params"]["holdout_bags"])
    # even a small model separates legs from background on data it never saw
    assert seg["recall"] > 0.3 and seg["precision"] > 0.5
    # the operating points come from the same cross-validation: the model's threshold is the one of its
    # target, and allowing more false legs lowers the threshold and never loses a held-out leg
    points = ra["operating_points"]
    assert [o["target_false_per_scan"] for o in points] == [0.25, 0.5, 1.0]
    assert points[1]["threshold"] == pytest.approx(ma.threshold)
    assert points[0]["threshold"] >= points[1]["threshold"] >= points[2]["threshold"]
    assert points[0]["recall"] <= points[1]["recall"] <= points[2]["recall"]
    assert points[0]["false_per_negative_scan"] <= points[2]["false_per_negative_scan"]
    report = json.loads((tmp_path / "a" / "m_report.json").read_text())
    assert report["params"]["weak_count"] == 15
    assert "precision" in (tmp_path / "a" / "m_report.md").read_text()


def test_missing_data_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="not found"):
        run(tmp_path, tmp_path / "m.yml.gz", small_params(), ablations=False)
