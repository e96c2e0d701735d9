"""The RFID locator as its own process over real Zenoh: reads and odometry in, identified persons out,
malformed input rejected by reason and counted while good reads still flow, clean stop on SIGINT."""

from __future__ import annotations

import math
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from support import PortPool, Watcher, wait_for

from components.rfid_locator.model import default_model, robot_from_world, simulate_reads
from mmr import messages
from mmr.messages import Header, Odometry, RfidRead, RfidReads
from mmr.transport import Transport, TransportConfig

ROOT = Path(__file__).resolve().parents[1]
EPC = "E2801160600002084E6A4C11"
_PORTS = PortPool(17300, 17349)  # the RFID tests' Zenoh ports (test_rfid_sources: 17350-17399)


@pytest.fixture
def rfid_port() -> int:
    return _PORTS.take()




def test_component_locates_identifies_and_counts_bad_reads(tmp_path: Path, rfid_port: int, spawn) -> None:
    text = (ROOT / "etc" / "rfid_locator.toml").read_text()
    text = text.replace('robot = "robot"',
                        f'robot = "r6"\nheartbeat_period = 0.2\n\n[transport]\nport = {rfid_port}')
    config = tmp_path / "rfid_locator.toml"
    config.write_text(text)
    with Transport(TransportConfig(port=rfid_port)) as tr:
        watch = Watcher(tr, "r6/objects/rfid", "r6/status/rfid_locator")
        objects, lock = watch.received, watch.lock
        proc = spawn("components.rfid_locator", config)
        wait_for(lambda: watch.status is not None and watch.status.state == "running", 30,
                 "the locator to run")
        odom_pub, reads_pub = tr.publisher("r6/odom"), tr.publisher("r6/sensors/rfid/reader")
        wait_for(lambda: odom_pub.matching_status.matching and reads_pub.matching_status.matching, 5, "match")

        model, rng = default_model(), np.random.default_rng(2)
        pose, tag = (0.5, 0.0, 0.0), np.array([1.8, 0.1])  # the tag 1.3 m in front of the robot
        bad = {
            "malformed": [b"\x93\x01\x02"],
            "rssi_not_finite": [RfidRead(epc=EPC, antenna=1, rssi_dbm=math.nan, t=1.0)],
            "unknown_antenna": [RfidRead(epc=EPC, antenna=3, rssi_dbm=-55.0, t=1.5)],
            "unknown_epc": [RfidRead(epc="E20000000000000000000001", antenna=1, rssi_dbm=-55.0, t=2.0)],
        }
        for i in range(80):  # 4 s: odometry at 20 Hz, read cycles at 4 Hz, paced at 5 x real time
            t = i / 20
            time.sleep(0.01)
            odom_pub.put(messages.encode(Odometry(header=Header(stamp=t, frame_id="world"),
                                                  x=pose[0], y=pose[1], yaw=pose[2])))
            if i % 5:
                continue
            reads = simulate_reads(robot_from_world(tag, pose), model, rng, t, epc=EPC)
            for items in bad.values():
                for item in items:
                    if isinstance(item, RfidRead) and abs(item.t - t) < 1e-9:
                        reads.append(item)
            header = Header(stamp=t, frame_id="base_link")
            reads_pub.put(messages.encode(RfidReads(header=header, reads=reads)))
            if i == 40:
                reads_pub.put(bad["malformed"][0])
                old = RfidReads(header=Header(stamp=0.5, frame_id="base_link"), reads=[])
                reads_pub.put(messages.encode(old))  # stamped before the last message: time going backwards

        try:
            wait_for(lambda: len(objects) >= 6, 10, "located persons")
        except AssertionError:
            raise AssertionError(f"{len(objects)} objects; status {watch.status}") from None
        wait_for(lambda: watch.status.counters.get("objects", 0) == len(objects), 5, "the heartbeat's count")
        wait_for(lambda: watch.status.rejected.get("time_backwards", 0) >= 1, 5, "the rejections counted")
        st = watch.status
        for reason in ("malformed", "rssi_not_finite", "unknown_antenna", "unknown_epc", "time_backwards"):
            assert st.rejected.get(reason) == 1, (reason, st.rejected)
        assert st.counters["dropped"] == 0 and st.counters["located"] >= 6
        assert "no_odometry" not in st.rejected
        with lock:
            found = [o for m in objects for o in m.objects]
        assert all((o.id, o.c_id, o.type, o.source) == ("Ale", 1.0, "person", "rfid") for o in found)
        err = np.mean([math.hypot(o.pose[0] - tag[0], o.pose[1] - tag[1]) for o in found])
        assert err < 0.9, err
        proc.proc.send_signal(signal.SIGINT)
        assert proc.proc.wait(15) == 0, proc.output()
    assert "unknown EPC E20000000000000000000001" in proc.output()
