"""The vision pipeline without a network: 2D detections + synthetic depth -> typed 3D objects, bad input of
every kind named and counted, frames, odometry, configs."""

from __future__ import annotations

import math
from pathlib import Path

import msgspec
import numpy as np
import pytest

from components.vision import _vision
from components.vision.pipeline import (
    ModelMissingError,
    ObjectPipeline,
    VisionInputError,
    box_params,
    camera_up,
    detector_config,
    nms_groups,
)
from components.vision.settings import BoxSection, DetectorSection, FacesConfig, VisionConfig
from components.vision.synthetic import pixel_box, render
from mmr.config import ComponentSection, ConfigError, load
from mmr.messages import Header, Odometry
from mmr.odometry import OdometryError, PoseHistory

ROOT = Path(__file__).resolve().parents[1]
K = (525.0, 525.0, 319.5, 239.5)
CHAIR = ((1.8, -0.15, -0.5), (2.2, 0.35, 0.1))


def config(**tables: object) -> VisionConfig:
    base = VisionConfig(component=ComponentSection(name="vision"))
    return msgspec.structs.replace(base, **tables)


@pytest.fixture(scope="module")
def pipe() -> ObjectPipeline:
    return ObjectPipeline(config(), with_detector=False)


def test_upstream_detection_gives_its_box_in_3d(pipe: ObjectPipeline) -> None:
    depth = render([CHAIR], wall=3.5, holes=0.15, seed=4)
    box = pixel_box(*CHAIR, margin=0.1)
    found = pipe.locate([("Chair", 0.9, box)], depth, 1000.0, K)
    (o,) = found.objects
    assert (o.type, o.label, o.score) == ("chair", "Chair", 0.9)
    assert o.center[1] == pytest.approx(0.1, abs=0.02) and o.center[2] == pytest.approx(-0.2, abs=0.02)
    assert o.center[0] - o.extent[0] / 2 == pytest.approx(1.8, abs=0.02)
    assert o.extent[1] == pytest.approx(0.5, abs=0.02)
    noise = 0.005 + 0.0015 * o.center[0] ** 2
    assert o.error[2] == pytest.approx(o.extent[2] / 2 + noise, abs=1e-6)


def test_float_depth_in_metres_and_nan_holes(pipe: ObjectPipeline) -> None:
    depth = render([CHAIR], wall=3.5).astype(np.float32) / 1000.0
    depth[::7, ::3] = np.nan
    found = pipe.locate([("Chair", 0.9, pixel_box(*CHAIR, margin=0.1))], depth, 1.0, K)
    assert found.objects[0].center[1] == pytest.approx(0.1, abs=0.02)


def test_detections_that_give_no_object_are_counted_by_reason(pipe: ObjectPipeline) -> None:
    depth = render([CHAIR], wall=3.5)
    box = pixel_box(*CHAIR, margin=0.1)
    dets = [
        ("Dog", 0.9, box),  # no type for it
        ("Chair", 0.9, (math.nan, 0.0, 10.0, 10.0)),
        ("Chair", 0.9, (0.0, 0.0, 10.0)),
        ("Chair", 1.5, box),  # score outside [0, 1]
        ("Chair", math.inf, box),
        ("Chair", 0.9, (700.0, 10.0, 800.0, 100.0)),  # outside the image
        ("Chair", 0.9, (100.0, 100.0, 100.0, 200.0)),  # empty
        ("Chair", 0.9, (200.0, 200.0, 100.0, 100.0)),  # inverted
        ("Chair", 0.9, (-1e308, 0.0, 1e308, 10.0)),  # finite corners, a width that is not
        ("Chair", 0.9, (0.0, 0.0, 1e20, 1e20)),  # far beyond any pixel index: shrunk off the image
        ("Chair", 0.9, box),  # the one good detection
    ]
    found = pipe.locate(dets, depth, 1000.0, K)
    assert len(found.objects) == 1
    assert dict(found.dropped) == {"unmapped_class": 1, "bad_box": 5, "bad_score": 2, "no_depth_object": 2}


def test_bad_frames_are_named(pipe: ObjectPipeline) -> None:
    depth = render([CHAIR])
    box = pixel_box(*CHAIR)
    cases = {
        "no_depth": (None, 1000.0, K),
        "bad_depth": (np.zeros((4, 4, 2), np.uint16), 1000.0, K),
        "bad_depth_scale": (depth, 0.0, K),
        "bad_intrinsics": (depth, 1000.0, (math.nan, 525.0, 319.5, 239.5)),
    }
    for reason, (d, scale, k) in cases.items():
        with pytest.raises(VisionInputError) as err:
            pipe.locate([("Chair", 0.9, box)], d, scale, k)
        assert err.value.reason == reason
    with pytest.raises(VisionInputError, match="int32"):
        pipe.locate([], depth.astype(np.int32), 1000.0, K)
    # all-invalid depth: no object, no error
    assert pipe.locate([("Chair", 0.9, box)], np.zeros_like(depth), 1000.0, K).dropped["no_depth_object"] == 1


