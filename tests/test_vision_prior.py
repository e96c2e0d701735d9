"""Per-type depth priors: a depth camera sees an object's near surface only, and `[box.types.<type>] depth`
completes the 3D box behind it (box3d.hpp step 8): config mapping, validation, the pipeline's camera- and
world-frame results on synthetic depth."""

from __future__ import annotations

import math
from pathlib import Path

import msgspec
import pytest

from components.vision import _vision
from components.vision.pipeline import ObjectPipeline, box_params
from components.vision.settings import BoxOverride, BoxSection, VisionConfig
from components.vision.synthetic import pixel_box, render
from mmr.config import ComponentSection, ConfigError, load

ROOT = Path(__file__).resolve().parents[1]
K = (525.0, 525.0, 319.5, 239.5)
# a 0.3 m deep, 0.4 m wide, 0.9 m tall body facing the camera, its front at 2.0 m
BODY = ((2.0, -0.2, -0.5), (2.3, 0.2, 0.4))
TRUE_CENTRE = tuple(0.5 * (a + b) for a, b in zip(*BODY, strict=True))


def pipeline(types: dict[str, BoxOverride]) -> ObjectPipeline:
    cfg = VisionConfig(component=ComponentSection(name="vision"))
    cfg = msgspec.structs.replace(cfg, box=msgspec.structs.replace(cfg.box, types=types))
    return ObjectPipeline(cfg, with_detector=False)


def locate(p: ObjectPipeline) -> _vision.Box3D:
    found = p.locate([("Person", 0.9, pixel_box(*BODY, margin=0.1))], render([BODY], wall=3.5), 1000.0, K)
    assert len(found.objects) == 1, found.dropped
    return found.objects[0].box3d


def test_depth_key_sets_the_prior_of_its_type_only() -> None:
    section = BoxSection(visible_quantile=0.1, types={"person": BoxOverride(depth=0.3)})
    assert box_params(section, "person").prior_depth == pytest.approx(0.3)
    assert box_params(section, "chair").prior_depth == 0.0
    assert box_params(section, None).prior_depth == 0.0
    assert box_params(section, "chair").visible_quantile == pytest.approx(0.1)
    assert box_params(section, "person").prior_depth_error < 0  # unset: the whole prior counts
    spread = BoxSection(types={"person": BoxOverride(depth=0.3, depth_error=0.2)})
    assert box_params(spread, "person").prior_depth_error == pytest.approx(0.2)


def test_shipped_priors_and_bad_values_are_named(tmp_path: Path) -> None:
    v = load(ROOT / "etc" / "vision.toml", VisionConfig)
    depths = {t: v.box.types[t].depth for t in ("person", "chair", "table")}
    assert depths == {"person": pytest.approx(0.3), "chair": pytest.approx(0.5), "table": pytest.approx(0.8)}
    bad = tmp_path / "vision.toml"
    text = (ROOT / "etc" / "vision.toml").read_text()
    bad.write_text(text.replace("\ndepth = 0.3", "\ndepth = -0.3"))
    with pytest.raises(ConfigError, match=r"vision\.toml:\d+: key '[^']*depth': expected `float` >= 0\.0"):
        load(bad, VisionConfig)
    bad.write_text(text.replace("visible_quantile = 0.02", "visible_quantile = 0.5"))
    with pytest.raises(ConfigError, match=r"box\.visible_quantile"):
        load(bad, VisionConfig)


def test_a_body_seen_from_the_front_is_completed_to_its_centre() -> None:
    plain = locate(pipeline({}))
    # without a prior: the visible face, half the body's depth in front of its centre
    assert plain.center[0] == pytest.approx(BODY[0][0], abs=0.01)
    assert plain.completed_depth == 0.0 and plain.visible_depth == -1.0
    box = locate(pipeline({"person": BoxOverride(depth=0.3)}))
    assert box.center == pytest.approx(TRUE_CENTRE, abs=0.02)
    assert box.extent[0] == pytest.approx(0.3, abs=0.02)
    assert box.completed_depth == pytest.approx(0.3, abs=0.02)
    # honest along the ray: the true centre lies within the reported error of the reported centre
    assert box.error[0] >= 0.15 > abs(box.center[0] - TRUE_CENTRE[0])
    # with the prior's spread (0.2-0.4 m deep bodies) the error along the ray is half that, plus noise
    spread = locate(pipeline({"person": BoxOverride(depth=0.3, depth_error=0.2)}))
    assert spread.center == pytest.approx(box.center, abs=1e-9)
    assert 0.1 < spread.error[0] < 0.15 and spread.error[0] > abs(spread.center[0] - TRUE_CENTRE[0])
    # another type's prior changes nothing for a person
    other = locate(pipeline({"chair": BoxOverride(depth=0.5)}))
    assert other.center == pytest.approx(plain.center, abs=1e-9)


def test_completed_box_in_the_world_frame() -> None:
    box = locate(pipeline({"person": BoxOverride(depth=0.3)}))
    # camera 0.1 m ahead of the base, 1 m up; robot at (1, 2) facing +y: the ray's x becomes world +y
    w = _vision.to_world(box, _vision.Pose6(0.1, 0.0, 1.0), 1.0, 2.0, math.pi / 2)
    assert w.center[1] == pytest.approx(2.0 + 0.1 + TRUE_CENTRE[0], abs=0.02)
    assert w.center[0] == pytest.approx(1.0 - TRUE_CENTRE[1], abs=0.02)
    assert w.error[1] == pytest.approx(box.error[0]) and w.error[0] == pytest.approx(box.error[1])
