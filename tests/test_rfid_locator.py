"""The grid locator on reads synthesised by the forward model from known tag positions."""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest

from components.rfid_locator.baseline import naive_estimate
from components.rfid_locator.locator import AntennaWindow, GridConfig, GridLocator, summarise
from components.rfid_locator.model import (
    ModelError,
    PathLossConfig,
    ReaderModel,
    default_antennas,
    default_model,
    expected_rssi,
    shadowing_offsets,
    simulate_reads,
    world_from_robot,
)

WINDOW_S = 0.5


def window_of(tag: np.ndarray, model: ReaderModel, rng: np.random.Generator,
              rate: float) -> dict[int, AntennaWindow]:
    offsets = shadowing_offsets(model, rng)
    reads = []
    for i in range(max(1, round(WINDOW_S * rate))):
        reads += simulate_reads(tag, model, rng, i / rate, epc="A", offsets_db=offsets)
    return summarise([(r.antenna, r.rssi_dbm) for r in reads])


def polar(r: float, b: float) -> np.ndarray:
    return np.array([r * math.cos(b), r * math.sin(b)])


@pytest.fixture(scope="module")
def default_locator() -> GridLocator:
    return GridLocator(default_model(), GridConfig())


def test_low_noise_reads_come_back_at_their_position_within_the_error() -> None:
    model = ReaderModel(default_antennas(), PathLossConfig(noise_db=0.5, shadowing_db=0.0))
    loc = GridLocator(model, GridConfig(model_error_db=0.2, inventory_rate_hz=40.0))
    rng = np.random.default_rng(7)
    both = 0
    for r in (0.6, 1.0, 1.5, 2.0):
        for b in np.radians([-50, -25, 0, 25, 50]):
            tag = polar(r, b)
            est = loc.locate(window_of(tag, model, rng, 40.0), loc.attempts(WINDOW_S))
            assert est is not None
            assert abs(est.x - tag[0]) <= est.x_err and abs(est.y - tag[1]) <= est.y_err, (r, b, est)
            assert abs(est.range_m - r) <= est.range_err
            assert abs(math.remainder(est.bearing - b, 2 * math.pi)) <= est.bearing_err
            if est.antennas_seen == 2:
                both += 1
                assert math.hypot(est.x - tag[0], est.y - tag[1]) < 0.1 * r + 0.1, (r, b, est)
    assert both >= 16  # all but the far, wide positions reach both antennas


def test_error_bars_cover_the_truth_in_90_percent_of_noisy_trials(default_locator: GridLocator) -> None:
    model, loc = default_locator.model, default_locator
    rng = np.random.default_rng(11)
    covered, trials = 0, 0
    for _ in range(250):
        tag = polar(rng.uniform(0.5, 2.5), rng.uniform(-1.3, 1.3))
        est = loc.locate(window_of(tag, model, rng, loc.grid.inventory_rate_hz), loc.attempts(WINDOW_S))
        if est is None:
            continue
        trials += 1
        covered += abs(est.x - tag[0]) <= est.x_err and abs(est.y - tag[1]) <= est.y_err
    assert trials > 200
    assert covered / trials >= 0.9, f"{covered}/{trials} windows' error boxes hold the true position"


def test_one_antenna_gives_a_wide_but_honest_error(default_locator: GridLocator) -> None:
    model, loc = default_locator.model, default_locator
    n = loc.attempts(WINDOW_S)
    tag = polar(1.0, math.radians(75))  # far into the left antenna's beam, behind the right one's
    mu1 = float(expected_rssi(tag, 1, model))
    one = loc.locate({1: AntennaWindow(count=n, mean_rssi_dbm=mu1)}, n)
    ahead = polar(1.0, 0.0)
    both = loc.locate({a: AntennaWindow(count=n, mean_rssi_dbm=float(expected_rssi(ahead, a, model)))
                       for a in (1, 2)}, n)
    assert one is not None and both is not None and one.antennas_seen == 1 and both.antennas_seen == 2
    assert one.x_err * one.y_err > 2.0 * both.x_err * both.y_err
    assert max(one.x_err, one.y_err) > 0.5
    assert abs(one.x - tag[0]) <= one.x_err and abs(one.y - tag[1]) <= one.y_err
    # and in noisy trials, one-antenna windows' boxes still hold the truth
    rng = np.random.default_rng(5)
    covered = trials = 0
    for _ in range(300):
        tag = polar(rng.uniform(0.5, 1.8), rng.choice([-1, 1]) * rng.uniform(1.0, 1.5))
        window = window_of(tag, model, rng, loc.grid.inventory_rate_hz)
        if len(window) != 1:
            continue
        est = loc.locate(window, n)
        trials += 1
        covered += abs(est.x - tag[0]) <= est.x_err and abs(est.y - tag[1]) <= est.y_err
    assert trials >= 50
    assert covered / trials >= 0.9, f"{covered}/{trials} one-antenna windows covered"


def test_paper_accuracy_near_the_robot_and_beats_the_naive_baseline(default_locator: GridLocator) -> None:
    """The paper's RFID: 0.44-0.65 m mean error with the person 1-2 m in front of the robot."""
    model, loc = default_locator.model, default_locator
    rng = np.random.default_rng(21)
    errs, naive = [], []
    for _ in range(200):
        tag = polar(rng.uniform(0.8, 2.0), rng.uniform(-0.6, 0.6))
        window = window_of(tag, model, rng, loc.grid.inventory_rate_hz)
        est = loc.locate(window, loc.attempts(WINDOW_S))
        if est is None:
            continue
        errs.append(math.hypot(est.x - tag[0], est.y - tag[1]))
        nx, ny = naive_estimate(window, model)
        naive.append(math.hypot(nx - tag[0], ny - tag[1]))
    assert len(errs) > 180
    assert np.mean(errs) <= 0.65
    assert np.mean(errs) < 0.85 * np.mean(naive), (np.mean(errs), np.mean(naive))


def test_errors_in_the_fixed_frame_follow_the_robot_pose(default_locator: GridLocator) -> None:
    model, loc = default_locator.model, default_locator
    n = loc.attempts(WINDOW_S)
    tag = polar(1.5, 0.3)
    window = {a: AntennaWindow(count=n, mean_rssi_dbm=float(expected_rssi(tag, a, model))) for a in (1, 2)}
    pose = (2.0, 1.0, math.pi / 2)
    est = loc.locate(window, n, pose)
    assert np.allclose([est.fx, est.fy], world_from_robot([est.x, est.y], pose))
    # a quarter turn swaps the axes' errors
    assert est.fx_err == pytest.approx(est.y_err, rel=0.05, abs=0.02)
    assert est.fy_err == pytest.approx(est.x_err, rel=0.05, abs=0.02)


def test_no_reads_no_estimate_and_unknown_antennas_are_named(default_locator: GridLocator) -> None:
    assert default_locator.locate({}, 2) is None
    with pytest.raises(ModelError, match="unknown antenna 9"):
        default_locator.locate({9: AntennaWindow(count=1, mean_rssi_dbm=-50.0)}, 2)


@pytest.mark.parametrize(("change", "match"), [
    ({"range_min_m": 3.0, "range_max_m": 2.0}, "range_min_m"),
    ({"bearing_step": 0.0}, "bearing_step"),
    ({"coverage": 1.0}, "coverage"),
    ({"point": "median"}, "point"),
    ({"inventory_rate_hz": 0.0}, "inventory_rate_hz"),
])
def test_bad_grid_settings_are_named(change: dict, match: str) -> None:
    with pytest.raises(ModelError, match=match):
        GridLocator(default_model(), msgspec.structs.replace(GridConfig(), **change))