def test_size_limits_drop_implausible_objects() -> None:
    from components.vision.settings import SizeLimits

    p = ObjectPipeline(
        config(limits={"chair": SizeLimits(min_extent=0.8, max_extent=1.6)}), with_detector=False
    )
    found = p.locate([("Chair", 0.9, pixel_box(*CHAIR, margin=0.1))], render([CHAIR]), 1000.0, K)
    assert found.objects == [] and found.dropped["implausible_size"] == 1


def test_per_type_box_parameters() -> None:
    from components.vision.settings import BoxOverride

    section = BoxSection(merge_distance=0.0, types={"chair": BoxOverride(merge_distance=0.15, shrink=0.1)})
    assert box_params(section, "chair").merge_distance == pytest.approx(0.15)
    assert box_params(section, "chair").shrink == pytest.approx(0.1)
    assert box_params(section, "person").merge_distance == 0.0
    assert box_params(section, "person").shrink == pytest.approx(0.05)


def test_camera_up_and_world_frame() -> None:
    # a camera pitched down by 0.3 rad sees the robot's up tilted backwards
    up = camera_up(0.3, 0.0)
    assert up == pytest.approx((-math.sin(0.3), 0.0, math.cos(0.3)))
    box = _vision.extract_box(render([CHAIR]), 1000.0, K, pixel_box(*CHAIR), _vision.BoxParams())
    # camera 0.1 m ahead of the base and 1 m up; robot at (1, 2) facing +y
    w = _vision.to_world(box, _vision.Pose6(0.1, 0.0, 1.0), 1.0, 2.0, math.pi / 2)
    c = box.center
    assert w.center == pytest.approx((1.0 - c[1], 2.0 + 0.1 + c[0], 1.0 + c[2]), abs=1e-9)
    assert w.error[0] == pytest.approx(box.error[1]) and w.error[1] == pytest.approx(box.error[0])


def test_odometry_poses() -> None:
    poses = PoseHistory("world", max_age=0.2)
    for i in range(5):
        poses.add(
            Odometry(header=Header(stamp=i * 0.1, frame_id="world"), x=i * 0.1, y=0.0, yaw=3.1 + i * 0.02)
        )
    x, _, yaw = poses.at(0.25)
    assert x == pytest.approx(0.25)
    assert math.remainder(yaw - 3.15, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)  # across +-pi
    assert -math.pi < yaw <= math.pi
    assert poses.at(0.55) is not None and poses.at(0.7) is None and poses.at(-0.5) is None
    with pytest.raises(OdometryError) as err:
        poses.add(Odometry(header=Header(stamp=0.3, frame_id="world"), x=0.0, y=0.0, yaw=0.0))
    assert err.value.reason == "odom_time_backwards"
    for bad, reason in ((dict(frame_id="odom"), "odom_wrong_frame"), (dict(x=math.nan), "odom_not_finite")):
        fields = {"frame_id": "world", "x": 0.0, **bad}
        with pytest.raises(OdometryError) as err:
            poses.add(
                Odometry(header=Header(stamp=1.0, frame_id=fields["frame_id"]), x=fields["x"], y=0.0, yaw=0.0)
            )
        assert err.value.reason == reason


def test_missing_model_says_how_to_make_it(tmp_path: Path) -> None:
    with pytest.raises(ModelMissingError, match="make setup"):
        detector_config(DetectorSection(model=str(tmp_path / "none.onnx")))
    labels = tmp_path / "labels.txt"
    labels.write_text("???\nChair\n")
    model = tmp_path / "model.onnx"
    model.write_bytes(b"not a network")
    with pytest.raises(ValueError, match="Persn"):
        detector_config(DetectorSection(model=str(model), labels=str(labels), thresholds={"Persn": 0.2}))
    with pytest.raises(RuntimeError, match="cannot read"):
        _vision.SsdDetector(
            detector_config(DetectorSection(model=str(model), labels=str(labels), thresholds={}))
        )


def test_classes_of_one_type_share_an_nms_group() -> None:
    names = ["???", "Person", "Desk", "Chair", "Table", "Cat"]
    groups = nms_groups(names, {"Person": "person", "Chair": "chair", "Table": "table", "Desk": "table"})
    assert groups[2] == groups[4]  # Desk and Table: both `table`
    assert len({groups[i] for i in (0, 1, 2, 3, 5)}) == 5  # every other class on its own


def test_the_shipped_configs_load_and_typos_are_named(tmp_path: Path) -> None:
    v = load(ROOT / "etc" / "vision.toml", VisionConfig)
    assert v.types["Desk"] == "table" and v.detector.thresholds["Person"] == pytest.approx(0.2)
    assert v.box.types["chair"].merge_distance == pytest.approx(0.15)
    load(ROOT / "etc" / "faces.toml", FacesConfig)
    bad = tmp_path / "vision.toml"
    bad.write_text(
        (ROOT / "etc" / "vision.toml").read_text().replace("cluster_tolerance =", "cluster_tolerence =")
    )
    with pytest.raises(ConfigError, match=r"vision.toml:\d+: key 'box.cluster_tolerence': unknown key"):
        load(bad, VisionConfig)
