"""The forward model of the two-antenna RFID reader: what RSSI each antenna reports for a tag.

Per antenna a, for a tag at distance d and angle phi off the antenna's boresight (both in the robot's
horizontal plane):

    mu_a = p0_dbm + G(phi) - 10 * exponent * log10(max(d, min_range_m) / d0_m)        [dBm]
    G(phi) = max(back_lobe_db, 10 * m * log10((1 + cos phi) / 2))                     [dB]

G is a cardioid raised to the power m, chosen so that the gain is -3 dB at +-beam_width/2 (the plain
cardioid, m = 1, would have a 131-degree beam); behind the antenna it is floored at `back_lobe_db`
(the front-to-back ratio). One inventory attempt of one antenna reports the tag with probability
`read_probability` if the noisy RSSI `mu_a + N(0, noise_db)` reaches `sensitivity_dbm`, and nothing
otherwise: so a tag far away or behind the antennas is not read, and reads near the threshold are
censored (only the strong ones arrive). On top of the per-attempt noise, each antenna's channel has an
offset `N(0, shadowing_db)` that changes slowly (multipath and the wearer's body as the tag moves): the
caller draws it with `shadowing_offsets` when the tag has moved (say every window) and passes it in.
The locator's likelihood is this model.

The simulator imports `expected_rssi` and `simulate_reads`; `robot_from_world` converts a world
position to the robot frame with the robot's pose.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Annotated

import msgspec
import numpy as np

from mmr.config import Fraction
from mmr.frames import to_fixed_frame
from mmr.messages import RfidRead


class ModelError(ValueError):
    """Model parameters or inputs that make no sense (named in the message)."""


class AntennaConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """One antenna: its port on the reader and its pose in the robot frame (the reader's extrinsics)."""

    id: int  # the antenna port number as the reader reports it in RfidRead.antenna
    x: float = 0.0  # metres, in the robot frame (REP-103: x forward, y left)
    y: float = 0.0  # metres
    z: float = 0.0  # metres above the robot's base (informative; the model is planar)
    yaw: float = 0.0  # radians, the boresight's direction (+0.5236 = 30 degrees to the left)
    beam_width: float = math.pi / 2  # radians, horizontal half-power (-3 dB) beam width; 90 degrees


# Bounds of the physics, so that a typo of a few orders of magnitude is an error naming its key, not an
# overflow in the grid or the quadrature
Dbm = Annotated[float, msgspec.Meta(ge=-200.0, le=100.0)]  # a power level, dBm
Decibels = Annotated[float, msgspec.Meta(ge=0.0, le=60.0)]  # a spread of power levels
Reach = Annotated[float, msgspec.Meta(gt=0.0, le=100.0)]  # metres; UHF RFID reads within tens of metres


class PathLossConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """Log-distance path loss, noise and read probability (fit them with `mmr rfid calibrate`)."""

    p0_dbm: Dbm = -50.0  # dBm, RSSI of a tag on boresight at the reference distance d0_m
    d0_m: Reach = 1.0  # metres, the reference distance
    # path-loss exponent (2 in free space, 1.6-3.5 indoors, body-worn tags)
    exponent: Annotated[float, msgspec.Meta(gt=0.0, le=10.0)] = 2.2
    noise_db: Decibels = 2.0  # dB, standard deviation of one read's RSSI about the model (per attempt)
    shadowing_db: Decibels = 3.0  # dB, std of a per-antenna offset that holds over a window (multipath,
    #                            the wearer's body): averaging reads does not remove it
    sensitivity_dbm: Dbm = -66.0  # dBm, weakest RSSI the reader reports (tag/reader link budget)
    read_probability: Fraction = 0.9  # probability that an attempt above sensitivity is reported
    # dB, the pattern's floor behind the antenna (front-to-back ratio)
    back_lobe_db: Annotated[float, msgspec.Meta(ge=-200.0, le=0.0)] = -25.0
    min_range_m: Reach = 0.1  # metres, distances below this are clamped (near field)


class ReaderModel:
    """The forward model of one reader: its antennas and its path-loss parameters, validated."""

    def __init__(self, antennas: Sequence[AntennaConfig], path_loss: PathLossConfig) -> None:
        if not antennas:
            raise ModelError("reader model: no antennas configured")
        ids = [a.id for a in antennas]
        if len(set(ids)) != len(ids):
            raise ModelError(f"reader model: duplicate antenna ids in {ids}")
        for a in antennas:
            values = (a.x, a.y, a.z, a.yaw, a.beam_width)
            if not all(math.isfinite(v) for v in values):
                raise ModelError(f"antenna {a.id}: pose and beam width must be finite numbers")
            if not 0.0 < a.beam_width < 2 * math.pi:
                raise ModelError(f"antenna {a.id}: beam_width {a.beam_width} rad is not in (0, 2 pi)")
        pl = path_loss
        for name in ("p0_dbm", "d0_m", "exponent", "noise_db", "shadowing_db", "sensitivity_dbm",
                     "back_lobe_db", "min_range_m", "read_probability"):
            if not math.isfinite(getattr(pl, name)):
                raise ModelError(f"path loss: {name} = {getattr(pl, name)} is not finite")
        if pl.d0_m <= 0 or pl.min_range_m <= 0:
            raise ModelError(f"path loss: d0_m ({pl.d0_m}) and min_range_m ({pl.min_range_m}) must be > 0")
        if pl.noise_db <= 0 or pl.shadowing_db < 0:
            raise ModelError(f"path loss: noise_db ({pl.noise_db}) must be > 0 and shadowing_db "
                             f"({pl.shadowing_db}) >= 0")
        if pl.exponent <= 0:
            raise ModelError(f"path loss: exponent ({pl.exponent}) must be > 0")
        if not 0.0 < pl.read_probability <= 1.0:
            raise ModelError(f"path loss: read_probability ({pl.read_probability}) must be in (0, 1]")
        if pl.back_lobe_db >= 0:
            raise ModelError(f"path loss: back_lobe_db ({pl.back_lobe_db}) must be < 0 dB")
        self.antennas = list(antennas)
        self.path_loss = pl
        self._by_id = {a.id: a for a in antennas}

    def antenna(self, antenna_id: int) -> AntennaConfig:
        try:
            return self._by_id[antenna_id]
        except KeyError:
            raise ModelError(f"unknown antenna {antenna_id} (configured: {sorted(self._by_id)})") from None

    @property
    def antenna_ids(self) -> list[int]:
        return [a.id for a in self.antennas]


def pattern_exponent(beam_width: float) -> float:
    """The power m of the cardioid ((1 + cos phi) / 2)^m whose half-power beam width is `beam_width`."""
    return math.log(0.5) / math.log((1.0 + math.cos(beam_width / 2.0)) / 2.0)


def pattern_gain_db(phi: np.ndarray | float, beam_width: float, back_lobe_db: float) -> np.ndarray:
    """Antenna gain relative to boresight, dB, at angle(s) `phi` (radians) off boresight."""
    m = pattern_exponent(beam_width)
    c = (1.0 + np.cos(np.asarray(phi, dtype=float))) / 2.0
    with np.errstate(divide="ignore"):
        g = 10.0 * m * np.log10(c)
    return np.maximum(g, back_lobe_db)


def expected_rssi(tag_xy: np.ndarray | Sequence[float], antenna: AntennaConfig | int,
                  model: ReaderModel) -> np.ndarray:
    """Mean RSSI (dBm) that `antenna` reports for a tag at `tag_xy` (robot frame, metres, shape (..., 2))."""
    a = model.antenna(antenna) if isinstance(antenna, int) else antenna
    pl = model.path_loss
    xy = np.asarray(tag_xy, dtype=float)
    if xy.shape[-1] != 2:
        raise ModelError(f"tag_xy must have shape (..., 2), got {xy.shape}")
    dx, dy = xy[..., 0] - a.x, xy[..., 1] - a.y
    d = np.maximum(np.hypot(dx, dy), pl.min_range_m)
    phi = np.arctan2(dy, dx) - a.yaw
    gain = pattern_gain_db(phi, a.beam_width, pl.back_lobe_db)
    return pl.p0_dbm + gain - 10.0 * pl.exponent * np.log10(d / pl.d0_m)


def shadowing_offsets(model: ReaderModel, rng: np.random.Generator) -> dict[int, float]:
    """A draw of each antenna's slowly varying channel offset (dB), N(0, shadowing_db)."""
    return {a.id: float(rng.normal(0.0, model.path_loss.shadowing_db)) for a in model.antennas}


def simulate_reads(tag_xy: np.ndarray | Sequence[float], model: ReaderModel, rng: np.random.Generator,
                   t: float, *, epc: str, offsets_db: Mapping[int, float] | None = None) -> list[RfidRead]:
    """One inventory attempt of every antenna for one tag at `tag_xy` (robot frame) at time `t`.

    Args:
        tag_xy: the tag's position in the robot frame, metres.
        model: the reader (antennas, path loss).
        rng: the random generator (seed it for a reproducible stream).
        t: the perception time stamped on the reads, seconds.
        epc: the tag's EPC.
        offsets_db: per-antenna channel offsets from `shadowing_offsets` (none: no shadowing).

    Returns the reads the reader would report (none, one or one per antenna). Call it at the reader's
    inventory rate (the locator's `inventory_rate_hz`) to synthesise a stream.
    """
    xy = np.asarray(tag_xy, dtype=float)
    if xy.shape != (2,) or not np.all(np.isfinite(xy)):
        raise ModelError(f"tag_xy must be two finite numbers, got {tag_xy!r}")
    pl = model.path_loss
    reads = []
    for a in model.antennas:
        offset = offsets_db.get(a.id, 0.0) if offsets_db is not None else 0.0
        rssi = float(expected_rssi(xy, a, model)) + offset + float(rng.normal(0.0, pl.noise_db))
        if rssi >= pl.sensitivity_dbm and rng.random() < pl.read_probability:
            reads.append(RfidRead(epc=epc, antenna=a.id, rssi_dbm=rssi, t=float(t)))
    return reads


def robot_from_world(xy_world: np.ndarray | Sequence[float],
                     robot_pose: tuple[float, float, float]) -> np.ndarray:
    """A world position (..., 2) in the frame of a robot at (x, y, yaw) in the world."""
    x, y, yaw = robot_pose
    p = np.asarray(xy_world, dtype=float) - np.array([x, y])
    c, s = math.cos(yaw), math.sin(yaw)
    return np.stack([c * p[..., 0] + s * p[..., 1], -s * p[..., 0] + c * p[..., 1]], axis=-1)


def world_from_robot(xy_robot: np.ndarray | Sequence[float],
                     robot_pose: tuple[float, float, float]) -> np.ndarray:
    """A robot-frame position (..., 2) in the world, for a robot at (x, y, yaw)."""
    p = np.asarray(xy_robot, dtype=float)
    return np.stack(to_fixed_frame(robot_pose, p[..., 0], p[..., 1]), axis=-1)


def default_antennas() -> list[AntennaConfig]:
    """The paper's layout: two antennas at the robot's front, +-30 degrees off its x axis."""
    return [AntennaConfig(id=1, x=0.15, y=0.1, z=0.8, yaw=math.radians(30.0)),
            AntennaConfig(id=2, x=0.15, y=-0.1, z=0.8, yaw=math.radians(-30.0))]


def default_model() -> ReaderModel:
    """The model with the defaults of `etc/rfid_locator.toml` (the simulator's reader)."""
    return ReaderModel(default_antennas(), PathLossConfig())
