"""The graph-store agent over real Zenoh: MPI events and odometry into the graph; bad input rejected;
a kill -9 loses no acknowledged change, and a restart restores the graph from SQLite."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import pytest
from support import wait_for

from agents.dsr_bridge.agent import BridgeConfig, DsrBridge
from mmr import messages
from mmr.config import ConfigError, load
from mmr.dsr import ops as dsr_ops
from mmr.dsr.participant import DsrSection, Participant
from mmr.dsr.rt import RTTree
from mmr.messages import FusedEvent, FusedEvents, FusedObjectMsg, FusedSet, Header, Odometry
from mmr.transport import Transport, TransportConfig

ROOT = Path(__file__).resolve().parents[1]


def _config(tmp: Path, port: int, name: str = "bridge.toml") -> Path:
    path = tmp / name
    path.write_text(f"""
[component]
name = "dsr_bridge"
robot = "r1"
heartbeat_period = 0.2
[transport]
port = {port}
[dsr]
graph = "world"
agent_id = 100
store = "{tmp / 'graph.sqlite'}"
digest_period = 0.2
commit_period = 0.02
join_timeout = 0.3
[bridge]
node_types = ["person", "chair"]
stats_period = 0.1
""")
    return path


def _obj(uid: int, type_: str = "person", x: float = 1.0, y: float = 2.0, c_type: float = 0.9,
         t: float = 1.0) -> FusedObjectMsg:
    return FusedObjectMsg(id=f"id{uid}" if type_ == "person" else "", c_id=0.5, type=type_, c_type=c_type,
                          pose=(x, y, 0.0, 0.3, 0.0, 0.0), pose_err=(0.2, 0.1, 0.0, 0.05, 0.0, 0.0), t=t,
                          uid=uid, sources=["lidar", "vision"])


def _events(iteration: int, *events: FusedEvent) -> bytes:
    return messages.encode(FusedEvents(header=Header(stamp=float(iteration), frame_id="world"),
                                       iteration=iteration, events=list(events)))



def test_config_typo_is_named(tmp_path: Path) -> None:
    path = _config(tmp_path, 17510)
    path.write_text(path.read_text().replace("commit_period", "comit_period"))
    with pytest.raises(ConfigError, match=r"dsr\.comit_period"):
        load(path, BridgeConfig)
    path.write_text(_config(tmp_path, 17510).read_text().replace('graph = "world"', 'graph = "a/b"'))
    with pytest.raises(ConfigError, match="key segment"):
        load(path, BridgeConfig)
    path.write_text(_config(tmp_path, 17510).read_text().replace("agent_id = 100", "agent_id = 5000"))
    with pytest.raises(ConfigError, match="agent_id"):
        load(path, BridgeConfig)


def test_bridge_turns_events_and_odometry_into_the_graph(tmp_path: Path) -> None:
    path = _config(tmp_path, 17511)
    path.write_text(path.read_text() + "[viewer]\nenabled = true\nport = 0\n")
    config = load(path, BridgeConfig)
    with Transport(TransportConfig(port=17511)) as tx:
        bridge = DsrBridge(config)
        with bridge:
            events = tx.publisher("r1/mpi/events")
            odom = tx.publisher("r1/odom")
            g = bridge.dsr.graph
            time.sleep(0.3)
            events.put(_events(1, FusedEvent(kind="created", uid=7, object=_obj(7)),
                               FusedEvent(kind="created", uid=8, object=_obj(8, "sofa", x=-1.0, y=0.5))))
            wait_for(lambda: "object_8" in g, 5, "object_8")
            person = g.get_node("person_7")
            assert person.type == "person" and person.get("obj_uid") == 7 and person.get("obj_id") == "id7"
            assert person.get("obj_sources") == "lidar,vision" and person.get("obj_pose_err")[0] == 0.2
            assert math.isclose(person.get("obj_c_type"), 0.9) and person.get("obj_timestamp") == 1.0
            assert g.get_node("object_8").get("obj_type") == "sofa"  # not a configured type: `object`
            rt = RTTree(g)
            pos, rot = rt.pose("world", "person_7")
            assert pos == pytest.approx([1.0, 2.0, 0.0]) and rot[2] == pytest.approx(0.3)
            # update in place: same node, new pose and confidence
            events.put(_events(2, FusedEvent(kind="updated", uid=7, object=_obj(7, x=3.0, c_type=0.4))))
            wait_for(lambda: rt.pose("world", "person_7")[0][0] == pytest.approx(3.0), 5, "person_7 to move")
            assert g.get_node("person_7").id == person.id
            assert math.isclose(g.get_node("person_7").get("obj_c_type"), 0.4, rel_tol=1e-6)
            # bad input is rejected by reason and the rest of the message goes on
            bad = _obj(9, c_type=1.5)
            events.put(_events(3, FusedEvent(kind="created", uid=9, object=bad),
                               FusedEvent(kind="created", uid=10, object=_obj(10, "chair")),
                               FusedEvent(kind="removed", uid=999)))
            events.put(b"\x93garbage")
            wait_for(lambda: "chair_10" in g, 5, "chair_10")
            wait_for(lambda: bridge._rejected.get("malformed", 0) == 1, 5, "the malformed message counted")
            assert "person_9" not in g and bridge._rejected["invalid c_type"] == 1
            assert bridge._rejected["unknown uid"] == 1
            # removed: node and its RT edge go
            events.put(_events(4, FusedEvent(kind="removed", uid=8)))
            wait_for(lambda: "object_8" not in g, 5, "object_8 to go")
            # the robot follows odometry
            odom.put(messages.encode(Odometry(header=Header(stamp=4.0, frame_id="world"), x=0.5, y=-0.25,
                                              yaw=1.0)))
            wait_for(lambda: rt.pose("world", "robot")[0][0] == pytest.approx(0.5), 5,
                     "the robot to follow odometry")
            assert rt.pose("world", "robot")[1][2] == pytest.approx(1.0)
            odom.put(messages.encode(Odometry(header=Header(stamp=5.0, frame_id="world"), x=math.nan, y=0,
                                              yaw=0)))
            wait_for(lambda: bridge._rejected.get("invalid odometry", 0) == 1, 5, "the bad odometry counted")
            # another participant joining sees the same graph
            other = Participant(tx.session, DsrSection(graph="world", agent_id=5, join_timeout=2.0))
            try:
                assert other.joined >= 1
                wait_for(lambda: other.graph.digest() == g.digest(), 5, "the other participant's digest")
                assert "person_7" in other.graph and "object_8" not in other.graph
            finally:
                other.close()
            assert bridge.status().counters["nodes_created"] == 3
            # the agent serves the viewer's JSON view of its graph
            with urllib.request.urlopen(f"{bridge.viewer.url}api/graph", timeout=5) as r:
                view = json.loads(r.read())
            assert {o["name"] for o in view["objects"]} == {"person_7", "chair_10"}
            assert view["robot"]["x"] == pytest.approx(0.5)
            # the whole fused set reconciles the graph: chair_10 is gone from it, uid 20 was never announced
            sets = tx.publisher("r1/mpi/objects")
            stale = FusedSet(header=Header(stamp=3.0, frame_id="world"), iteration=3, objects=[])
            sets.put(messages.encode(stale))  # older than the latest events (4): ignored
            wait_for(lambda: bridge.status().counters.get("sets_stale", 0) == 1, 5, "the stale set counted")
            assert "chair_10" in g
            full = FusedSet(header=Header(stamp=6.0, frame_id="world"), iteration=6,
                            objects=[_obj(7, x=3.0, c_type=0.4), _obj(20, "chair", x=-2.0)])
            sets.put(messages.encode(full))
            wait_for(lambda: "chair_20" in g and "chair_10" not in g, 5, "chair_20 in and chair_10 out")
            assert "person_7" in g and g.get_node("person_7").id == person.id
            assert rt.pose("world", "chair_20")[0][0] == pytest.approx(-2.0)
            # the removal event of chair_10 arriving after the set is no error
            events.put(_events(7, FusedEvent(kind="removed", uid=10)))
            wait_for(lambda: bridge.status().counters.get("removed_by_set_first", 0) == 1, 5,
                     "the removal after the set counted")
            assert bridge._rejected["unknown uid"] == 1


def _run_events(run: int, iteration: int, *evs: FusedEvent) -> bytes:
    """FusedEvents of MPI run `run` at `iteration`, stamped with it."""
    return messages.encode(FusedEvents(header=Header(stamp=float(iteration), frame_id="world"),
                                       iteration=iteration, events=list(evs), run=run))


def test_a_restarted_mpi_does_not_write_its_objects_into_the_nodes_of_the_last_run(tmp_path: Path) -> None:
    # uids start again at each start of the MPI: uid 7, a person before, is a chair now, and was once
    # written into the person's node (a node of type person with obj_type chair)
    config = load(_config(tmp_path, 17512), BridgeConfig)

    with Transport(TransportConfig(port=17512)) as tx, DsrBridge(config) as bridge:
        pub, g = tx.publisher("r1/mpi/events"), bridge.dsr.graph
        time.sleep(0.3)
        pub.put(_run_events(11, 40, FusedEvent(kind="created", uid=7, object=_obj(7)),
                       FusedEvent(kind="created", uid=8, object=_obj(8, "chair"))))
        wait_for(lambda: "person_7" in g and "chair_8" in g, 5, "the first run's objects")
        pub.put(_run_events(22, 1, FusedEvent(kind="created", uid=7, object=_obj(7, "chair", x=-1.0))))
        wait_for(lambda: "chair_7" in g, 5, "the new run's chair")
        assert "person_7" not in g and "chair_8" not in g and g.get_node("chair_7").get("obj_type") == "chair"
        assert bridge.status().counters["mpi_restarts"] == 1
        # a late message of the last run changes nothing
        pub.put(_run_events(11, 41, FusedEvent(kind="created", uid=9, object=_obj(9))))
        wait_for(lambda: bridge.status().counters.get("old_run", 0) == 1, 5, "the old run's message counted")
        assert "person_9" not in g and "chair_7" in g
        bridge.dsr.commit()
        assert bridge.dsr.durable_marks["mpi_run"] == 22  # a restarted agent knows the run of its nodes


def test_a_run_after_messages_of_no_run_starts_its_iterations_afresh(tmp_path: Path) -> None:
    # an MPI of an older build says no run (0); its iterations must not make the first real run's stale
    config = load(_config(tmp_path, 17513), BridgeConfig)

    with Transport(TransportConfig(port=17513)) as tx, DsrBridge(config) as bridge:
        pub, sets, g = tx.publisher("r1/mpi/events"), tx.publisher("r1/mpi/objects"), bridge.dsr.graph
        time.sleep(0.3)
        pub.put(_run_events(0, 500, FusedEvent(kind="created", uid=7, object=_obj(7))))
        wait_for(lambda: "person_7" in g, 5, "the run-less MPI's person")
        sets.put(messages.encode(FusedSet(header=Header(stamp=1.0, frame_id="world"), iteration=1,
                                          objects=[_obj(8, "chair")], run=33)))
        wait_for(lambda: "chair_8" in g, 5, "the first real run's set, at its iteration 1, reconciled")
        assert bridge.status().counters.get("sets_stale", 0) == 0


def _start_agent(config: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "agents.dsr_bridge", str(config)], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _wait_running(tx: Transport, timeout: float = 20.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for s in tx.get("r1/status/dsr_bridge", timeout=0.5):
            st = messages.decode(s.payload.to_bytes(), messages.ComponentStatus)
            if st.state == "running":
                return True
        time.sleep(0.1)
    return False


def test_kill_9_loses_no_acknowledged_change(tmp_path: Path) -> None:
    config = _config(tmp_path, 17520)
    acked = {"iteration": -1}
    with Transport(TransportConfig(port=17520)) as tx:
        def on_ack(sample) -> None:
            msg = dsr_ops.decode(sample.payload.to_bytes())
            if isinstance(msg, dsr_ops.Ack):
                acked["iteration"] = max(acked["iteration"], msg.marks.get("mpi_iteration", -1))
        tx.subscriber("dsr/world/ack/*", on_ack)
        agent = _start_agent(config)
        try:
            assert _wait_running(tx), agent.stderr.read() if agent.poll() is not None else "agent not running"
            pub = tx.publisher("r1/mpi/events")
            stop = threading.Event()

            def feed() -> None:  # iteration k creates uid k, updates uid k-1, removes uid k-10
                k = 0
                while not stop.is_set() and k < 20_000:
                    k += 1
                    evs = [FusedEvent(kind="created", uid=k, object=_obj(k, x=k * 0.01, c_type=0.9))]
                    if k > 1:
                        evs.append(FusedEvent(kind="updated", uid=k - 1, object=_obj(k - 1, x=(k - 1) * 0.01,
                                                                                     c_type=0.5)))
                    if k > 10:
                        evs.append(FusedEvent(kind="removed", uid=k - 10))
                    pub.put(_events(k, *evs))
                    time.sleep(0.001)

            feeder = threading.Thread(target=feed, daemon=True)
            feeder.start()
            wait_for(lambda: acked["iteration"] >= 600, 30.0, "an acknowledgement of iteration 600")
            os.kill(agent.pid, signal.SIGKILL)  # no clean shutdown, no last commit
            agent.wait(10)
            stop.set()
            feeder.join(5)
            k_acked = acked["iteration"]
            print(f"acked through iteration {k_acked}")
            # restart on the same store: it restores, and a joining participant sees everything acked
            agent = _start_agent(config)
            assert _wait_running(tx)
            p = Participant(tx.session, DsrSection(graph="world", agent_id=6, join_timeout=3.0))
            try:
                g = p.graph
                assert p.joined >= 1
                for uid in range(max(1, k_acked - 9), k_acked + 1):  # created, not yet removed
                    node = g.find_node(f"person_{uid}")
                    assert node is not None, f"uid {uid} (acked through {k_acked}) lost"
                    assert node.get("obj_uid") == uid
                    if uid < k_acked:
                        c_type = node.get("obj_c_type")
                        assert math.isclose(c_type, 0.5, rel_tol=1e-6), f"update of {uid} lost"
                    pos = RTTree(g).pose("world", node.id)[0]
                    assert pos[0] == pytest.approx(uid * 0.01)
                for uid in range(1, k_acked - 10):
                    assert f"person_{uid}" not in g, f"removal of {uid} lost"
            finally:
                p.close()
        finally:
            if agent.poll() is None:
                agent.send_signal(signal.SIGTERM)
                assert agent.wait(15) == 0


def test_a_position_that_overflows_in_millimetres_is_refused_before_anything_is_written() -> None:
    from agents.dsr_bridge.mapping import InvalidObject, check, rt_of
    from mmr.messages import FusedObjectMsg

    def fused(x: float) -> FusedObjectMsg:
        return FusedObjectMsg(id="p1", c_id=0.9, type="person", c_type=0.8, pose=(x, 2.0, 0.0, 0.0, 0.0, 0.0),
                              pose_err=(0.1,) * 6, t=1.0, uid=5, source="lidar")

    # finite in metres, inf in millimetres: the node was written, its RT edge then failed and the rest of
    # the message was lost
    with pytest.raises(InvalidObject) as err:
        check(fused(1e306))
    assert err.value.reason == "invalid pose"
    check(fused(1e7))  # a UTM northing is fine
    assert all(math.isfinite(v) for v in rt_of(fused(1e7))[0])
