"""The detector, trained on real scans, on the simulator's people and furniture (does it generalise?)."""

from __future__ import annotations

from pathlib import Path

import msgspec
import numpy as np
import pytest

from components.lidar_legs_cpp.settings import LidarLegsConfig
from components.lidar_legs_cpp.worker import LidarWorker
from mmr import messages as m
from mmr.component import Rejected
from mmr.config import load

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("scenario", ["away", "closer"])
def test_simulated_people_are_found_and_furniture_is_not(scenario: str) -> None:
    sim_mod = pytest.importorskip("mmr.sim.simulator")
    from mmr.sim.config import SimConfig

    cfg = load(ROOT / "etc" / "sim.toml", SimConfig)
    cfg = msgspec.structs.replace(cfg, sim=msgspec.structs.replace(cfg.sim, scenario=scenario))
    worker = LidarWorker(load(ROOT / "etc" / "lidar_legs.toml", LidarLegsConfig))
    truth = None
    found = persons = false = scans = 0
    for _t, _key, msg in sim_mod.Simulator(cfg).events(10.0):
        if isinstance(msg, m.GroundTruth):
            truth = msg
        elif isinstance(msg, m.Odometry):
            worker.on_odometry(msg)
        elif isinstance(msg, m.LaserScan) and truth is not None:
            try:
                out = worker.on_scan(msg)
            except Rejected:
                continue
            scans += 1
            det = [o.pose[:2] for o in out.objects] if out else []
            people = [o.pose[:2] for o in truth.objects if o.type == "person"]
            for px, py in people:
                persons += 1
                found += any(np.hypot(px - a, py - b) < 0.5 for a, b in det)
            false += sum(all(np.hypot(px - a, py - b) >= 0.5 for px, py in people) for a, b in det)
    assert scans >= 150 and persons >= 150
    # the scenario's furniture (chairs, a table, boxes) is the classic false positive of leg detectors
    # a floor: about 0.9-0.97 per scan with the simulator's leg jitter; trained without the synthetic
    # legs the detector finds about 0.2 (docs/lidar.md)
    assert found / persons >= 0.8, f"{found} of {persons} simulated persons found"
    assert false / scans <= 0.2, f"{false} false persons in {scans} scans"
