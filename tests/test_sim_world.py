"""The simulator's world, ray casters and sensor models (no transport)."""

from __future__ import annotations

import math
import re

import msgspec
import numpy as np
import pytest

from mmr import messages as m
from mmr.sim import ScenarioError, Simulator, World, load_scenario, sim_config
from mmr.sim.config import CameraConfig, LaserConfig
from mmr.sim.raycast import cast_2d, cast_2d_naive, cast_3d
from mmr.sim.scenario import parse_scenario
from mmr.sim.sensors import DepthCamera, Detector, Laser
from mmr.sim.world import Geometry

SMALL = """
name = "t"
duration = 5.0
[[furniture]]
name = "crate"
kind = "box"
pose = [2.0, 0.0, 0.0]
size = [0.5, 1.0, 2.0]
"""


def _random_geometry(rng: np.random.Generator) -> Geometry:
    n, k = 12, 6
    cyl = np.column_stack([rng.uniform(-5, 5, n), rng.uniform(-5, 5, n), rng.uniform(0.02, 0.4, n),
                           np.zeros(n), rng.uniform(0.1, 2.0, n)])
    box = np.column_stack([rng.uniform(-5, 5, k), rng.uniform(-5, 5, k), rng.uniform(-3, 3, k),
                           rng.uniform(0.05, 1, k), rng.uniform(0.05, 1, k), np.zeros(k),
                           rng.uniform(0.1, 2, k)])
    return Geometry(cyl=cyl, cyl_owner=np.arange(n, dtype=np.int32), box=box,
                    box_owner=np.arange(n, n + k, dtype=np.int32))


@pytest.mark.parametrize("seed", range(5))
def test_vectorised_laser_equals_the_per_beam_loop(seed: int) -> None:
    rng = np.random.default_rng(seed)
    geom = _random_geometry(rng)
    angles = np.linspace(-math.pi, math.pi, 500, endpoint=False)
    fast, _ = cast_2d(geom, (0.1, -0.2, 0.3), angles, 8.0)
    slow = cast_2d_naive(geom, (0.1, -0.2, 0.3), angles, 8.0)
    assert np.array_equal(np.isfinite(fast), np.isfinite(slow))
    ok = np.isfinite(fast)
    assert ok.sum() > 50
    np.testing.assert_allclose(fast[ok], slow[ok], atol=1e-9)


