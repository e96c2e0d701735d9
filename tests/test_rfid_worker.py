"""The locator's worker without Zenoh: windows, identity, frames, and malformed reads rejected and counted."""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from components.rfid_locator.model import robot_from_world, shadowing_offsets, simulate_reads
from components.rfid_locator.settings import OutputConfig, RfidLocatorConfig
from components.rfid_locator.worker import RfidWorker, normalise_epc
from mmr.config import ComponentSection
from mmr.messages import DetectedObjects, Header, Odometry, RfidRead, RfidReads

EPC = "E2801160600002084E6A4C11"


def config(**output: object) -> RfidLocatorConfig:
    return RfidLocatorConfig(component=ComponentSection(name="rfid_locator"), people={EPC.lower(): "Ale"},
                             output=msgspec.structs.replace(OutputConfig(), **output))


def odom(t: float, pose: tuple[float, float, float], frame: str = "world") -> Odometry:
    return Odometry(header=Header(stamp=t, frame_id=frame), x=pose[0], y=pose[1], yaw=pose[2])


def reads(t: float, items: list[RfidRead]) -> RfidReads:
    return RfidReads(header=Header(stamp=t, frame_id="base_link"), reads=items)


def run_stream(worker: RfidWorker, tag_world: np.ndarray, pose: tuple[float, float, float], seconds: float,
               seed: int = 0) -> list[DetectedObjects]:
    """The simulator's pattern: odometry at 20 Hz, a read cycle at 4 Hz, shadowing redrawn each second."""
    rng = np.random.default_rng(seed)
    out: list[DetectedObjects] = []
    offsets = shadowing_offsets(worker.model, rng)
    for i in range(int(seconds * 20)):
        t = i / 20
        out += worker.on_odometry(odom(t, pose))
        if i % 20 == 0:
            offsets = shadowing_offsets(worker.model, rng)
        if i % 5 == 0:
            items = simulate_reads(robot_from_world(tag_world, pose), worker.model, rng, t, epc=EPC,
                                   offsets_db=offsets)
            if items:
                out += worker.on_reads(reads(t, items))
    return out


def test_a_tag_in_front_becomes_an_identified_person_in_the_world_frame() -> None:
    worker = RfidWorker(config())
    pose = (1.0, 2.0, math.pi / 2)  # the robot looks along the world's +y
    tag = np.array([1.1, 3.3])  # 1.3 m in front of it
    out = run_stream(worker, tag, pose, 10.0)
    objects = [o for m in out for o in m.objects]
    assert 14 <= len(objects) <= 21, len(objects)  # ~2 windows per second, as the paper's 1.4-2 fps
    assert all(m.header.frame_id == "world" for m in out)
    for o in objects:
        assert (o.id, o.c_id, o.type, o.c_type, o.source) == ("Ale", 1.0, "person", 1.0, "rfid")
        assert o.pose_err[2:] == (-1.0, -1.0, -1.0, -1.0) and o.pose[2:] == (0.0, 0.0, 0.0, 0.0)
    errs = [math.hypot(o.pose[0] - tag[0], o.pose[1] - tag[1]) for o in objects]
    covered = [abs(o.pose[0] - tag[0]) <= o.pose_err[0] and abs(o.pose[1] - tag[1]) <= o.pose_err[1]
               for o in objects]
    assert np.mean(errs) < 0.8 and np.mean(covered) >= 0.85  # a wrong frame would be metres off
    assert worker.counts["located"] == len(objects)
    assert set(worker.rejected) <= {"too_few_reads"}  # a window with a single read is not located


def test_tag_height_gives_z_and_its_error() -> None:
    worker = RfidWorker(config(tag_height_m=1.2, tag_height_err_m=0.25))
    objects = [o for m in run_stream(worker, np.array([1.2, 0.0]), (0.0, 0.0, 0.0), 3.0) for o in m.objects]
    assert objects and all(o.pose[2] == 1.2 and o.pose_err[2] == 0.25 for o in objects)


