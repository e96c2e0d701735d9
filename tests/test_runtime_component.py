"""The component base over real Zenoh, in separate processes: counters, rejection by reason, clean stop."""

from __future__ import annotations

import math
import os
import signal
import time
from pathlib import Path

import msgspec
import pytest
from support import Watcher, wait_for

from mmr import messages
from mmr.messages import ComponentStatus, DetectedObjects, Header, ObjectMsg
from mmr.transport import Transport, TransportConfig


def obj(i: int, **changes: object) -> ObjectMsg:
    o = ObjectMsg(id="unknown", c_id=0.0, type="person", c_type=0.7, pose=(1.0, float(i), 0.0, 0.0, 0.0, 0.0),
                  pose_err=(0.1, 0.1, 0.1, 0.1, 0.1, 0.1), t=float(i), source="test")
    return msgspec.structs.replace(o, **changes)


def objects(i: int, **changes: object) -> DetectedObjects:
    header = Header(stamp=float(i), frame_id="world", seq=i)
    return DetectedObjects(header=header, objects=[obj(i, **changes)])




def relay_config(tmp_path: Path, port: int, robot: str = "r1") -> Path:
    path = tmp_path / "relay.toml"
    path.write_text(f'[component]\nname = "relay"\nrobot = "{robot}"\nheartbeat_period = 0.2\n'
                    f"[transport]\nport = {port}\n[relay]\n")
    return path


