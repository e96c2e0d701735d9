"""End to end over Zenoh: detected objects into the real MPI component, its events into the graph-store
agent, the fused objects as graph nodes (and forgotten ones deleted), as a robot runs them."""

from __future__ import annotations

import time
from pathlib import Path

import msgspec
import pytest
from support import wait_for

from agents.dsr_bridge.agent import BridgeConfig, DsrBridge
from mmr import messages as m
from mmr.config import load
from mmr.dsr.rt import RTTree
from mmr.transport import Transport, TransportConfig

ROOT = Path(__file__).resolve().parents[1]



def test_detected_objects_become_graph_nodes_through_the_mpi(tmp_path: Path) -> None:
    from mpi.component import Mpi, MpiConfig

    port = 17550
    tconf = TransportConfig(port=port)
    mpi_cfg = load(ROOT / "etc" / "mpi.toml", MpiConfig)
    mpi_cfg = msgspec.structs.replace(mpi_cfg, transport=tconf)
    bridge_path = tmp_path / "bridge.toml"
    bridge_path.write_text((ROOT / "etc" / "dsr_bridge.toml").read_text()
                           .replace("out/dsr_world.sqlite", str(tmp_path / "g.sqlite"))
                           .replace("port = 7447", f"port = {port}"))
    bridge_cfg = load(bridge_path, BridgeConfig)
    with Transport(tconf) as tx:
        objects = tx.publisher("robot/objects/lidar")
        odom = tx.publisher("robot/odom")
        with Mpi(mpi_cfg), DsrBridge(bridge_cfg) as bridge:
            g = bridge.dsr.graph
            time.sleep(0.5)
            for k in range(5):  # a person seen five times, walking along x
                t = 10.0 + 0.1 * k
                odom.put(m.encode(m.Odometry(header=m.Header(stamp=t, frame_id="world"), x=0.0, y=0.0,
                                             yaw=0.0)))
                person = m.ObjectMsg(id="unknown", c_id=0.0, type="person", c_type=0.8,
                                     pose=(2.0 + 0.05 * k, 1.0, 0.0, 0.0, 0.0, 0.0),
                                     pose_err=(0.2, 0.2, 0.0, 3.0, 3.0, 3.0), t=t, source="lidar")
                objects.put(m.encode(m.DetectedObjects(header=m.Header(stamp=t, frame_id="world"),
                                                       objects=[person])))
                time.sleep(0.05)
            wait_for(lambda: len(g.nodes("person")) == 1, 10, "the person's node")
            node = g.nodes("person")[0]
            assert node.get("obj_sources") == "lidar" and node.get("obj_c_type") == pytest.approx(0.8)
            wait_for(lambda: RTTree(g).pose("world", node.id)[0][0] == pytest.approx(2.2, abs=0.15), 10,
                     "the person's pose in the graph")
            # no more input: the MPI forgets the person on the odometry clock, the node goes
            for k in range(40):
                odom.put(m.encode(m.Odometry(header=m.Header(stamp=11.0 + 0.1 * k, frame_id="world"),
                                             x=0.0, y=0.0, yaw=0.0)))
                time.sleep(0.01)
            wait_for(lambda: not g.nodes("person"), 10, "the forgotten person's node to go")
            assert "robot" in g and g.root() is not None
