"""LIDAR leg and person detector: C++ core (jump-distance segmentation, features, AdaBoost) and component."""

from components.lidar_legs_cpp._lidar_legs import (
    Detector,
    LegClassifier,
    ModelError,
    feature_names,
    scan_features,
    segment_scan,
)

__all__ = ["Detector", "LegClassifier", "ModelError", "feature_names", "scan_features", "segment_scan"]