def test_malformed_reads_are_rejected_and_counted_while_good_ones_flow() -> None:
    worker = RfidWorker(config(require_odometry=False))
    good = [RfidRead(epc=EPC, antenna=a, rssi_dbm=-52.0, t=0.0) for a in (1, 2)]
    bad = [
        RfidRead(epc=EPC, antenna=1, rssi_dbm=math.nan, t=0.0),
        RfidRead(epc=EPC, antenna=2, rssi_dbm=math.inf, t=0.0),
        RfidRead(epc=EPC, antenna=7, rssi_dbm=-50.0, t=0.0),
        RfidRead(epc=EPC, antenna=1, rssi_dbm=12.0, t=0.0),
        RfidRead(epc="not an epc!", antenna=1, rssi_dbm=-50.0, t=0.0),
        RfidRead(epc="", antenna=1, rssi_dbm=-50.0, t=0.0),
        RfidRead(epc="E2000000000000000000BEEF", antenna=1, rssi_dbm=-50.0, t=0.0),
        RfidRead(epc=EPC, antenna=1, rssi_dbm=-50.0, t=math.nan),
        RfidRead(epc=EPC, antenna=1, rssi_dbm=-50.0, t=100.0),
    ]
    assert worker.on_reads(reads(0.0, good + bad)) == []
    later = [RfidRead(epc=EPC, antenna=a, rssi_dbm=-53.0, t=0.25) for a in (1, 2)]
    backwards = [RfidRead(epc=EPC, antenna=1, rssi_dbm=-53.0, t=0.1)]  # antenna 1 already read at 0.25
    assert worker.on_reads(reads(0.25, later + backwards)) == []
    assert worker.on_reads(reads(0.2, later)) == []  # a message stamped before the previous one
    out = worker.on_reads(reads(0.5, [RfidRead(epc=EPC, antenna=1, rssi_dbm=-52.5, t=0.5)]))
    assert dict(worker.rejected) == {
        "rssi_not_finite": 2, "unknown_antenna": 1, "rssi_out_of_range": 1, "bad_epc": 2, "unknown_epc": 1,
        "time_not_finite": 1, "time_skew": 1, "time_backwards": 2,
    }
    assert worker.unknown_epcs == {"E2000000000000000000BEEF": 1}
    assert "E2000000000000000000BEEF" in worker.parameters()["unknown_epcs"]
    [msg] = out
    [obj] = msg.objects  # the window [0, 0.5) of the four good reads
    assert obj.id == "Ale" and obj.t == 0.25 and all(math.isfinite(v) for v in obj.pose + obj.pose_err)
    assert worker.counts["reads_accepted"] == 5 and worker.counts["located"] == 1


def test_without_odometry_windows_are_dropped_and_counted() -> None:
    worker = RfidWorker(config())
    items = [RfidRead(epc=EPC, antenna=a, rssi_dbm=-52.0, t=0.0) for a in (1, 2)]
    worker.on_reads(reads(0.0, items))
    assert worker.on_reads(reads(1.0, [])) == [] and not worker.rejected  # it waits for odometry ...
    assert worker.flush() == []
    assert worker.rejected["no_odometry"] == 1  # ... which never came


def test_odometry_closes_windows_of_a_silent_reader_and_bad_odometry_is_counted() -> None:
    worker = RfidWorker(config())
    worker.on_odometry(odom(0.0, (0.0, 0.0, 0.0)))
    worker.on_reads(reads(0.0, [RfidRead(epc=EPC, antenna=a, rssi_dbm=-52.0, t=0.0) for a in (1, 2)]))
    assert worker.on_odometry(odom(1.4, (0.0, 0.0, 0.0))) == []  # before end + close_delay_s (1 s)
    [msg] = worker.on_odometry(odom(1.55, (0.0, 0.0, 0.0)))
    assert msg.objects[0].id == "Ale"
    # a read of the closed window that comes late is counted, not mixed into the next window
    assert worker.on_reads(reads(0.3, [RfidRead(epc=EPC, antenna=1, rssi_dbm=-52.0, t=0.3)])) == []
    worker.on_odometry(odom(1.6, (0.0, 0.0, 0.0), frame="odom"))
    worker.on_odometry(odom(1.5, (0.0, 0.0, 0.0)))
    worker.on_odometry(odom(1.7, (math.nan, 0.0, 0.0)))
    assert dict(worker.rejected) == {"late_read": 1, "odom_wrong_frame": 1, "odom_time_backwards": 1,
                                     "odom_not_finite": 1}


