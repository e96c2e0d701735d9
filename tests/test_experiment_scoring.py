"""Scoring a run (attribution, the paper's table, id_kept, MOT) on hand-made streams, and MCAP round trips."""

from __future__ import annotations

from pathlib import Path

import pytest

from mmr import messages as m
from mmr.experiment.evaluate import RunData, evaluate
from mmr.experiment.recording import Record, RecordingError, read_mcap, select, stamp_of, write_mcap


def _gt(t: float) -> m.GroundTruth:
    person = m.GroundTruthObject(name="ale", id="Ale", type="person", pose=(1.0 + 0.1 * t, 0.0, 0.9, 0, 0, 0))
    chair = m.GroundTruthObject(name="c1", id="unknown", type="chair", pose=(2.0, 1.0, 0.45, 0, 0, 0))
    other = m.GroundTruthObject(name="c2", id="unknown", type="chair", pose=(4.0, -1.0, 0.45, 0, 0, 0))
    return m.GroundTruth(header=m.Header(stamp=t, frame_id="world"), robot=(0, 0, 0),
                         objects=[person, chair, other])


def _obj(x: float, y: float, t: float, type_: str = "person", id_: str = "unknown", c_id: float = 0.0,
         c_type: float = 0.5, source: str = "lidar") -> m.ObjectMsg:
    return m.ObjectMsg(id=id_, c_id=c_id, type=type_, c_type=c_type, pose=(x, y, 0, 0, 0, 0),
                       pose_err=(0.1, 0.1, -1, -1, -1, -1), t=t, source=source)


def _fused(o: m.ObjectMsg, uid: int) -> m.FusedObjectMsg:
    return m.FusedObjectMsg(**{f: getattr(o, f) for f in o.__struct_fields__}, uid=uid, sources=[o.source])


def _run() -> RunData:
    run = RunData()
    for k in range(101):  # ground truth at 10 Hz over 10 s
        run.add("robot/sim/ground_truth", _gt(k * 0.1))
    it = 0
    for k in range(100):
        t = k * 0.1 + 0.05
        px = 1.0 + 0.1 * t
        lidar = _obj(px + 0.1, 0.0, t)  # 0.1 m off
        far = _obj(4.0, 2.9, t)  # a false person, far from everybody: attributed to nothing
        run.add("robot/objects/lidar", m.DetectedObjects(header=m.Header(stamp=t, frame_id="world"),
                                                         objects=[lidar, far]))
        ident = k >= 10
        fused = _obj(px, 0.05, t, id_="Ale" if ident and k != 50 else "unknown", c_id=1.0 if ident and k != 50
                     else 0.0, c_type=0.9)
        chair = _obj(2.2, 1.0, t, type_="chair", c_type=0.9, source="vision")
        other = _obj(4.1, -1.0, t, type_="chair", c_type=0.9, source="vision")  # the non-evaluated chair
        it += 1
        header = m.Header(stamp=t, frame_id="world")
        event = m.FusedEvent(kind="updated", uid=1, object=_fused(fused, 1))
        run.add("robot/mpi/events", m.FusedEvents(header=header, iteration=it, events=[event]))
        objects = [_fused(fused, 1), _fused(chair, 2), _fused(other, 3)]
        run.add("robot/mpi/objects", m.FusedSet(header=header, iteration=it, objects=objects))
    return run


def test_the_table_attributes_by_type_within_the_gate() -> None:
    ev = evaluate(_run(), {"person": "ale", "chair": "c1"}, {"lidar": "LIDAR"}, duration=10.0,
                  column_order=["LIDAR", "RFID"])
    lidar = ev.tables["person"]["LIDAR"]
    assert lidar["type_count"] == 100  # the far false person is not the person's
    assert lidar["err_mean"] == pytest.approx(0.1, abs=1e-6)
    assert lidar["err_std"] == pytest.approx(0, abs=1e-6)
    assert lidar["fps"] == pytest.approx(10.0)
    assert lidar["id_count"] == 0 and lidar["id_conf_mean"] is None
    fused = ev.tables["person"]["Fused"]
    assert fused["err_mean"] == pytest.approx(0.05, abs=1e-6)
    assert fused["id_count"] == 89 and fused["id_conf_mean"] == pytest.approx(1.0)
    assert ev.tables["person"]["RFID"]["type_count"] == 0  # shown although it produced nothing
    assert ev.extra["missing_columns"] == ["RFID"]
    assert ev.inputs == 200