def test_depth_of_a_box_face_is_its_distance() -> None:
    world = World(parse_scenario(SMALL))
    snap = world.at(0.0)
    cam = DepthCamera(sim_config().camera)
    depth, owner = cam.render(snap)
    h, w = depth.shape
    # camera at x = 0.1 on the robot at the origin; the crate's near face at x = 1.75
    assert depth[h // 2, w // 2] == pytest.approx(1.75 - 0.1, abs=1e-9)
    assert owner[h // 2, w // 2] == 0
    # the level fast path equals the general caster
    origin, rot = cam.pose(snap)
    d2, o2 = cast_3d(snap.geometry, origin, cam._dirs @ rot.T)
    np.testing.assert_allclose(depth.ravel(), d2, atol=1e-9)
    assert np.array_equal(owner.ravel(), o2)


def test_the_laser_sees_both_legs_of_the_person_where_they_are() -> None:
    sim = Simulator(sim_config(scenario="away"))
    laser = next(s for s in sim.sensors if isinstance(s, Laser))
    idx = next(i for i, o in enumerate(sim.world.objects) if o.type == "person")
    for t in (5.0, 29.5, 45.0):
        snap = sim.world.at(t)
        ranges, owner = laser.ranges(snap)
        hits = np.nonzero(owner == idx)[0]
        assert len(hits) >= 6, t
        pts = np.column_stack([ranges[hits] * np.cos(laser.local_angles[hits]),
                               ranges[hits] * np.sin(laser.local_angles[hits])])
        legs = np.array(snap.people[idx].legs)
        # every hit point lies on the surface of one of the legs (radius 0.06)
        d = np.linalg.norm(pts[:, None, :] - legs[None, :, :], axis=2).min(axis=1)
        np.testing.assert_allclose(d, 0.06, atol=1e-6)


def test_walking_legs_swing_and_standing_legs_do_not() -> None:
    world = World(load_scenario("away"))
    idx = next(i for i, o in enumerate(world.objects) if o.type == "person")
    seps = [np.subtract(*world.at(t).people[idx].legs)[0] for t in np.arange(28.2, 31.0, 0.1)]
    assert max(seps) - min(seps) > 0.3  # fore-aft offset changes sign while walking
    still = [np.subtract(*world.at(t).people[idx].legs)[0] for t in np.arange(40, 42, 0.1)]
    jitter = world.scenario.people[0].leg_jitter
    assert 0 < max(np.abs(still)) < 2 * jitter + 1e-9  # only the legs' own wandering
    steady = World(msgspec.structs.replace(
        world.scenario, people=[msgspec.structs.replace(p, leg_jitter=0.0) for p in world.scenario.people]))
    still = [np.subtract(*steady.at(t).people[idx].legs)[0] for t in np.arange(40, 42, 0.1)]
    assert max(np.abs(still)) < 1e-9
    assert world.at(10.0).poses[idx][0] == pytest.approx(1.2, abs=0.05)
    assert world.at(50.0).poses[idx][0] == pytest.approx(3.2, abs=0.05)


def test_same_seed_same_stream_and_rates_of_the_paper() -> None:
    a = [(t, k, m.encode(msg)) for t, k, msg in Simulator(sim_config(scenario="away")).events(8.0)]
    b = [(t, k, m.encode(msg)) for t, k, msg in Simulator(sim_config(scenario="away")).events(8.0)]
    assert a == b
    per_key: dict[str, int] = {}
    for _, k, _ in a:
        per_key[k] = per_key.get(k, 0) + 1
    assert per_key["sensors/laser/front"] == pytest.approx(20 * 8, abs=2)
    assert per_key["sensors/rfid/reader"] >= 2 * 8  # the person is near: the tag is read
    assert per_key["odom"] == pytest.approx(160, abs=2)


def test_detector_boxes_cover_the_objects_they_name() -> None:
    sim = Simulator(sim_config(scenario="away"))
    det = next(s for s in sim.sensors if isinstance(s, Detector))
    chair = next(i for i, o in enumerate(sim.world.objects) if o.track and o.type == "chair")
    hits = 0
    for t in np.arange(0.0, 10.0, 0.5):
        snap = sim.world.at(float(t))
        msg = det.measure(snap)
        depth = msg.depth.to_numpy()
        assert depth.shape == (120, 160) and depth.dtype == np.uint16
        pix = det.camera.project(snap, snap.poses[chair][:3])
        for d in msg.detections:
            x0, y0, x1, y1 = d.box
            if d.label == "Chair" and x0 - 5 <= pix[0] <= x1 + 5 and y0 - 5 <= pix[1] <= y1 + 5:
                hits += 1
    assert hits >= 15  # p_detect 0.92 over 20 frames


def test_no_rfid_and_no_face_when_the_person_is_far() -> None:
    cfg = sim_config(scenario="away")
    cfg = msgspec.structs.replace(cfg, laser=LaserConfig(enabled=False), camera=CameraConfig(enabled=False))
    sim = Simulator(cfg)
    late = [(t, k) for t, k, _ in sim.events(60.0) if t > 35 and ("rfid" in k or "faceid" in k)]
    assert late == []


def test_scenario_typo_names_the_key() -> None:
    with pytest.raises(ScenarioError, match="kindd"):
        parse_scenario(SMALL.replace('kind = "box"', 'kind = "box"\nkindd = 1'))
    with pytest.raises(ScenarioError, match="increase"):
        parse_scenario('name = "x"\n[[people]]\nname = "p"\nid = "P"\n'
                       'waypoints = [{t = 1, x = 0, y = 0}, {t = 1, x = 1, y = 0}]')
    with pytest.raises(ScenarioError, match="known"):
        load_scenario("no_such_scenario")


@pytest.mark.parametrize(("old", "new", "needle"), [
    # each of these loaded, then failed mid-run (or ran forever) with a traceback naming no key
    ("duration = 5.0", "duration = nan", ":3: key 'duration': nan"),
    ("duration = 5.0", "duration = inf", "key 'duration'"),
    ("size = [0.5, 1.0, 2.0]", "size = [nan, 1.0, 2.0]", "key 'furniture.0.size.0'"),
    ("size = [0.5, 1.0, 2.0]", "size = [0.5, -1.0, 2.0]", "key 'furniture.0.size.1'"),
    ("pose = [2.0, 0.0, 0.0]", "pose = [-50.0, 0.0, 0.0]", "not inside the room"),
    ("size = [0.5, 1.0, 2.0]", 'size = [0.5, 1.0, 2.0]\n[[people]]\nname = "p"\nid = "P"\nbody_radius = -1\n'
     "waypoints = [{t = 0, x = 1, y = 0}]", "key 'people.0.body_radius'"),
    ("size = [0.5, 1.0, 2.0]", '[robot]\nwaypoints = [{t = 0, x = 0, y = 0, yaw = nan}]\n[[furniture]]\n'
     'name = "c2"\nkind = "box"\npose = [3.0, 0.0, 0.0]\nsize = [0.5, 1.0, 2.0]',
     "key 'robot.waypoints.0.yaw'"),
])
def test_nonsense_in_a_scenario_is_named_at_load(old: str, new: str, needle: str) -> None:
    assert old in SMALL
    with pytest.raises(ScenarioError, match=re.escape(needle)):
        parse_scenario(SMALL.replace(old, new, 1), "s.toml")