def test_one_far_future_stamp_does_not_lock_out_the_reads_or_the_odometry() -> None:
    # stamps 1e12 once made every later message "backwards", for good; now a jump back beyond
    # clock_reset_s (reads) or the odometry horizon restarts the clock, counted
    worker = RfidWorker(config())
    two = [RfidRead(epc=EPC, antenna=a, rssi_dbm=-52.0, t=0.0) for a in (1, 2)]
    worker.on_odometry(odom(1e12, (0.0, 0.0, 0.0)))
    worker.on_reads(reads(1e12, [msgspec.structs.replace(r, t=1e12) for r in two]))
    worker.on_odometry(odom(0.0, (0.0, 0.0, 0.0)))
    worker.on_reads(reads(0.0, two))
    worker.on_reads(reads(-0.5, two))  # near: still out of order
    [msg] = worker.on_odometry(odom(1.6, (0.0, 0.0, 0.0)))
    assert msg.objects[0].id == "Ale" and msg.objects[0].t == pytest.approx(0.0)
    assert worker.counts["clock_resets"] == 1 and worker.counts["odom_clock_resets"] == 1
    assert dict(worker.rejected) == {"time_backwards": 1}


def test_a_window_with_too_few_reads_is_counted_not_located() -> None:
    worker = RfidWorker(config(require_odometry=False))
    worker.on_reads(reads(0.0, [RfidRead(epc=EPC, antenna=1, rssi_dbm=-60.0, t=0.0)]))
    assert worker.flush() == []
    assert worker.rejected["too_few_reads"] == 1 and worker.counts["windows"] == 1


@pytest.mark.parametrize(("raw", "norm"), [("e280-1160 6000", "E28011606000"), ("AB:cd", "ABCD")])
def test_epcs_are_normalised(raw: str, norm: str) -> None:
    assert normalise_epc(raw) == norm


_floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
_epcs = st.sampled_from([EPC, EPC.lower(), "E2000000000000000000BEEF", "", "zz", "AB-CD"])
_reads = st.builds(RfidRead, epc=_epcs,
                   antenna=st.integers(-2, 4), rssi_dbm=st.one_of(_floats, st.floats(-90, -40)),
                   t=st.one_of(_floats, st.floats(0, 5)))
_stamps = st.one_of(_floats, st.floats(0, 5))
_messages = st.lists(st.tuples(_stamps, st.lists(_reads, max_size=6)), max_size=12)


@settings(max_examples=150, deadline=None)
@given(stream=_messages)
def test_any_stream_of_reads_never_crashes_and_every_output_is_valid(stream) -> None:
    worker = RfidWorker(config(require_odometry=False))
    out = []
    for stamp, items in stream:
        out += worker.on_reads(reads(stamp, items))
    out += worker.flush()
    # every read is either used or rejected under exactly one reason; whole messages are counted apart
    per_read = sum(v for k, v in worker.rejected.items() if k in _READ_REASONS)
    per_read -= worker.counts["messages_rejected"]
    assert worker.counts["reads_accepted"] + per_read == worker.counts["reads"]
    for msg in out:
        for o in msg.objects:
            assert o.id == "Ale" and 0.0 <= o.c_id <= 1.0 and 0.0 <= o.c_type <= 1.0
            assert all(math.isfinite(v) for v in (*o.pose, *o.pose_err, o.t))
            assert o.pose_err[0] > 0 and o.pose_err[1] > 0


_READ_REASONS = {"bad_epc", "unknown_antenna", "rssi_not_finite", "rssi_out_of_range", "time_not_finite",
                 "time_skew", "time_backwards", "late_read", "unknown_epc"}

