"""The MPI component end to end: generator process -> MPI process -> subscriber (this process)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
from pathlib import Path

import msgspec
import pytest
from support import wait_for

from mmr import messages
from mmr.config import ConfigError, load
from mmr.messages import ComponentStatus, FusedEvents, FusedSet, Header, Odometry
from mmr.transport import Transport, TransportConfig

ROOT = Path(__file__).resolve().parent.parent

pytest.importorskip("mpi.integrator", reason="the fusion core (issue 9) is not in this tree")




def mpi_config(tmp_path: Path, port: int, clock: str = "odom") -> Path:
    text = (ROOT / "etc" / "mpi.toml").read_text()
    text = text.replace('robot = "robot"', 'robot = "m1"')
    text = text.replace("heartbeat_period = 1.0", "heartbeat_period = 0.2")
    text = text.replace("port = 7447", f"port = {port}").replace('clock = "odom"', f'clock = "{clock}"')
    path = tmp_path / "mpi.toml"
    path.write_text(text)
    return path


class Outputs:
    def __init__(self, tr: Transport) -> None:
        self.lock = threading.Lock()
        self.sets: list[FusedSet] = []
        self.events: list[FusedEvents] = []
        self.status: ComponentStatus | None = None
        tr.subscriber("m1/mpi/objects", lambda s: self._add(self.sets, FusedSet, s))
        tr.subscriber("m1/mpi/events", lambda s: self._add(self.events, FusedEvents, s))
        tr.subscriber("m1/status/mpi", self._on_status)

    def _add(self, out: list, kind: type, sample) -> None:
        with self.lock:
            out.append(messages.decode(sample.payload.to_bytes(), kind))

    def _on_status(self, sample) -> None:
        self.status = messages.decode(sample.payload.to_bytes(), ComponentStatus)

    def all_events(self) -> list:
        with self.lock:
            return [e for batch in self.events for e in batch.events]


def test_mpi_fuses_a_generator_stream_and_counts_bad_inputs(tmp_path: Path, runtime_port: int, spawn) -> None:
    with Transport(TransportConfig(port=runtime_port)) as tr:
        out = Outputs(tr)
        mpi = spawn("mpi", mpi_config(tmp_path, runtime_port))
        wait_for(lambda: out.status is not None and out.status.state == "running", 30, "the MPI to run")
        gen = subprocess.run(
            [sys.executable, "-m", "mmr.loadgen", "--port", str(runtime_port), "--robot", "m1",
             "--count", "400", "--rate", "2000", "--places", "5", "--bad-every", "50", "--source", "gen",
             "--wait-for", "mpi", "--linger", "20"],
            cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert gen.returncode == 0, gen.stderr
        report = json.loads(gen.stdout)
        assert report["bad"] == {"malformed": 2, "schema_version": 2, "invalid pose": 2, "invalid c_type": 2}
        objects_in = report["valid"] + 4  # the NaN-pose and 1.5-confidence messages decode: 4 objects

        wait_for(lambda: bool(out.sets) and out.sets[-1].header.seq == objects_in, 10, "the last fused set")
        last = out.sets[-1]
        assert len(last.objects) == 5 and {o.type for o in last.objects} == {"person"}
        assert sorted(round(o.pose[0]) for o in last.objects) == [0, 10, 20, 30, 40]
        assert all(o.sources == ["gen"] and o.pose_err[0] >= 0.05 for o in last.objects)  # min_pose_err
        seqs = [s.header.seq for s in out.sets]
        assert seqs == sorted(seqs)  # in order
        created = [e for e in out.all_events() if e.kind == "created"]
        assert sorted(e.uid for e in created) == sorted(o.uid for o in last.objects)

        wait_for(lambda: out.status.counters.get("objects") == objects_in, 5, "the heartbeat's counts")
        st = out.status
        assert st.rejected == {"malformed": 2, "schema_version": 2, "invalid pose": 2, "invalid c_type": 2}
        # every one of them under its sender, the undecodable ones too (a generator of another build)
        assert st.counters["rejected_from_gen"] == 8
        assert st.counters["received"] == 400 and st.counters["dropped"] == 0
        assert st.counters["fused_objects"] == 5 and st.counters["mpi_inputs"] == objects_in
        assert st.parameters["fusion.merge_duplicates"] == "True"

        # forgetting without input, on the odometry clock: 5 s after the last object all are obsolete
        pub = tr.publisher("m1/odom")
        wait_for(lambda: pub.matching_status.matching, 5, "the MPI's clock subscriber")
        stamp = max(o.t for o in last.objects) + 5.0
        odom = Odometry(header=Header(stamp=stamp, frame_id="world"), x=0.0, y=0.0, yaw=0.0)
        pub.put(messages.encode(odom))
        wait_for(lambda: not out.sets[-1].objects, 5, "an empty fused set after the tick")
        removed = [e for e in out.all_events() if e.kind == "removed"]
        assert sorted(e.uid for e in removed) == sorted(o.uid for o in last.objects)
        assert all(e.reason == "forgotten" and e.object is None for e in removed)
        assert mpi.stop() == 0, mpi.output()


def test_mpi_config_typo_in_fusion_table_names_key_and_line(tmp_path: Path, runtime_port: int) -> None:
    from mpi.component import MpiConfig

    path = mpi_config(tmp_path, runtime_port)
    text = path.read_text().replace("merge_duplicates = true", "merge_duplicate = true")
    path.write_text(text)
    line = next(i for i, ln in enumerate(text.splitlines(), 1) if ln.startswith("merge_duplicate "))
    with pytest.raises(ConfigError, match=rf"mpi.toml:{line}: key 'fusion.merge_duplicate': unknown key"):
        load(path, MpiConfig)


class _Capture:
    def __init__(self) -> None:
        self.messages: list = []

    def put(self, message: object) -> None:
        self.messages.append(message)


def test_a_burst_folds_repeated_updates_in_the_cores_order() -> None:
    from mmr.messages import DetectedObjects, ObjectMsg
    from mpi.component import Mpi, MpiConfig

    cfg = load(ROOT / "etc" / "mpi.toml", MpiConfig)
    assert not cfg.mpi.fold_updates  # the system's default: every event of the core goes out
    # the publishing policy under test, without the confirmation remedy (which holds single inputs back)
    cfg = msgspec.structs.replace(cfg, mpi=msgspec.structs.replace(cfg.mpi, fold_updates=True),
                                  fusion=msgspec.structs.replace(cfg.fusion, confirm_below=0.0))
    mpi = Mpi(cfg)  # not run: its handlers are fed directly, its publishers captured
    mpi.out_set, mpi.out_events = _Capture(), _Capture()

    from mpi import Integrator

    core = Integrator.from_settings(cfg.fusion)  # the oracle: the core fed the same inputs

    def feed(x: float, t: float) -> None:
        o = ObjectMsg(id="unknown", c_id=0.0, type="person", c_type=0.5, pose=(x, 0.0, 0.0, 0.0, 0.0, 0.0),
                      pose_err=(0.2, 0.2, -1.0, -1.0, -1.0, -1.0), t=t, source="s")
        mpi.on_objects(DetectedObjects(header=Header(stamp=t, frame_id="world"), objects=[o]), "k")
        core.process(o)

    feed(0.0, 1.0)   # P created
    feed(10.0, 1.1)  # Q created
    feed(0.05, 1.2)  # P updated: folded into P's "created", moved after Q
    mpi.on_idle()
    (batch,) = mpi.out_events.messages
    p_uid, q_uid = (o.uid for o in sorted(core.objects, key=lambda o: o.pose[0]))
    assert [(e.kind, e.uid) for e in batch.events] == [("created", q_uid), ("created", p_uid)]
    assert batch.events[1].object.pose == core.get(p_uid).pose and batch.events[1].object.t == 1.2
    assert mpi.out_set.messages[-1].header.seq == 3
    feed(0.0, 1.3)
    mpi.on_idle()
    assert [e.kind for e in mpi.out_events.messages[-1].events] == ["updated"]
    assert len(mpi.out_set.messages) == 2 and len(mpi.out_set.messages[-1].objects) == 2
    # every message says which start of the MPI it is from; another start draws another
    runs = {m.run for m in mpi.out_set.messages + mpi.out_events.messages}
    assert len(runs) == 1 and 0 not in runs and Mpi(cfg).run_id not in runs


def test_by_default_every_event_of_the_core_is_published_in_order() -> None:
    from mmr.messages import DetectedObjects, ObjectMsg
    from mpi import Integrator
    from mpi.component import Mpi, MpiConfig

    cfg = load(ROOT / "etc" / "mpi.toml", MpiConfig)
    cfg = msgspec.structs.replace(cfg, fusion=msgspec.structs.replace(cfg.fusion, confirm_below=0.0))
    mpi = Mpi(cfg)
    mpi.out_set, mpi.out_events = _Capture(), _Capture()
    core = Integrator.from_settings(cfg.fusion)
    expected = []
    for i, x in enumerate([0.0, 10.0, 0.05, 10.1, 0.0, 20.0]):
        o = ObjectMsg(id="unknown", c_id=0.0, type="person", c_type=0.5, pose=(x, 0.0, 0.0, 0.0, 0.0, 0.0),
                      pose_err=(0.2, 0.2, -1.0, -1.0, -1.0, -1.0), t=1.0 + 0.1 * i, source="s")
        mpi.on_objects(DetectedObjects(header=Header(stamp=o.t, frame_id="world"), objects=[o]), "k")
        core.process(o)
        expected += [(e.kind, e.uid, e.object.pose) for e in core.events]
    mpi.on_idle()  # one burst of six inputs
    (batch,) = mpi.out_events.messages
    assert [(e.kind, e.uid, e.object.pose) for e in batch.events] == expected
    assert [k for k, _, _ in expected] == ["created", "created", "updated", "updated", "updated", "created"]


def test_a_fault_of_the_core_on_one_object_loses_none_of_the_others() -> None:
    from mmr.messages import DetectedObjects, ObjectMsg
    from mpi.component import Mpi, MpiConfig

    cfg = load(ROOT / "etc" / "mpi.toml", MpiConfig)
    cfg = msgspec.structs.replace(cfg, fusion=msgspec.structs.replace(cfg.fusion, confirm_below=0.0))
    mpi = Mpi(cfg)
    mpi.out_set, mpi.out_events = _Capture(), _Capture()
    real = mpi.integrator.process

    def faulty(obj):  # a bug of the core, injected: the component must count it and go on
        if obj.source == "bad":
            raise ZeroDivisionError("injected")
        return real(obj)

    mpi.integrator.process = faulty
    objects = [ObjectMsg(id="unknown", c_id=0.0, type="person", c_type=0.5, pose=(x, 0.0, 0.0, 0.0, 0.0, 0.0),
                         pose_err=(0.2, 0.2, -1.0, -1.0, -1.0, -1.0), t=1.0, source=s)
               for x, s in [(0.0, "s"), (5.0, "bad"), (10.0, "s")]]
    mpi.on_objects(DetectedObjects(header=Header(stamp=1.0, frame_id="world"), objects=objects), "k")
    mpi.on_idle()
    assert sorted(o.pose[0] for o in mpi.out_set.messages[-1].objects) == [0.0, 10.0]
    assert mpi.status().rejected == {"error ZeroDivisionError": 1}
    assert [e.kind for m in mpi.out_events.messages for e in m.events] == ["created", "created"]  # no repeat
    # a fault after the core has changed the set (here: created the object) still publishes that change,
    # or a consumer of the events never hears of it
    def late_fault(obj):
        real(obj)
        raise ZeroDivisionError("injected after the work")

    mpi.integrator.process = late_fault
    mpi.on_objects(DetectedObjects(header=Header(stamp=1.1, frame_id="world"), objects=[
        msgspec.structs.replace(objects[0], pose=(20.0, 0.0, 0.0, 0.0, 0.0, 0.0), t=1.1)]), "k")
    mpi.on_idle()
    assert [e.kind for e in mpi.out_events.messages[-1].events] == ["created"]
    assert sorted(o.pose[0] for o in mpi.out_set.messages[-1].objects) == [0.0, 10.0, 20.0]


def test_rejections_are_logged_for_each_sender_and_a_bad_header_stamp_is_counted(
        caplog: pytest.LogCaptureFixture) -> None:
    from mmr.messages import DetectedObjects, ObjectMsg
    from mpi.component import Mpi, MpiConfig

    mpi = Mpi(load(ROOT / "etc" / "mpi.toml", MpiConfig))
    mpi.out_set, mpi.out_events = _Capture(), _Capture()

    def sent(source: str, c_type: float, stamp: float = 1.0) -> None:
        obj = ObjectMsg(id="unknown", c_id=0.0, type="person", c_type=c_type, t=1.0, source=source,
                        pose=(1.0, 0.0, 0.0, 0.0, 0.0, 0.0), pose_err=(0.2, 0.2, -1.0, -1.0, -1.0, -1.0))
        mpi.on_objects(DetectedObjects(header=Header(stamp=stamp, frame_id="world"), objects=[obj]),
                       f"r/objects/{source}")

    with caplog.at_level("WARNING"):
        for _ in range(5):
            sent("old", 1.5)
        sent("new", math.nan)  # a sensor added later: its first mistake is logged, whatever came before
    said = [r.getMessage() for r in caplog.records]
    assert sum("'old'" in s for s in said) == 3 and any("'new'" in s and "invalid c_type" in s for s in said)
    assert mpi.status().rejected == {"invalid c_type": 6}
    sent("ok", 0.5, stamp=math.nan)  # a set with a NaN header stamp: its object is fused, the stamp counted
    assert mpi.status().counters["bad_header_stamps"] == 1
    assert mpi.status().rejected == {"invalid c_type": 6}  # the object itself was taken


def test_a_stalled_clock_does_not_stop_fusion_and_a_future_stamp_leaves_the_header() -> None:
    import time

    from mmr.messages import DetectedObjects, ObjectMsg, Odometry
    from mpi.component import Mpi, MpiConfig

    cfg = load(ROOT / "etc" / "mpi.toml", MpiConfig)
    assert cfg.fusion.max_future == 5.0
    cfg = msgspec.structs.replace(cfg, fusion=msgspec.structs.replace(cfg.fusion, confirm_below=0.0))
    mpi = Mpi(cfg)
    mpi.out_set, mpi.out_events = _Capture(), _Capture()

    def feed(x: float, t: float) -> None:
        o = ObjectMsg(id="unknown", c_id=0.0, type="person", c_type=0.5, pose=(x, 0.0, 0.0, 0.0, 0.0, 0.0),
                      pose_err=(0.2, 0.2, -1.0, -1.0, -1.0, -1.0), t=t, source="s")
        mpi.on_objects(DetectedObjects(header=Header(stamp=t, frame_id="world"), objects=[o]), "k")

    def clock(t: float) -> None:
        mpi.on_clock(Odometry(header=Header(stamp=t, frame_id="world"), x=0.0, y=0.0, yaw=0.0), "odom")

    feed(0.0, 1e12)  # before any clock: accepted, and it set the fused set's stamp
    clock(10.0)  # forgets it, and the header's stamp comes back to the clock
    mpi.on_idle()
    assert mpi.out_set.messages[-1].objects == [] and mpi.out_set.messages[-1].header.stamp == 10.0
    feed(0.0, 20.0)  # 10 s after the clock: invalid while odometry flows
    assert mpi.status().rejected == {"invalid t": 1}
    # and said under the generator's name (the last segment of its key), where its author looks
    laser_frame = DetectedObjects(header=Header(stamp=10.0, frame_id="laser"), objects=[
        ObjectMsg(id="unknown", c_id=0.0, type="person", c_type=0.5, pose=(0.0,) * 6,
                  pose_err=(0.2, 0.2, -1.0, -1.0, -1.0, -1.0), t=10.0, source="mine")] * 2)
    mpi.on_objects(laser_frame, "robot/objects/mine")
    assert mpi.status().rejected == {"invalid t": 1, "frame": 1}
    assert mpi.status().counters["rejected_from_k"] == 1 and mpi.status().counters["rejected_from_mine"] == 1
    mpi._clock_seen = time.monotonic() - 10.0  # odometry silent for longer than clock_timeout
    mpi.step()
    feed(0.0, 20.0)  # now fused: a stopped odometry driver does not stop the sensors
    mpi.on_idle()
    assert [o.t for o in mpi.out_set.messages[-1].objects] == [20.0]