def test_id_kept_counts_from_the_first_identification() -> None:
    ev = evaluate(_run(), {"person": "ale"}, {}, duration=10.0)
    assert ev.id_kept == pytest.approx(89 / 90, abs=1e-4)  # one unidentified output among 90


def test_mot_ignores_other_real_objects_and_counts_false_ones() -> None:
    ev = evaluate(_run(), {"person": "ale", "chair": "c1"}, {}, duration=10.0)
    # the fused set always holds the person and both chairs; the second chair is another, real
    # object (left out), so every frame matches both evaluated objects: no false positive, no miss
    # but the first frame (nothing fused yet)
    assert ev.extra["mot_counts"]["num_false_positives"] == 0
    assert ev.extra["mot_counts"]["num_misses"] == 2
    assert ev.mot["num_switches"] == 0
    assert ev.mot["MOTA"] == pytest.approx(1 - 2 / ev.extra["mot_counts"]["num_objects"], abs=1e-4)
    assert ev.mot["MOTP"] == pytest.approx(0.125, abs=0.06)
    assert ev.extra["object_uids"] == {"chair": [2]}


def test_mcap_round_trip_keeps_order_keys_payloads_and_stamps(tmp_path: Path) -> None:
    msgs = [("robot/sim/ground_truth", _gt(0.5)), ("robot/objects/lidar", m.DetectedObjects(
        header=m.Header(stamp=0.25, frame_id="world"), objects=[_obj(1, 0, 0.25)])),
        ("robot/odom", m.Odometry(header=m.Header(stamp=0.3, frame_id="world"), x=0, y=0, yaw=0))]
    records = [Record(1_000 + i, k, m.encode(x)) for i, (k, x) in enumerate(msgs)]
    path = tmp_path / "r.mcap"
    assert write_mcap(path, records) == 3
    back = list(read_mcap(path))
    assert back == records
    assert [stamp_of(r.payload) for r in back] == [0.5, 0.25, 0.3]
    assert [r.key for r in select(back, "objects")] == ["robot/sim/ground_truth", "robot/objects/lidar",
                                                        "robot/odom"]
    assert [r.key for r in select(back, "raw")] == ["robot/sim/ground_truth", "robot/odom"]
    with pytest.raises(ValueError, match="expected one of"):
        select(back, "everything")
    assert stamp_of(b"\x00garbage") is None


def test_a_damaged_recording_is_an_error_naming_the_file_not_different_data(tmp_path: Path) -> None:
    records = [Record(1_000 + i, "robot/sim/ground_truth", m.encode(_gt(0.05 * i))) for i in range(200)]
    path = tmp_path / "r.mcap"
    write_mcap(path, records)
    data = bytearray(path.read_bytes())
    for i in range(len(data) // 3, len(data) // 3 + 5):  # a few bits flipped inside the chunk
        data[i] ^= 0x10
    flipped = tmp_path / "flipped.mcap"
    flipped.write_bytes(bytes(data))
    for bad in (flipped, tmp_path / "missing.mcap"):
        with pytest.raises(RecordingError, match=str(bad)):
            read_mcap(bad)
    (tmp_path / "empty.mcap").write_bytes(b"")
    with pytest.raises(RecordingError, match=r"damaged MCAP|not an MCAP"):
        read_mcap(tmp_path / "empty.mcap")
    # a file of another kind is said to be one, not "damaged (InvalidMagic)"
    (tmp_path / "robot.toml").write_text("[deployment]\nname = 'x'\n")
    with pytest.raises(RecordingError, match="not an MCAP file"):
        read_mcap(tmp_path / "robot.toml")
