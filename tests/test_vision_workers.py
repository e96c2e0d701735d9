"""The vision and face components' workers on hostile input, without the transport: every bad message is
a counted rejection, and nothing non-finite or absurd reaches a published object."""

from __future__ import annotations

import math
from pathlib import Path

import msgspec
import numpy as np
import pytest

from components.vision.faces import FaceWorker
from components.vision.objects import VisionWorker
from components.vision.settings import FacesConfig, VisionConfig
from mmr import messages as m
from mmr.component import Rejected
from mmr.config import load

ROOT = Path(__file__).resolve().parents[1]
K = m.CameraIntrinsics(fx=525.0, fy=525.0, cx=319.5, cy=239.5)
DEPTH = m.Array.from_numpy(np.full((480, 640), 2000, np.uint16))  # a wall 2 m away


def _without_odometry(cfg):
    return msgspec.structs.replace(cfg, output=msgspec.structs.replace(cfg.output, require_odometry=False))


@pytest.fixture(scope="module")
def vision() -> VisionWorker:
    cfg = _without_odometry(load(ROOT / "etc" / "vision.toml", VisionConfig))
    no_frames = msgspec.structs.replace(cfg.camera, frames=False)  # the simulator's path: no SSD network
    return VisionWorker(msgspec.structs.replace(cfg, camera=no_frames))


@pytest.fixture(scope="module")
def faces() -> FaceWorker:
    return FaceWorker(_without_odometry(load(ROOT / "etc" / "faces.toml", FacesConfig)))


def _detections(stamp: float, *boxes: tuple[float, float, float, float]) -> m.Detections2D:
    return m.Detections2D(header=m.Header(stamp=stamp, frame_id="camera"), intrinsics=K, depth=DEPTH,
                          detections=[m.Detection2D(label="Person", score=0.9, box=b) for b in boxes])


def _faces(stamp: float, *boxes: tuple[float, float, float, float]) -> m.FaceIdResult:
    return m.FaceIdResult(header=m.Header(stamp=stamp, frame_id="face_camera"), intrinsics=K, depth=None,
                          faces=[m.FaceId(box=b, identity="Ale", score=0.9) for b in boxes])


@pytest.mark.parametrize("stamp", [math.nan, math.inf, -math.inf])
def test_a_non_finite_stamp_is_rejected_before_any_work(vision: VisionWorker, faces: FaceWorker,
                                                        stamp: float) -> None:
    with pytest.raises(Rejected) as err:
        vision.on_detections(_detections(stamp, (200.0, 50.0, 400.0, 470.0)))
    assert err.value.reason == "bad_stamp"
    with pytest.raises(Rejected) as err:
        faces.on_faces(_faces(stamp, (300.0, 200.0, 340.0, 250.0)))
    assert err.value.reason == "bad_stamp"


def test_boxes_beyond_any_pixel_index_are_counted_not_fatal(vision: VisionWorker) -> None:
    # corners of 1e20 pixels crashed the 3D-box core (a double that no int holds); now they are clamped
    before = dict(vision.counts)
    out = vision.on_detections(_detections(1.0, (0.0, 0.0, 1e20, 1e20), (-1e308, 0.0, 1e308, 10.0),
                                           (200.0, 50.0, 400.0, 470.0)))
    assert out is not None and all(math.isfinite(v) for o in out.objects for v in o.pose[:3])
    assert vision.counts["dropped_bad_box"] == before.get("dropped_bad_box", 0) + 1


def test_inverted_face_boxes_place_nobody(faces: FaceWorker) -> None:
    # located from their size (no depth), inverted boxes once put a face tens of kilometres away
    before = faces.counts["dropped_bad_box"]
    out = faces.on_faces(_faces(1.0, (0.0, 1e9, 300.0, 0.0), (400.0, 300.0, 300.0, 200.0),
                                (1e5, 1e5, 1e5 + 40.0, 1e5 + 50.0), (300.0, 200.0, 340.0, 250.0)))
    assert out is not None and len(out.objects) == 1
    assert math.hypot(*out.objects[0].pose[:2]) < 10.0
    assert faces.counts["dropped_bad_box"] == before + 3  # inverted twice, and far outside the image
