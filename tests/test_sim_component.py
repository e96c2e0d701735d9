"""The simulator as a component over Zenoh, `mmr record` and `mmr replay` as commands. Ports 17630-17639."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import msgspec
import pytest

from mmr import messages as m
from mmr.config import load
from mmr.experiment.recording import read_mcap
from mmr.sim.component import SimComponent
from mmr.sim.config import SimConfig, apply_env
from mmr.transport import Transport, TransportConfig

ROOT = Path(__file__).resolve().parents[1]


def _config(port: int, **sim: object) -> SimConfig:
    cfg = load(ROOT / "etc" / "sim.toml", SimConfig)
    return msgspec.structs.replace(cfg, transport=TransportConfig(port=port),
                                   sim=msgspec.structs.replace(cfg.sim, **sim))


def test_env_overrides_and_their_errors() -> None:
    cfg = apply_env(_config(17630), {"MMR_SIM_SCENARIO": "closer", "MMR_SIM_DURATION": "7.5",
                                     "MMR_SIM_WAIT_FOR": "mpi, lidar"})
    assert (cfg.sim.scenario, cfg.sim.duration, cfg.sim.wait_for) == ("closer", 7.5, ["mpi", "lidar"])
    with pytest.raises(ValueError, match="MMR_SIM_SPEED='fast'"):
        apply_env(cfg, {"MMR_SIM_SPEED": "fast"})
    # checked as the file is: these once reached the simulator unchecked
    for bad in ({"MMR_SIM_DURATION": "nan"}, {"MMR_SIM_SPEED": "-1"}):
        with pytest.raises(ValueError, match=r"not a valid \[sim\] table"):
            apply_env(cfg, bad)


def test_the_status_says_the_settings_the_environment_gave(monkeypatch: pytest.MonkeyPatch) -> None:
    # a recording's heartbeats are how a run is scored again later: they must say the run's scenario
    monkeypatch.setenv("MMR_SIM_SCENARIO", "closer")
    monkeypatch.setenv("MMR_SIM_DURATION", "1.5")
    with SimComponent(_config(17632, speed=0.0)) as sim:
        params = sim.status().parameters
        assert (params["sim.scenario"], params["sim.duration"]) == ("closer", "1.5")


def test_record_then_replay_the_simulated_robot(tmp_path: Path) -> None:
    out = tmp_path / "sim.mcap"
    sim = SimComponent(_config(17631, duration=2.0, speed=2.0, start_delay=1.5))
    sim.start()
    try:
        cmd = [sys.executable, "-m", "mmr", "record", str(out), "--duration", "3.5", "--port", "17631"]
        rec = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        assert rec.wait(30) == 0, rec.stdout.read()
        assert sim.status().counters.get("sim_finished") == 1
    finally:
        sim.stop()
        sim.join(10)
    records = list(read_mcap(out))
    keys = Counter(r.key for r in records)
    assert keys["robot/sensors/laser/front"] == pytest.approx(40, abs=1)  # 2 s at 20 Hz
    assert keys["robot/odom"] == pytest.approx(40, abs=1)
    assert keys["robot/sim/ground_truth"] == pytest.approx(40, abs=1)
    assert keys["robot/sensors/rgbd/front/detections"] == pytest.approx(15, abs=1)
    stamps = [m.decode(r.payload, m.LaserScan).header.stamp for r in records if r.key.endswith("laser/front")]
    assert stamps == sorted(stamps) and stamps[0] < 0.05  # perception time: the simulation's clock

    got: list[str] = []
    lock = threading.Lock()

    def on_sample(s: object) -> None:
        with lock:
            got.append(str(s.key_expr))  # type: ignore[attr-defined]

    with Transport(TransportConfig(port=17632), role="hub") as tr:
        tr.subscriber("robot/**", on_sample)
        time.sleep(0.3)
        rep = subprocess.run([sys.executable, "-m", "mmr", "replay", str(out), "--streams", "raw",
                              "--speed", "0", "--port", "17632"], cwd=ROOT, capture_output=True, text=True,
                             timeout=60)
        assert rep.returncode == 0, rep.stdout + rep.stderr
        deadline = time.monotonic() + 5
        raw = [r for r in records if "/status/" not in r.key]
        while time.monotonic() < deadline and len(got) < len(raw):
            time.sleep(0.05)
    assert Counter(got) == Counter(r.key for r in raw)


def test_replay_of_a_missing_file_says_so(tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "mmr", "replay", str(tmp_path / "none.mcap"), "--port", "17633"]
    rep = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert rep.returncode == 2 and "cannot read" in rep.stderr and "none.mcap" in rep.stderr
