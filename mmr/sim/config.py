"""The simulator's configuration (etc/sim.toml): which scenario, which sensors, their mounts, rates and
noise models. Each field documents its unit and default; the defaults are calibrated to the paper's
Table 1 (LIDAR ~20 Hz, objDetect ~3 Hz person / ~7 Hz chair, RFID ~2 Hz near the robot only, face rare).
"""

from __future__ import annotations

from typing import Annotated

import msgspec

from mmr.config import ComponentConfig, ComponentSection, Finite, Fraction, NonNegative, Positive


class _C(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    pass


class LaserConfig(_C):
    """A planar LIDAR at leg height (768 beams over 270 degrees, like the leg_tracker data)."""

    enabled: bool = True
    name: str = "front"  # key: <robot>/sensors/laser/<name>
    frame_id: str = "laser"
    rate: Positive = 20.0  # scans per second
    mount: tuple[Finite, Finite, Finite, Finite] = (0.0, 0.0, 0.3, 0.0)  # x, y, z, yaw on the robot (m, rad)
    beams: Annotated[int, msgspec.Meta(ge=2)] = 768
    fov: Positive = 4.71238898  # radians, centred on the laser's x axis
    range_min: NonNegative = 0.05  # metres
    range_max: Positive = 25.0  # metres
    # metres, std of each reading (a UTM-30LX class scanner: +-30 mm); 2-3 cm made the leg detector see
    # false persons on walls at grazing angles
    range_noise: NonNegative = 0.015
    dropout: Fraction = 0.002  # probability that a beam returns nothing (NaN)


class CameraConfig(_C):
    """An RGB-D camera (depth by ray casting) with an upstream 2D detector (the paper's NCS2)."""

    enabled: bool = True
    name: str = "front"  # key: <robot>/sensors/rgbd/<name>/detections
    frame_id: str = "camera"
    rate: Positive = 7.5  # frames per second
    mount: tuple[Finite, Finite, Finite, Finite, Finite] = (0.1, 0.0, 1.0, 0.0, 0.0)  # x, y, z, yaw, pitch
    width: Annotated[int, msgspec.Meta(ge=1)] = 160  # pixels
    height: Annotated[int, msgspec.Meta(ge=1)] = 120  # pixels
    fx: Positive = 138.6  # pixels (about 60 degrees horizontal field of view at 160 px)
    fy: Positive = 138.6
    cx: Finite = 79.5
    cy: Finite = 59.5
    depth_max: Positive = 8.0  # metres; farther is invalid (0)
    depth_noise: NonNegative = 0.01  # metres of standard deviation at 1 m; grows with range squared
    depth_scale: Positive = 1000.0  # depth units per metre (uint16 millimetres)


class DetectorConfig(_C):
    """The 2D detector noise model: misses, false positives, box jitter and class confusion."""

    labels: dict[str, str] = msgspec.field(
        default_factory=lambda: {"person": "Person", "chair": "Chair", "table": "Table"})  # type -> label
    p_detect: dict[str, Fraction] = msgspec.field(
        default_factory=lambda: {"person": 0.45, "chair": 0.92, "table": 0.6})  # per frame, if visible
    min_pixels: Annotated[int, msgspec.Meta(ge=0)] = 60  # visible pixels an object needs to be detectable
    score_mean: dict[str, Fraction] = msgspec.field(
        default_factory=lambda: {"person": 0.99, "chair": 0.94, "table": 0.7})
    # person and chair: the paper's objDetect confidences; table: the OIDv4 SSD's desk score (~0.65)
    score_std: NonNegative = 0.02
    jitter: NonNegative = 0.04  # standard deviation of each box edge, as a fraction of the box's size
    p_confuse: Fraction = 0.01  # probability that a detection carries the wrong label
    confuse_with: dict[str, str] = msgspec.field(
        default_factory=lambda: {"person": "Chair", "chair": "Table", "table": "Chair"})
    false_positives: NonNegative = 0.01  # spurious detections per frame (a random box and label)
    false_score: Fraction = 0.55  # their score


class RfidConfig(_C):
    """An RFID reader with two antennas; RSSI synthesised by the rfid_locator's forward model (with its
    default parameters, those of etc/rfid_locator.toml)."""

    enabled: bool = True
    name: str = "reader"  # key: <robot>/sensors/rfid/<name>
    frame_id: str = "base_link"
    rate: Positive = 4.0  # read cycles per second
    max_range: NonNegative = 2.0  # metres: beyond this (or below the model's sensitivity) a tag is not read


class FaceConfig(_C):
    """A face-ID device (RealSense ID): a face box with an identity and a score, when near and facing."""

    enabled: bool = True
    name: str = "front"  # key: <robot>/sensors/faceid/<name>
    rate: Positive = 0.15  # recognitions per second while a face is visible
    max_range: NonNegative = 1.6  # metres
    max_angle: NonNegative = 0.6  # radians: how far the face may be turned away from the robot
    score_mean: Fraction = 0.893
    score_std: NonNegative = 0.02
    # The device's own camera, looking up at faces; its depth image comes registered with the result.
    camera: CameraConfig = msgspec.field(default_factory=lambda: CameraConfig(
        name="face", frame_id="face_camera", rate=0.15, mount=(0.1, 0.0, 1.1, 0.0, -0.35)))


class RateConfig(_C):
    enabled: bool = True
    rate: Positive = 20.0  # messages per second


class SimSection(_C):
    """`[sim]`: what to simulate and how fast."""

    scenario: str = "away"  # a name in etc/scenarios/ or a path to a scenario file
    duration: NonNegative = 0.0  # seconds of simulation; 0 = the scenario's own
    speed: NonNegative = 1.0  # simulation seconds per wall second (0 = as fast as possible)
    start_delay: NonNegative = 0.0  # wall seconds to wait before the first message (subscribers connecting)
    world_frame: str = "world"  # the fixed frame of odometry and ground truth
    wait_for: list[str] = []  # components (their [component] names) to see running before starting
    wait_timeout: NonNegative = 120.0  # wall seconds to wait for them; then start anyway, with a warning


class SimConfig(ComponentConfig):
    """etc/sim.toml: the simulated robot (`[component]`, `[transport]`, `[sim]` and one table per sensor)."""

    component: ComponentSection = msgspec.field(default_factory=lambda: ComponentSection(name="sim"))
    sim: SimSection = msgspec.field(default_factory=SimSection)
    laser: LaserConfig = msgspec.field(default_factory=LaserConfig)
    camera: CameraConfig = msgspec.field(default_factory=CameraConfig)
    detector: DetectorConfig = msgspec.field(default_factory=DetectorConfig)
    rfid: RfidConfig = msgspec.field(default_factory=RfidConfig)
    face: FaceConfig = msgspec.field(default_factory=FaceConfig)
    odometry: RateConfig = msgspec.field(default_factory=RateConfig)
    ground_truth: RateConfig = msgspec.field(default_factory=RateConfig)


def sim_config(**sim: object) -> SimConfig:
    """A default configuration with `[sim]` fields replaced (tests, offline generation)."""
    return SimConfig(sim=SimSection(**sim))  # type: ignore[arg-type]


ENV_OVERRIDES = {
    "MMR_SIM_SCENARIO": "scenario",
    "MMR_SIM_DURATION": "duration",
    "MMR_SIM_SPEED": "speed",
    "MMR_SIM_WAIT_FOR": "wait_for",
}
"""Environment variables that replace `[sim]` keys (how `mmr experiment` picks the scenario of a run
without rewriting etc/sim.toml): values as on the command line, `wait_for` comma-separated."""


def apply_env(cfg: SimConfig, environ: dict[str, str]) -> SimConfig:
    """`cfg` with the `[sim]` keys named by MMR_SIM_* variables replaced; a bad value is a ValueError."""
    changes: dict[str, object] = {}
    for var, key in ENV_OVERRIDES.items():
        if var not in environ:
            continue
        raw = environ[var]
        try:
            if key in ("duration", "speed"):
                changes[key] = float(raw)
            elif key == "wait_for":
                changes[key] = [n.strip() for n in raw.split(",") if n.strip()]
            else:
                changes[key] = raw
        except ValueError:
            raise ValueError(f"{var}={raw!r}: not a valid value for [sim] {key}") from None
    if not changes:
        return cfg
    try:  # checked as the file's [sim] is: a nan or negative duration or speed is refused
        sim = msgspec.convert({**msgspec.structs.asdict(cfg.sim), **changes}, type(cfg.sim))
    except msgspec.ValidationError as err:
        raise ValueError(f"MMR_SIM_*: not a valid [sim] table: {err}") from None
    return msgspec.structs.replace(cfg, sim=sim)
