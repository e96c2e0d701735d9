"""LIDAR leg and person detector: C++ core (jump-distance segmentation, features, AdaBoost) and component."""

from components.lidar_legs_cpp._lidar_legs import segment_scan

__all__ = ["segment_scan"]
