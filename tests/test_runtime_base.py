"""The component base in one process (real Zenoh sessions): failures, handler errors, step, idle, drain."""

from __future__ import annotations

import time

import pytest
from support import wait_for

from mmr import messages
from mmr.component import Component, Rejected
from mmr.config import ComponentConfig, ComponentSection
from mmr.messages import ComponentStatus, DetectedObjects, Header
from mmr.transport import Transport, TransportConfig


def config(port: int, name: str = "c") -> ComponentConfig:
    return ComponentConfig(component=ComponentSection(name=name, robot="b", heartbeat_period=0.1),
                           transport=TransportConfig(port=port))


def payload(seq: int) -> bytes:
    return messages.encode(DetectedObjects(header=Header(stamp=float(seq), frame_id="world", seq=seq),
                                           objects=[]))


def test_setup_failure_exits_1_with_a_failed_heartbeat(runtime_port: int) -> None:
    class Broken(Component):
        def setup(self) -> None:
            raise RuntimeError("no laser on /dev/ttyUSB0")

    seen: list[ComponentStatus] = []
    with Transport(TransportConfig(port=runtime_port)) as tr:  # the hub, as a launcher would be
        tr.subscriber("b/status/c",
                      lambda s: seen.append(messages.decode(s.payload.to_bytes(), ComponentStatus)))
        comp = Broken(config(runtime_port))
        assert comp.run() == 1
        wait_for(lambda: any(s.state == "failed" for s in seen), 5, "the failed heartbeat")
    assert comp.state == "failed"


def test_handler_errors_are_counted_and_the_component_goes_on(runtime_port: int) -> None:
    class Picky(Component):
        period = 0.05

        def setup(self) -> None:
            self.got: list[int] = []
            self.steps = 0
            self.idles = 0
            self.torn_down = False
            self.subscribe(self.key("in"), DetectedObjects, self.on)

        def on(self, msg: DetectedObjects, key: str) -> None:
            seq = msg.header.seq
            if seq % 10 == 3:
                raise Rejected("threes", f"seq {seq}")
            if seq % 10 == 7:
                raise ZeroDivisionError("a bug in the handler")
            self.got.append(seq)

        def step(self) -> None:
            self.steps += 1
            if self.steps == 2:
                raise KeyError("a bug in step")

        def on_idle(self) -> None:
            self.idles += 1

        def teardown(self) -> None:
            self.torn_down = True

    with Picky(config(runtime_port)) as comp, Transport(TransportConfig(port=runtime_port)) as tr:
        pub = tr.publisher("b/in")
        wait_for(lambda: pub.matching_status.matching, 5, "the subscriber")
        for seq in range(100):
            pub.put(payload(seq))
        wait_for(lambda: comp.status().counters["received"] == 100, 10, "all inputs")
        st = comp.status()
        assert st.rejected == {"threes": 10, "error ZeroDivisionError": 10}
        assert comp.got == [s for s in range(100) if s % 10 not in (3, 7)]
        wait_for(lambda: comp.steps >= 4, 5, "periodic steps")
        assert comp.status().counters["errors"] == 1  # the failing step, counted; steps go on
        assert comp.idles >= 1 and st.state == "running" and st.period == 0.05
        replies = tr.get("b/status/c", timeout=2.0)
        assert [messages.decode(r.payload.to_bytes(), ComponentStatus).component for r in replies] == ["c"]
    assert comp.join() == 0 and comp.torn_down and comp.state == "stopping"


def test_objects_that_break_the_rules_are_not_published_and_are_counted_at_their_source(
        runtime_port: int, caplog: pytest.LogCaptureFixture) -> None:
    import math

    from mmr.messages import ObjectMsg

    def obj(**changes: object) -> ObjectMsg:
        fields = dict(id="unknown", c_id=0.0, type="person", c_type=0.4, pose=(2.0, 1.0, 0.0, 0.0, 0.0, 0.0),
                      pose_err=(1.0, 1.0, -1.0, -1.0, -1.0, -1.0), t=3.0, source="soundloc")
        return ObjectMsg(**{**fields, **changes})  # type: ignore[arg-type]

    class Sound(Component):
        def setup(self) -> None:
            self.out = self.publisher(self.key("objects", "soundloc"))

    got: list[DetectedObjects] = []
    with caplog.at_level("ERROR"), Sound(config(runtime_port, "soundloc")) as comp, \
            Transport(TransportConfig(port=runtime_port)) as tr:
        tr.subscriber("b/objects/soundloc", lambda s: got.append(messages.decode(s.payload.to_bytes(),
                                                                                  DetectedObjects)))
        wait_for(lambda: comp.out._zpub.matching_status.matching, 5, "the subscriber")
        header = Header(stamp=3.0, frame_id="world", seq=1)
        comp.out.put(DetectedObjects(header=header, objects=[obj(), obj(c_type=1.5), obj(c_type="high"),
                                                             obj(pose=(math.nan, 0.0, 0.0, 0.0, 0.0, 0.0))]))
        comp.out.put(DetectedObjects(header=header, objects=[obj(c_type=-0.1)]))  # nothing left to send
        comp.out.put(DetectedObjects(header=Header(stamp=math.nan, frame_id="world"), objects=[obj()]))
        wait_for(lambda: len(got) == 2, 5, "what could be published")
        counters = comp.status().counters
    assert [len(m.objects) for m in got] == [1, 1] and got[0].objects[0].c_type == 0.4
    assert counters["invalid_output"] == 4 and counters["invalid_output_stamps"] == 1
    assert counters["published"] == 2
    said = " ".join(r.getMessage() for r in caplog.records)
    assert "c_type" in said and "pose[0]" in said and "header stamp nan" in said


def test_stop_drains_what_is_queued(runtime_port: int) -> None:
    class Slow(Component):
        def setup(self) -> None:
            self.got: list[int] = []
            self.subscribe(self.key("in"), DetectedObjects, self.on)

        def on(self, msg: DetectedObjects, key: str) -> None:
            time.sleep(0.005)
            self.got.append(msg.header.seq)

    comp = Slow(config(runtime_port)).start()
    with Transport(TransportConfig(port=runtime_port)) as tr:
        pub = tr.publisher("b/in")
        wait_for(lambda: pub.matching_status.matching, 5, "the subscriber")
        for seq in range(200):
            pub.put(payload(seq))
        def arrived() -> int:
            c = comp.status().counters
            return c["received"] + c["queued"]

        wait_for(lambda: arrived() == 200, 10, "all 200 in the component")
        assert comp.status().counters["queued"] > 0
        comp.stop()  # with many of the 200 still queued (1 s of work)
        assert comp.join(30) == 0
    st = comp.status()
    assert comp.got == list(range(len(comp.got)))
    assert len(comp.got) + st.counters["dropped"] == 200  # processed within drain_timeout, or counted


def test_subscribe_rejects_an_unknown_overflow_policy(runtime_port: int) -> None:
    comp = Component(config(runtime_port))
    try:
        with pytest.raises(ValueError, match="overflow 'ring' is not 'drop' or 'block'"):
            comp.subscribe("b/x", DetectedObjects, lambda m, k: None, overflow="ring")  # type: ignore[arg-type]
    finally:
        if comp.transport is not None:
            comp.transport.close()
