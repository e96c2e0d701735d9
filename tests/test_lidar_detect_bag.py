"""`mmr lidar detect-bag` on a ROS 2 bag written here and on a real ROS1 bag; its errors."""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest

from mmr.messages import Array, Header, LaserScan
from tests.test_lidar_worker import person_scan, ros2_scan_cdr

ROOT = Path(__file__).resolve().parents[1]
MMR = ROOT / ".venv" / "bin" / "mmr"
BAGS = ROOT.parent / "shared" / "data" / "laser" / "leg_tracker" / "training_scans_res_0.33"


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(MMR), "lidar", "detect-bag", *args], capture_output=True, text=True, timeout=120
    )


def write_ros2_bag(path: Path, scans: list[tuple[float, np.ndarray, float]]) -> None:
    """(stamp, ranges, angle_increment) per scan, on /scan, 768 beams from -135 degrees."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    with Writer(path, version=8) as w:
        conn = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
        for t, ranges, inc in scans:
            scan = LaserScan(
                header=Header(stamp=t, frame_id="laser"),
                angle_min=-4.71238898 / 2,
                angle_increment=inc,
                range_min=0.05,
                range_max=25.0,
                ranges=Array.from_numpy(ranges.astype(np.float32)),
            )
            w.write(conn, int(t * 1e9), ros2_scan_cdr(scan))


def test_ros2_bag_gives_one_line_per_scan_with_legs_and_persons(tmp_path: Path) -> None:
    inc = 4.71238898 / 768
    scans = [(10.0 + 0.05 * i, person_scan(1.0 + 0.2 * i, 0.3).ranges.to_numpy(), inc) for i in range(5)]
    scans.append((10.3, np.full(768, np.nan), inc))  # nothing seen
    scans.append((10.35, scans[0][1], math.nan))  # unusable geometry: an empty line naming the error
    bag = tmp_path / "people"
    write_ros2_bag(bag, scans)
    out = tmp_path / "det.jsonl"
    p = run(str(bag), "--topic", "/scan", "--out", str(out))
    assert p.returncode == 0, p.stderr
    lines = [json.loads(x) for x in out.read_text().splitlines()]
    assert [ln["t"] for ln in lines] == pytest.approx([t for t, _, _ in scans])
    for i, ln in enumerate(lines[:5]):
        assert set(ln) == {"t", "legs", "persons"}
        # the person's two legs and one person between them; at the calibrated operating point (about
        # one false leg per unseen people-free scan) the piece of this bare circular wall seen between
        # the legs' shadows may come out as a leg too, never near the person
        def near(g: dict, x: float = 1.0 + 0.2 * i) -> bool:
            return math.hypot(g["x"] - x, g["y"] - 0.3) < 0.3

        assert sum(map(near, ln["legs"])) == 2 and sum(map(near, ln["persons"])) == 1, ln
        assert len(ln["legs"]) <= 3, ln
        person = next(q for q in ln["persons"] if near(q))
        assert person["x"] == pytest.approx(1.0 + 0.2 * i - 0.045, abs=0.04)
        assert person["y"] == pytest.approx(0.3, abs=0.03)
        assert all(0.5 < g["score"] <= 1.0 and set(g) == {"x", "y", "score"} for g in ln["legs"])
    assert lines[5]["legs"] == [] and lines[5]["persons"] == []
    assert lines[6]["legs"] == [] and "angle" in lines[6]["error"]


def test_missing_topic_bag_and_bad_model_are_clear_errors(tmp_path: Path) -> None:
    bag = tmp_path / "one"
    write_ros2_bag(bag, [(1.0, np.full(768, 3.0), 4.71238898 / 768)])
    p = run(str(bag), "--topic", "/front_scan")
    assert p.returncode == 1 and "no topic '/front_scan'" in p.stderr and "/scan" in p.stderr
    p = run(str(tmp_path / "nowhere.bag"))
    assert p.returncode == 1 and "not found" in p.stderr
    corrupt = tmp_path / "model.yml"
    corrupt.write_text("%YAML:1.0\nlidar_legs_model: [ { unclosed\n")
    p = run(str(bag), "--topic", "/scan", "--model", str(corrupt))
    assert p.returncode == 1 and "corrupt" in p.stderr and str(corrupt) in p.stderr


def test_a_failed_run_keeps_the_previous_output_and_bad_options_are_named(tmp_path: Path) -> None:
    bag = tmp_path / "one"
    write_ros2_bag(bag, [(1.0, np.full(768, 3.0), 4.71238898 / 768)])
    out = tmp_path / "legs.jsonl"
    assert run(str(bag), "--topic", "/scan", "--out", str(out)).returncode == 0
    before = out.read_text()
    p = run(str(bag), "--topic", "/front_scan", "--out", str(out))  # fails: the old output stays
    assert p.returncode == 1 and out.read_text() == before and not Path(f"{out}.partial").exists()
    for threshold in ("inf", "nan"):  # NaN once passed silently for the model's own threshold
        p = run(str(bag), "--topic", "/scan", "--threshold", threshold)
        assert p.returncode == 1 and "is not a finite number" in p.stderr and "Traceback" not in p.stderr
    p = run(str(bag), "--topic", "/scan", "--out", str(tmp_path / "no" / "such" / "dir.jsonl"))
    assert p.returncode == 1 and "cannot write" in p.stderr and "Traceback" not in p.stderr


@pytest.mark.skipif(not (BAGS / "positive_2_extracted.bag").is_file(), reason=f"no real bags at {BAGS}")
def test_a_bag_damaged_in_the_middle_is_an_error_naming_it(tmp_path: Path) -> None:
    data = bytearray((BAGS / "positive_2_extracted.bag").read_bytes())
    data[len(data) // 2:len(data) // 2 + 5000] = bytes(5000)  # a zeroed block inside a chunk
    bad = tmp_path / "damaged.bag"
    bad.write_bytes(bytes(data))
    p = run(str(bad), "--topic", "/training_scan", "--out", str(tmp_path / "legs.jsonl"))
    assert p.returncode == 1 and f"bag {bad}" in p.stderr and "damaged" in p.stderr
    assert "Traceback" not in p.stderr


def test_real_ros1_bag_finds_the_labelled_legs() -> None:
    bag = BAGS / "positive_6_extracted.bag"
    if not bag.exists():
        pytest.skip(f"real laser data not found at {bag}")
    from components.lidar_legs_cpp.dataset import labelled_scans

    p = run(str(bag), "--topic", "/training_scan")
    assert p.returncode == 0, p.stderr
    lines = [json.loads(x) for x in p.stdout.splitlines()]
    scans = labelled_scans(bag)
    assert len(lines) == len(scans)
    hit = total = 0
    for ln, ls in zip(lines, scans, strict=True):
        assert ln["t"] == pytest.approx(ls.scan.t)
        for x, y in ls.labels:
            total += 1
            hit += any(math.hypot(x - g["x"], y - g["y"]) <= 0.10 for g in ln["legs"])
    # a floor well under the training report's held-out figure, which this bag is part of
    assert hit / total >= 0.5, f"{hit} of {total} labelled legs found"
