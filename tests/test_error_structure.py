"""The error structure of a scored run (mmr/experiment/error_structure.py) on streams with known errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mmr import messages as m
from mmr.experiment.error_structure import error_structure, smoothed
from mmr.experiment.evaluate import Evaluation, RunData, evaluate

DURATION = 20.0


def _truth(t: float) -> tuple[float, float]:
    return 1.0 + 0.05 * t, 0.0


def _gt(t: float) -> m.GroundTruth:
    x, y = _truth(t)
    person = m.GroundTruthObject(name="ale", id="Ale", type="person", pose=(x, y, 0.9, 0, 0, 0))
    return m.GroundTruth(header=m.Header(stamp=t, frame_id="world"), robot=(0, 0, 0), objects=[person])


def _obj(x: float, y: float, t: float, source: str) -> m.ObjectMsg:
    return m.ObjectMsg(id="unknown", c_id=0.0, type="person", c_type=0.5, pose=(x, y, 0, 0, 0, 0),
                       pose_err=(0.1, 0.1, -1, -1, -1, -1), t=t, source=source)


def _scored(errors: dict[str, tuple[float, object]]) -> Evaluation:
    """A run where each generator outputs at its rate (Hz) with the error its function of t gives; the
    fused stream is the truth itself (only the sensors matter here)."""
    run = RunData()
    for k in range(int(DURATION * 20) + 1):
        run.add("robot/sim/ground_truth", _gt(k / 20))
    it = 0
    for gen, (rate, err) in errors.items():
        for k in range(int(DURATION * rate)):
            t = (k + 0.5) / rate
            x, y = _truth(t)
            ex, ey = err(t)  # type: ignore[operator]
            run.add(f"robot/objects/{gen}", m.DetectedObjects(header=m.Header(stamp=t, frame_id="world"),
                                                              objects=[_obj(x + ex, y + ey, t, gen)]))
    for k in range(int(DURATION * 10)):
        t = (k + 0.5) / 10
        it += 1
        o = _obj(*_truth(t), t, "lidar")
        fused = m.FusedObjectMsg(**{f: getattr(o, f) for f in o.__struct_fields__}, uid=1, sources=["lidar"])
        header = m.Header(stamp=t, frame_id="world")
        run.add("robot/mpi/events", m.FusedEvents(header=header, iteration=it,
                                                  events=[m.FusedEvent(kind="updated", uid=1, object=fused)]))
        run.add("robot/mpi/objects", m.FusedSet(header=header, iteration=it, objects=[fused]))
    return evaluate(run, {"person": "ale"}, {"lidar": "LIDAR", "vision": "objDetect"}, duration=DURATION)


def _white(seed: int, sigma: float):
    rng = np.random.default_rng(seed)
    table: dict[float, tuple[float, float]] = {}

    def err(t: float) -> tuple[float, float]:
        if t not in table:
            table[t] = (float(rng.normal(0, sigma)), float(rng.normal(0, sigma)))
        return table[t]
    return err


def test_a_bias_survives_averaging_and_white_noise_does_not() -> None:
    s = error_structure(_scored({"lidar": (20.0, lambda t: (0.1, 0.0)), "vision": (20.0, _white(1, 0.05))}))
    lidar, vision = s["sources"]["LIDAR"], s["sources"]["objDetect"]
    assert lidar["bias"] == pytest.approx([0.1, 0.0], abs=1e-6)
    assert lidar["err_mean_after_averaging"]["2"] == pytest.approx(0.1, abs=1e-6)
    assert vision["err_mean"] == pytest.approx(0.05 * math.sqrt(math.pi / 2), rel=0.15)  # Rayleigh mean
    assert vision["err_mean_after_averaging"]["2"] < 0.3 * vision["err_mean"]  # 40 outputs averaged
    assert vision["std"] == pytest.approx([0.05, 0.05], rel=0.15)


def test_independent_errors_pair_to_a_lower_bound_and_shared_ones_do_not() -> None:
    independent = error_structure(_scored({"lidar": (20.0, _white(2, 0.05)),
                                           "vision": (20.0, _white(3, 0.05))}))
    b = independent["pairs"]["LIDAR+objDetect"]
    assert b["weight"] == pytest.approx(0.5, abs=0.15)
    assert b["err_mean"] < 0.8 * independent["sources"]["LIDAR"]["err_mean"]  # about 1/sqrt(2)
    assert abs(b["corr_x"]) < 0.2 and abs(b["corr_y"]) < 0.2

    def wander(t: float) -> tuple[float, float]:
        return 0.06 * math.sin(0.7 * t), 0.06 * math.cos(0.4 * t)

    shared = error_structure(_scored({"lidar": (20.0, wander), "vision": (5.0, wander)}))
    b = shared["pairs"]["objDetect+LIDAR"]
    assert b["corr_x"] > 0.99 and b["corr_y"] > 0.99
    assert b["err_mean"] == pytest.approx(shared["sources"]["objDetect"]["err_mean"], rel=0.02)


def test_smoothing_averages_over_the_centred_window() -> None:
    e = np.array([[0.0, 1.0, 0.0], [1.0, 3.0, 0.0], [2.0, 5.0, 0.0], [10.0, 7.0, 0.0]])
    assert smoothed(e, 2.0)[:, 0].tolist() == [2.0, 3.0, 4.0, 7.0]


def test_an_unknown_row_is_named() -> None:
    ev = _scored({"lidar": (20.0, lambda t: (0.0, 0.0))})
    with pytest.raises(ValueError, match=r"no row 'chair' in this run \(rows: person\)"):
        error_structure(ev, "chair")
