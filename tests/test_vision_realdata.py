"""The detector and the 3D boxes on the real RGB-D frames of ../shared/data/rgbd: the TUM desk, two chairs,
the living-room chair, PCL's five people, and the darknet person photo (scores against the reference that
../shared/design/VISION_MODEL.md reports from the TFLite runtime)."""

from __future__ import annotations

import io
import itertools
from pathlib import Path

import msgspec
import numpy as np
import pytest

from components.vision import _vision
from components.vision.pipeline import ObjectPipeline, detector_config
from components.vision.settings import VisionConfig
from mmr.config import load

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "rgbd"
MODEL = ROOT / "models" / "ssd_mobilenetv2_oidv4.onnx"
K = (525.0, 525.0, 319.5, 239.5)

pytestmark = [
    pytest.mark.skipif(not DATA.is_dir(), reason=f"real RGB-D data not found at {DATA}"),
    pytest.mark.skipif(not MODEL.is_file(), reason=f"detector model {MODEL} missing: run `make setup`"),
]


@pytest.fixture(scope="module")
def pipe() -> ObjectPipeline:
    return ObjectPipeline(load(ROOT / "etc" / "vision.toml", VisionConfig), up=(0.0, 0.0, 1.0))


def frame(color: str, depth: str) -> tuple[np.ndarray, np.ndarray]:
    return _vision.read_image(str(DATA / color)), _vision.read_depth(str(DATA / depth))


def box_median(depth: np.ndarray, scale: float, box: tuple[float, ...]) -> float:
    """The median valid depth inside a pixel box, metres: the reference the 3D centres must agree with."""
    x0, y0, x1, y1 = (round(v) for v in box)
    patch = depth[y0:y1, x0:x1].astype(float) / scale
    return float(np.median(patch[patch > 0]))


def test_tum_two_chairs_and_a_desk(pipe: ObjectPipeline) -> None:
    rgb, depth = frame("tum_rgbd_desk_chairs/TUM_color.png", "tum_rgbd_desk_chairs/TUM_depth.png")
    found = pipe.detect_and_locate(rgb, depth, 5000.0, K)
    chairs = sorted((o for o in found.objects if o.type == "chair"), key=lambda o: o.box[0])
    tables = [o for o in found.objects if o.type == "table"]
    assert len(chairs) == 2, found
    assert len(tables) == 1 and tables[0].label == "Desk"
    # the scores of the TFLite reference (VISION_MODEL.md): Chair 0.69 and 0.51, Desk 0.65
    assert [round(c.score, 2) for c in chairs] == pytest.approx([0.69, 0.51], abs=0.015)
    assert tables[0].score == pytest.approx(0.65, abs=0.015)
    for o in [*chairs, *tables]:
        median = box_median(depth, 5000.0, o.box)
        assert abs(o.center[0] - median) < 0.35, (o, median)
    for c in chairs:
        assert 0.4 <= max(c.extent) <= 1.2, c  # the size of a chair
    # the left chair on the left (y > 0 in REP-103), the right one on the right
    assert chairs[0].center[1] > 0.3 and chairs[1].center[1] < -0.3
    assert tables[0].extent[1] > 1.5  # the desk spans the image


def test_one_desk_boxed_as_desk_and_table_is_one_table_after_nms_by_type(pipe: ObjectPipeline) -> None:
    # JPEG-compressed (as image_transport's compressed topic sends it), the model boxes the desk as both a
    # Desk and a Table above their thresholds: both are `table`, and NMS by type keeps the better box
    from PIL import Image

    buffer = io.BytesIO()
    Image.open(DATA / "tum_rgbd_desk_chairs/TUM_color.png").convert("RGB").save(buffer, "JPEG", quality=95)
    rgb = np.asarray(Image.open(buffer).convert("RGB"))
    depth = _vision.read_depth(str(DATA / "tum_rgbd_desk_chairs/TUM_depth.png"))
    found = pipe.detect_and_locate(rgb, depth, 5000.0, K)
    assert sorted((o.type, o.label) for o in found.objects) == [
        ("chair", "Chair"), ("chair", "Chair"), ("table", "Desk")]
    config = load(ROOT / "etc" / "vision.toml", VisionConfig)
    per_class = ObjectPipeline(
        msgspec.structs.replace(config, detector=msgspec.structs.replace(config.detector, nms_by_type=False)),
        up=(0.0, 0.0, 1.0))
    labels = sorted(o.label for o in per_class.detect_and_locate(rgb, depth, 5000.0, K).objects)
    assert labels == ["Chair", "Chair", "Desk", "Table"]  # what the model's classes alone give
    core = detector_config(config.detector, config.types)
    core.nms_groups = core.nms_groups[:-1]
    with pytest.raises(ValueError, match="nms_groups for 24 classes"):
        _vision.SsdDetector(core)


