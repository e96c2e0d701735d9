"""The leg and person detector on one scan, as Python objects (the work is done by the C++ core)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from components.lidar_legs_cpp import _lidar_legs
from components.lidar_legs_cpp._lidar_legs import ModelError

__all__ = ["DEFAULT_MODEL", "Detection", "LegDetector", "ModelError"]

DEFAULT_MODEL = Path(__file__).resolve().parent / "model" / "leg_boost.yml.gz"


@dataclass(frozen=True)
class Detection:
    """Legs (k, 6): x, y, score, margin, sx, sy; persons (p, 5): x, y, score, ex, ey. Laser frame, metres."""

    legs: np.ndarray
    persons: np.ndarray
    segments: int

    def to_json(self, t: float) -> dict:
        """The `mmr lidar detect-bag` line: {"t", "legs": [{"x","y","score"}], "persons": [...]}."""
        return {
            "t": t,
            "legs": [
                {"x": round(float(r[0]), 4), "y": round(float(r[1]), 4), "score": round(float(r[2]), 4)}
                for r in self.legs
            ],
            "persons": [
                {"x": round(float(r[0]), 4), "y": round(float(r[1]), 4), "score": round(float(r[2]), 4)}
                for r in self.persons
            ],
        }


class LegDetector:
    """Loads a model (ModelError if unusable) and detects legs and persons in scans.

    Args:
        model: path of a model written by `mmr lidar train` (default: the committed one).
        jump_distance: segmentation threshold, metres; must be the one the model was trained with.
        min_points: smallest segment kept.
        margin_threshold: a segment is a leg when the boosted sum exceeds this; None = the model's
            calibrated threshold.
        max_leg_distance: legs farther than this (metres) are ignored; 0 = no limit.
        use_median: leg pose from the median of its points rather than the centroid.
        max_pair_distance, lone_leg_error, min_error: pairing into persons (metres), see persons.hpp.
    """

    def __init__(
        self,
        model: Path | str = DEFAULT_MODEL,
        *,
        jump_distance: float = 0.13,
        min_points: int = 3,
        margin_threshold: float | None = None,
        max_leg_distance: float = 0.0,
        use_median: bool = False,
        max_pair_distance: float = 0.8,
        lone_leg_error: float = 0.25,
        min_error: float = 0.05,
    ) -> None:
        if margin_threshold is not None and not math.isfinite(margin_threshold):
            # the core takes NaN for "the model's own": a NaN given here must not pass for that
            raise ValueError(f"margin_threshold {margin_threshold} is not a finite number")
        self.model_path = Path(model)
        self.classifier = _lidar_legs.LegClassifier.load(str(self.model_path))
        self._det = _lidar_legs.Detector(
            self.classifier,
            jump_distance,
            min_points,
            math.nan if margin_threshold is None else margin_threshold,
            max_leg_distance,
            use_median,
            max_pair_distance,
            lone_leg_error,
            min_error,
        )

    def detect(
        self, ranges: np.ndarray, angle_min: float, angle_increment: float, range_min: float, range_max: float
    ) -> Detection:
        """Raises ValueError for a scan with unusable geometry (non-finite angles, range_max <= range_min)."""
        legs, persons, segments = self._det.detect(
            np.asarray(ranges, dtype=np.float32), angle_min, angle_increment, range_min, range_max
        )
        return Detection(legs, persons, int(segments))