def test_relay_counts_rejects_by_reason_and_stops_cleanly(tmp_path: Path, runtime_port: int, spawn) -> None:
    with Transport(TransportConfig(port=runtime_port)) as tr:
        watch = Watcher(tr, "r1/relay/objects", "r1/status/relay")
        proc = spawn("mmr.relay", relay_config(tmp_path, runtime_port))
        wait_for(lambda: watch.status is not None and watch.status.state == "running", 20, "the relay to run")
        pub = tr.publisher("r1/objects/gen")
        wait_for(lambda: pub.matching_status.matching, 5, "the relay's subscriber")

        good = [messages.encode(objects(i)) for i in range(200)]
        v2 = msgspec.msgpack.encode({**msgspec.to_builtins(objects(0)), "v": 2})
        bad = {
            "malformed": [good[0][: len(good[0]) // 2], b"\xc1garbage",
                          messages.encode(Header(stamp=0.0, frame_id="x"))],
            "schema_version": [v2],
            "invalid pose": [messages.encode(objects(1, pose=(math.nan, 0.0, 0.0, 0.0, 0.0, 0.0)))],
            "invalid c_type": [messages.encode(objects(1, c_type=1.5))],
            "invalid t": [messages.encode(objects(1, t=math.inf))],
        }
        bad_payloads = [p for ps in bad.values() for p in ps]
        for i, payload in enumerate(good):  # the bad ones interleaved with the good ones
            pub.put(payload)
            if i % 25 == 0 and bad_payloads:
                pub.put(bad_payloads.pop())
        total = len(good) + sum(len(v) for v in bad.values())
        wait_for(lambda: len(watch.received) == len(good), 10, "every valid message to come through")
        assert [m.header.seq for m in watch.received] == list(range(200))  # in order, none lost
        wait_for(lambda: watch.status.counters["received"] == total, 5, "the heartbeat to count them all")
        st = watch.status
        assert st.rejected == {k: len(v) for k, v in bad.items()}
        assert st.counters["rejected"] == sum(len(v) for v in bad.values())
        assert st.counters["published"] == len(good) and st.counters["objects"] == len(good)
        assert st.counters["dropped"] == 0 and st.period == 0.0 and st.pid == proc.proc.pid
        assert st.parameters["relay.input"] == "objects/*"
        assert st.parameters["transport.port"] == str(runtime_port)

        replies = tr.get("r1/status/*", timeout=2.0)  # the status query (CommonBehavior)
        queried = [messages.decode(s.payload.to_bytes(), ComponentStatus) for s in replies]
        assert [q.component for q in queried] == ["relay"] and queried[0].state == "running"

        proc.proc.send_signal(signal.SIGINT)
        assert proc.proc.wait(15) == 0, proc.output()
        wait_for(lambda: watch.status.state == "stopping", 5, "the last heartbeat")
    log = proc.output()
    assert "rejected (invalid c_type, 1 so far)" in log and "c_type 1.5 is not in [0, 1]" in log
    assert "stopped: received" in log


def test_a_crash_in_native_code_leaves_the_python_stacks_in_the_log(tmp_path: Path, runtime_port: int,
                                                                     spawn) -> None:
    with Transport(TransportConfig(port=runtime_port)) as tr:
        watch = Watcher(tr, "r1/relay/objects", "r1/status/relay")
        proc = spawn("mmr.relay", relay_config(tmp_path, runtime_port))
        wait_for(lambda: watch.status is not None and watch.status.state == "running", 20, "the relay to run")
        os.kill(proc.proc.pid, signal.SIGSEGV)  # what a bad pointer in a C++ core raises
        assert proc.proc.wait(20) == -signal.SIGSEGV
    out = proc.output()
    assert "Fatal Python error: Segmentation fault" in out, out
    assert "relay-worker" in out or "Thread 0x" in out, out  # every thread's stack, the worker's too


def test_component_config_error_exits_2_naming_the_key(tmp_path: Path, runtime_port: int, spawn) -> None:
    path = relay_config(tmp_path, runtime_port)
    path.write_text(path.read_text().replace("[relay]\n", '[relay]\noutptu = "x"\n'))
    proc = spawn("mmr.relay", path)
    assert proc.proc.wait(20) == 2
    out = proc.output()
    assert f"{path}:8: key 'relay.outptu': unknown key" in out, out


def test_set_replaces_settings_of_the_file_and_a_bad_one_is_named(
        tmp_path: Path, runtime_port: int, capfd: pytest.CaptureFixture[str]) -> None:
    from mmr.component import load_config
    from mmr.relay import Relay, RelayConfig

    path = relay_config(tmp_path, runtime_port)
    cfg = load_config(path, RelayConfig, settings=['relay.output="mine/objects"', "component.queue_size=7"])
    assert (cfg.relay.output, cfg.component.queue_size) == ("mine/objects", 7)
    assert Relay.main([str(path), "--set", 'relay.output="mine/objects"', "--check"]) == 0
    capfd.readouterr()
    for setting, says in (("relay.outptu=1", "(with --set relay.outptu=1)"),
                          ('relay.output="a//b"', "empty chunk"),
                          ("relay.output=mine", "'mine' is not a TOML value"),
                          ("output", "expected KEY=VALUE")):
        assert Relay.main([str(path), "--set", setting, "--check"]) == 2, setting
        err = capfd.readouterr().err
        assert says in err and ("outptu" not in setting or "key 'relay.outptu': unknown key" in err), err


@pytest.mark.parametrize(("module", "config", "line", "bad", "named"), [
    ("mmr.sim", "sim.toml", 'scenario = "away"', 'scenario = "awya"', "scenario awya"),
    ("components.lidar_legs_cpp", "lidar_legs.toml", 'model = ""', 'model = "nope.yml.gz"',
     "leg model 'nope.yml.gz'"),
])
def test_a_config_naming_a_file_that_cannot_load_fails_the_check_and_the_start(
        tmp_path: Path, runtime_port: int, spawn, module: str, config: str, line: str, bad: str,
        named: str) -> None:
    # --check once built the component only, and passed; the real start then failed in setup with exit 1,
    # which the launcher restarts over and over
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    path = tmp_path / config
    text = (root / "etc" / config).read_text()
    assert line in text
    path.write_text(text.replace(line, bad, 1))
    check = subprocess.run([sys.executable, "-m", module, str(path), "--check"], cwd=root,
                           capture_output=True, text=True, timeout=60)
    assert check.returncode == 2 and named in check.stderr, check.stderr
    proc = spawn(module, path, "--port", str(runtime_port))
    assert proc.proc.wait(30) == 2
    assert named in proc.output()


def test_bounded_queue_counts_drops_and_block_loses_nothing(runtime_port: int) -> None:
    from mmr.component import Component
    from mmr.config import ComponentConfig, ComponentSection

    class Slow(Component):
        def setup(self) -> None:
            self.seen: list[int] = []
            self.subscribe(self.key("in", "drop"), DetectedObjects, self.on, queue_size=5)
            self.subscribe(self.key("in", "block"), DetectedObjects, self.on, overflow="block", queue_size=5)

        def on(self, msg: DetectedObjects, key: str) -> None:
            time.sleep(0.002)
            self.seen.append(msg.header.seq)

    cfg = ComponentConfig(component=ComponentSection(name="slow", robot="q"),
                          transport=TransportConfig(port=runtime_port))
    with Slow(cfg) as comp, Transport(TransportConfig(port=runtime_port)) as tr:
        pub_drop, pub_block = tr.publisher("q/in/drop"), tr.publisher("q/in/block")
        wait_for(lambda: pub_drop.matching_status.matching and pub_block.matching_status.matching, 5, "match")
        for i in range(300):
            pub_block.put(messages.encode(objects(i)))
        wait_for(lambda: len(comp.seen) == 300, 10, "all blocked messages")
        assert comp.seen == list(range(300)) and comp.status().counters["dropped"] == 0
        assert comp.status().counters.get("blocked", 0) > 0
        for i in range(300):
            pub_drop.put(messages.encode(objects(1000 + i)))
        wait_for(lambda: comp.status().counters["received"] + comp.status().counters["dropped"] == 600, 10,
                 "every message received or counted dropped")
        assert comp.status().counters["dropped"] > 0
    assert comp.join() == 0


def test_raw_subscription_passes_bytes_and_counts_what_its_handler_rejects(runtime_port: int) -> None:
    from mmr.component import Component, Rejected
    from mmr.config import ComponentConfig, ComponentSection

    class Vendor(Component):
        def setup(self) -> None:
            self.seen: list[bytes] = []
            self.subscribe_raw(self.key("vendor"), self.on, overflow="block", queue_size=4)

        def on(self, payload: bytes, key: str) -> None:
            if not payload.startswith(b"V1"):
                raise Rejected("not_v1", f"{payload[:4]!r}")
            self.seen.append(payload)

    cfg = ComponentConfig(component=ComponentSection(name="vendor", robot="q"),
                          transport=TransportConfig(port=runtime_port))
    with Vendor(cfg) as comp, Transport(TransportConfig(port=runtime_port)) as tr:
        pub = tr.publisher("q/vendor")
        wait_for(lambda: pub.matching_status.matching, 5, "match")
        for i in range(50):
            pub.put(b"V1 %d" % i if i % 10 else b"XX")
        wait_for(lambda: comp.status().counters["received"] == 50, 10, "every payload")
        st = comp.status()
        assert comp.seen == [b"V1 %d" % i for i in range(50) if i % 10]
        assert st.counters["rejected"] == 5 and st.rejected == {"not_v1": 5}
    assert comp.join() == 0


def test_a_component_whose_launcher_is_gone_stops_and_children_do_not_inherit_the_watch(
        runtime_port: int, monkeypatch: pytest.MonkeyPatch) -> None:
    from mmr.component import LAUNCHER_ENV, Component
    from mmr.config import ComponentConfig, ComponentSection

    class Idle(Component):
        def setup(self) -> None:
            # what a process started from here would inherit
            self.env_in_setup = os.environ.get(LAUNCHER_ENV)

    cfg = ComponentConfig(component=ComponentSection(name="idle", robot="q", heartbeat_period=0.1),
                          transport=TransportConfig(port=runtime_port))
    # a "launcher" that is not this process's parent: as if the real one had died and we were adopted
    monkeypatch.setenv(LAUNCHER_ENV, str(os.getpid()))
    comp = Idle(cfg).start()
    assert comp.join(timeout=10) == 0, "the component did not stop when its launcher was gone"
    assert comp.env_in_setup is None and LAUNCHER_ENV not in os.environ


if __name__ == "__main__":
    raise SystemExit(pytest.main([__file__, "-q"]))



def test_work_that_cannot_go_on_fails_the_component(runtime_port: int) -> None:
    from mmr.component import Component
    from mmr.config import ComponentConfig, ComponentSection

    class Broken(Component):  # as the simulator's own thread: it fails, so no more data will come
        def setup(self) -> None:
            self.period = 0.05

        def step(self) -> None:
            try:
                raise RuntimeError("the scenario broke")
            except RuntimeError as err:
                self.fail(err, "the simulation")

    cfg = ComponentConfig(component=ComponentSection(name="broken", robot="q"),
                          transport=TransportConfig(port=runtime_port))
    comp = Broken(cfg).start()
    assert comp.join(20.0) == 1 and comp.status().state == "failed"


@pytest.mark.parametrize(("fault", "code"), [(FileNotFoundError("no model.onnx"), 2),
                                             (ZeroDivisionError("a bug"), 1)])
def test_a_file_that_cannot_load_exits_2_and_a_fault_in_prepare_exits_1(runtime_port: int,
                                                                        fault: Exception, code: int) -> None:
    # 2 is "fix the config", not restarted by the launcher; a bug must not pass for one, nor hide its trace
    from mmr.component import Component
    from mmr.config import ComponentConfig, ComponentSection

    class Loading(Component):
        def prepare(self) -> None:
            raise fault

    cfg = ComponentConfig(component=ComponentSection(name="loading", robot="q"),
                          transport=TransportConfig(port=runtime_port))
    comp = Loading(cfg).start()
    assert comp.join(20.0) == code and comp.status().state == "failed"