def test_living_room_chair(pipe: ObjectPipeline) -> None:
    rgb, depth = frame("redwood_livingroom_chair/color_00000.jpg", "redwood_livingroom_chair/depth_00000.png")
    found = pipe.detect_and_locate(rgb, depth, 1000.0, K)
    chairs = [o for o in found.objects if o.type == "chair"]
    assert len(chairs) == 1
    (c,) = chairs
    assert c.score == pytest.approx(0.69, abs=0.015)
    assert abs(c.center[0] - box_median(depth, 1000.0, c.box)) < 0.35
    assert 0.4 <= max(c.extent) <= 1.2


def test_five_people_at_the_clouds_positions(pipe: ObjectPipeline) -> None:
    rgb, depth = frame("pcl_five_people/five_people_rgb.png", "pcl_five_people/five_people_depth_mm.png")
    found = pipe.detect_and_locate(rgb, depth, 1000.0, K)
    people = sorted((o for o in found.objects if o.type == "person"), key=lambda o: -o.center[1])
    assert len(people) == 5, found
    for p in people:
        # the cloud's points of the person: the nearest third of the valid points in the box's middle columns
        # (the floor and the wall behind are farther), their median position
        x0, y0, x1, y1 = (round(v) for v in p.box)
        w = x1 - x0
        patch = depth[y0:y1, x0 + w // 4 : x1 - w // 4].astype(float) / 1000.0
        vv, uu = np.nonzero(patch > 0)
        z = patch[vv, uu]
        near = z <= np.quantile(z, 0.33)
        ref_x = float(np.median(z[near]))
        ref_y = float(np.median(-((uu[near] + x0 + w // 4) - K[2]) * z[near] / K[0]))
        assert abs(p.center[0] - ref_x) < 0.35, (p, ref_x)
        assert abs(p.center[1] - ref_y) < 0.3, (p, ref_y)
        assert 1.3 <= p.extent[2] <= 2.0, p  # standing people, seen whole
    # five different people, left to right
    assert all(a.center[1] - b.center[1] > 0.1 for a, b in itertools.pairwise(people))


def test_person_and_dog_photo_scores_match_the_reference(pipe: ObjectPipeline) -> None:
    rgb = _vision.read_image(str(DATA / "people_rgb" / "darknet_person.jpg"))
    dets = {d.label: d for d in pipe.detect(rgb)}
    assert dets["Person"].score == pytest.approx(0.63, abs=0.015)
    assert dets["Dog"].score == pytest.approx(0.66, abs=0.015)
    x0, y0, x1, y1 = dets["Person"].box
    assert x0 < 230 < x1 and y1 - y0 > 200  # the standing person in the middle of the photo


def test_no_depth_object_where_depth_is_missing(pipe: ObjectPipeline) -> None:
    rgb, depth = frame("tum_rgbd_desk_chairs/TUM_color.png", "tum_rgbd_desk_chairs/TUM_depth.png")
    dets = pipe.detect(rgb)
    found = pipe.detect_and_locate(rgb, np.zeros_like(depth), 5000.0, K)
    mapped = sum(d.label in pipe.config.types for d in dets)
    assert mapped >= 3 and found.objects == []
    assert dict(found.dropped) == {
        "no_depth_object": mapped,
        **({"unmapped_class": len(dets) - mapped} if len(dets) > mapped else {}),
    }


def test_a_types_key_the_model_does_not_know_is_an_error_without_upstream_detections() -> None:
    cfg = load(ROOT / "etc" / "vision.toml", VisionConfig)
    frames_only = msgspec.structs.replace(cfg.camera, detections=False)
    typo = msgspec.structs.replace(cfg, camera=frames_only, types={**cfg.types, "Persn": "person"})
    with pytest.raises(ValueError, match=r"\[types\] \['Persn'\]: not among the model's labels"):
        ObjectPipeline(typo)
    # with upstream detections too, their labels may be others: accepted
    ObjectPipeline(msgspec.structs.replace(cfg, types={**cfg.types, "Persn": "person"}), up=(0.0, 0.0, 1.0))
