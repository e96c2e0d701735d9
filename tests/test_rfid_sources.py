"""Recorded reads as a source: grouping into read cycles, `mmr rfid locate` offline, `mmr rfid publish`
as the driver a real reader's adapter follows (over Zenoh, into a running locator)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from support import PortPool

from components.rfid_locator.model import default_model, shadowing_offsets, simulate_reads
from components.rfid_locator.sources import CsvReadSource, SourceError, pump
from mmr import messages
from mmr.messages import DetectedObjects
from mmr.transport import Transport, TransportConfig

ROOT = Path(__file__).resolve().parents[1]
EPC = "E2801160600002084E6A4C11"


def recording(path: Path, seconds: float = 5.0, seed: int = 4) -> Path:
    """Reads of a tag 1.2 m ahead at 4 read cycles/s, and two bad rows (an unknown EPC and antenna)."""
    model, rng = default_model(), np.random.default_rng(seed)
    rows = []
    offsets: dict[int, float] = {}
    for i in range(int(seconds * 4)):
        t = i * 0.25
        if i % 4 == 0:
            offsets = shadowing_offsets(model, rng)
        for r in simulate_reads([1.2, 0.2], model, rng, t, epc=EPC, offsets_db=offsets):
            rows.append((f"{t:.2f}", r.epc, r.antenna, f"{r.rssi_dbm:.2f}"))
    rows += [(f"{seconds:.2f}", "E20000000000000000000099", 1, "-60.0"), (f"{seconds:.2f}", EPC, 5, "-60.0")]
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "epc", "antenna", "rssi_dbm"])
        w.writerows(rows)
    return path


def test_rows_of_one_time_form_one_read_cycle(tmp_path: Path) -> None:
    path = tmp_path / "r.csv"
    path.write_text("t,epc,antenna,rssi_dbm\n0.0,AA,1,-50\n0.0,AA,2,-51\n0.25,AA,1,-52\n0.5,BB,2,nan\n")
    cycles = list(CsvReadSource(path).reads())
    assert [len(c.reads) for c in cycles] == [2, 1, 1]
    assert [c.header.stamp for c in cycles] == [0.0, 0.25, 0.5]
    assert [c.header.seq for c in cycles] == [1, 2, 3]
    seen: list[float] = []
    assert pump(CsvReadSource(path), lambda m: seen.append(m.header.stamp)) == 3 and seen == [0.0, 0.25, 0.5]



def test_a_gap_or_a_time_typo_is_not_waited_out(tmp_path: Path) -> None:
    import time

    # t = 1e300 once overflowed time.sleep, 1e6 slept eleven days: waits above MAX_PAUSE_S are skipped, said
    path = tmp_path / "r.csv"
    path.write_text("t,epc,antenna,rssi_dbm\n0.0,AA,1,-50\n0.1,AA,1,-50\n1e300,AA,1,-50\n1e6,AA,1,-50\n")
    start, gaps = time.monotonic(), []
    assert pump(CsvReadSource(path), lambda m: None, speed=1.0, on_gap=lambda t, s: gaps.append(t)) == 4
    assert time.monotonic() - start < 2.0 and gaps == [1e300, 1e6]  # 1e6 after 1e300: back, re-anchored


def test_a_clock_that_goes_back_restarts_the_pacing(tmp_path: Path) -> None:
    import time

    # a second recording appended: without re-anchoring, everything after the jump went out unpaced
    path = tmp_path / "r.csv"
    path.write_text("t,epc,antenna,rssi_dbm\n1000.0,AA,1,-50\n0.0,AA,1,-50\n0.3,AA,1,-50\n0.6,AA,1,-50\n")
    start, gaps = time.monotonic(), []
    assert pump(CsvReadSource(path), lambda m: None, speed=1.0, on_gap=lambda t, s: gaps.append((t, s))) == 4
    assert time.monotonic() - start >= 0.55 and [t for t, _ in gaps] == [0.0] and gaps[0][1] < -60


@pytest.mark.parametrize(("text", "match"), [
    ("t,epc,rssi_dbm\n0,AA,-50\n", "missing column"),
    ("t,epc,antenna,rssi_dbm\n0,AA,one,-50\n", r"r\.csv:2"),
])
def test_bad_recordings_are_named(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "r.csv"
    path.write_text(text)
    with pytest.raises(SourceError, match=match):
        CsvReadSource(path)


def test_locate_offline(tmp_path: Path) -> None:
    path = recording(tmp_path / "reads.csv")
    out = subprocess.run([sys.executable, "-m", "mmr", "rfid", "locate", str(path), "--json", "-"], cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    est = report["estimates"]
    assert 8 <= len(est) <= 10 and all(e["id"] == "Ale" for e in est)  # 2 windows per second for 5 s
    assert np.mean([np.hypot(e["x"] - 1.2, e["y"] - 0.2) for e in est]) < 0.8
    assert report["rejected"] == {"unknown_epc": 1, "unknown_antenna": 1}
    assert report["unknown_epcs"] == {"E20000000000000000000099": 1}


_PORTS = PortPool(17350, 17399)  # this file's share of the RFID tests' range


def free_port() -> int:
    return _PORTS.take()


def test_publish_drives_a_running_locator(tmp_path: Path, spawn) -> None:
    from test_rfid_component import wait_for

    port = free_port()
    config = tmp_path / "rfid_locator.toml"
    text = (ROOT / "etc" / "rfid_locator.toml").read_text()
    text = text.replace('robot = "robot"', f'robot = "r6p"\n\n[transport]\nport = {port}')
    config.write_text(text.replace("require_odometry = true", "require_odometry = false"))
    got: list[DetectedObjects] = []
    lock = threading.Lock()

    def on_objects(sample) -> None:
        with lock:
            got.append(messages.decode(sample.payload.to_bytes(), DetectedObjects))

    proc = spawn("components.rfid_locator", config)
    with Transport(TransportConfig(port=port), role="spoke") as tr:
        tr.subscriber("r6p/objects/rfid", on_objects)
        time.sleep(0.5)
        cmd = ["rfid", "publish", str(recording(tmp_path / "r.csv")), "--config", str(config), "--speed", "0"]
        out = subprocess.run([sys.executable, "-m", "mmr", *cmd], cwd=ROOT, capture_output=True, text=True,
                             timeout=60)
        assert out.returncode == 0, out.stderr
        assert "published 21 read cycles on r6p/sensors/rfid/reader" in out.stdout
        wait_for(lambda: len(got) >= 8, 10, "the locator's objects")  # the last window closes on idle
    assert all(o.id == "Ale" for m in got for o in m.objects)
    proc.stop()
