"""The RFID forward model: the cardioid's beam width, path loss, and which tags get read at all."""

from __future__ import annotations

import math

import numpy as np
import pytest

from components.rfid_locator.model import (
    AntennaConfig,
    ModelError,
    PathLossConfig,
    ReaderModel,
    default_model,
    expected_rssi,
    pattern_gain_db,
    robot_from_world,
    simulate_reads,
    world_from_robot,
)


def test_cardioid_has_the_configured_half_power_beam_width_and_a_back_lobe_floor() -> None:
    bw = math.radians(90)
    g = pattern_gain_db(np.radians([0.0, 45.0, -45.0, 60.0, 180.0]), bw, -25.0)
    assert g[0] == pytest.approx(0.0)
    assert g[1] == pytest.approx(10 * math.log10(0.5), abs=1e-9) and g[2] == pytest.approx(g[1])
    assert g[3] < g[1]
    assert g[4] == -25.0
    # a wider beam falls off more slowly
    assert pattern_gain_db(math.radians(45), math.radians(120), -25.0) > g[1]


def test_path_loss_falls_10n_db_per_decade_on_boresight() -> None:
    model = ReaderModel([AntennaConfig(id=1)], PathLossConfig(p0_dbm=-45.0, exponent=2.5))
    near, far = expected_rssi([[1.0, 0.0], [10.0, 0.0]], 1, model)
    assert near == pytest.approx(-45.0)
    assert near - far == pytest.approx(25.0)


def test_the_two_antennas_see_a_tag_on_their_side_louder() -> None:
    model = default_model()
    left = np.array([1.0, 0.6])
    assert expected_rssi(left, 1, model) > expected_rssi(left, 2, model) + 3.0
    ahead = np.array([1.5, 0.0])
    assert expected_rssi(ahead, 1, model) == pytest.approx(expected_rssi(ahead, 2, model))


def test_reads_fall_off_with_range_and_behind_the_robot() -> None:
    model, rng = default_model(), np.random.default_rng(3)

    def reads_per_attempt(xy: list[float]) -> float:
        return sum(len(simulate_reads(xy, model, rng, 0.0, epc="AB")) for _ in range(400)) / 400

    near, far = reads_per_attempt([1.0, 0.0]), reads_per_attempt([8.0, 0.0])
    behind = reads_per_attempt([-1.0, 0.0])
    assert near > 1.5  # both antennas, nearly every attempt (read_probability 0.9)
    assert far < 0.2
    assert behind < 0.05
    read = simulate_reads([1.0, 0.0], model, rng, 12.5, epc="AB")[0]
    assert read.epc == "AB" and read.t == 12.5 and read.antenna in (1, 2) and math.isfinite(read.rssi_dbm)


def test_shadowing_offsets_shift_the_reads() -> None:
    model = default_model()
    base = [r.rssi_dbm for r in simulate_reads([1.0, 0.0], model, np.random.default_rng(1), 0.0, epc="A")]
    shifted = [r.rssi_dbm for r in simulate_reads([1.0, 0.0], model, np.random.default_rng(1), 0.0, epc="A",
                                                  offsets_db={1: 5.0, 2: 5.0})]
    assert len(base) == len(shifted) and np.allclose(np.array(shifted) - base, 5.0)


def test_frames_round_trip() -> None:
    pose = (2.0, -1.0, 2.5)
    xy = np.array([[0.3, 4.0], [-1.0, 0.5]])
    assert np.allclose(world_from_robot(robot_from_world(xy, pose), pose), xy)
    assert np.allclose(world_from_robot([1.0, 0.0], (0.0, 0.0, math.pi / 2)), [0.0, 1.0])


@pytest.mark.parametrize(("antennas", "path_loss", "match"), [
    ([], PathLossConfig(), "no antennas"),
    ([AntennaConfig(id=1), AntennaConfig(id=1)], PathLossConfig(), "duplicate"),
    ([AntennaConfig(id=1, yaw=math.nan)], PathLossConfig(), "finite"),
    ([AntennaConfig(id=1)], PathLossConfig(noise_db=0.0), "noise_db"),
    ([AntennaConfig(id=1)], PathLossConfig(read_probability=1.5), "read_probability"),
    ([AntennaConfig(id=1)], PathLossConfig(exponent=math.inf), "exponent"),
])
def test_bad_parameters_are_named(antennas, path_loss, match) -> None:
    with pytest.raises(ModelError, match=match):
        ReaderModel(antennas, path_loss)


def test_unknown_antenna_and_bad_tag_positions_are_named() -> None:
    model = default_model()
    with pytest.raises(ModelError, match="unknown antenna 7"):
        expected_rssi([1.0, 0.0], 7, model)
    with pytest.raises(ModelError, match="finite"):
        simulate_reads([math.nan, 0.0], model, np.random.default_rng(0), 0.0, epc="A")
