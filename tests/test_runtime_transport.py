"""mmr.transport: loopback hub/spoke sessions, surviving the hub's death, roles, TLS links."""

from __future__ import annotations

import shutil
import subprocess
import threading
import time
from pathlib import Path

import pytest

from mmr.transport import PortInUse, TlsConfig, Transport, TransportConfig, with_overrides


class Inbox:
    def __init__(self, tr: Transport, key: str) -> None:
        self.items: list[bytes] = []
        self.lock = threading.Lock()
        tr.subscriber(key, self._on)

    def _on(self, sample) -> None:
        with self.lock:
            self.items.append(sample.payload.to_bytes())

    def has(self, payload: bytes) -> bool:
        with self.lock:
            return payload in self.items


def keeps_arriving(pub, inbox: Inbox, tag: bytes, timeout: float = 10.0) -> bool:
    """Publishes `tag` repeatedly until it arrives (links may still be forming)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        pub.put(tag)
        time.sleep(0.05)
        if inbox.has(tag):
            return True
    return False


def test_spokes_survive_the_hub_and_a_new_process_takes_the_port(runtime_port: int) -> None:
    cfg = TransportConfig(port=runtime_port)
    hub = Transport(cfg)
    b, c = Transport(cfg), Transport(cfg)
    try:
        assert (hub.role, b.role, c.role) == ("hub", "spoke", "spoke")
        inbox_c = Inbox(c, "t/x")
        pub = b.publisher("t/x")
        assert keeps_arriving(pub, inbox_c, b"before"), "spoke to spoke (through gossip) failed"
        links = list(b.session.info.links())
        assert len(list(b.session.info.peers_zid())) == 2  # the hub, and straight to the other spoke
        assert all(str(x.src).startswith("tcp/127.0.0.1:") and str(x.dst).startswith("tcp/127.0.0.1:")
                   for x in links), links  # loopback only
        hub.close()
        assert keeps_arriving(pub, inbox_c, b"after"), "the spokes lost each other with the hub"
        d = Transport(cfg)
        try:
            assert d.role == "hub"  # the port was free again
            inbox_d = Inbox(d, "t/x")
            assert keeps_arriving(pub, inbox_d, b"new hub", timeout=15.0), "the old spokes did not find it"
        finally:
            d.close()
    finally:
        for t in (b, c, hub):
            t.close()


def test_roles_hub_must_hold_the_port_and_spoke_never_takes_it(runtime_port: int) -> None:
    cfg = TransportConfig(port=runtime_port)
    with Transport(cfg, role="spoke") as lone:
        assert lone.role == "spoke"  # nobody listens on the port: the spoke still opens, and waits
        with Transport(cfg, role="hub") as hub:
            assert hub.role == "hub"
            start = time.monotonic()
            with pytest.raises(PortInUse, match=f"tcp/127.0.0.1:{runtime_port} is in use"):
                Transport(cfg, role="hub", hub_wait=0.3)
            assert time.monotonic() - start < 3.0
            inbox = Inbox(hub, "t/y")
            assert keeps_arriving(lone.publisher("t/y"), inbox, b"late hub", timeout=15.0)


def test_explicit_endpoints_replace_the_automatic_ones(runtime_port: int) -> None:
    listen = TransportConfig(listen=[f"tcp/127.0.0.1:{runtime_port}"])
    connect = TransportConfig(connect=[f"tcp/127.0.0.1:{runtime_port}"])
    with Transport(listen) as a, Transport(connect) as b:
        assert a.role == b.role == "explicit"
        inbox = Inbox(a, "t/z")
        assert keeps_arriving(b.publisher("t/z"), inbox, b"explicit")


def _certificates(folder: Path) -> TlsConfig:
    def run(*args: str) -> None:
        subprocess.run(["openssl", *args], cwd=folder, check=True, capture_output=True)

    run("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.pem", "-days", "2",
        "-subj", "/CN=mmr test CA")
    run("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "peer.key", "-out", "peer.csr",
        "-subj", "/CN=localhost")
    (folder / "ext.cnf").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    run("x509", "-req", "-in", "peer.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial", "-out",
        "peer.pem", "-days", "2", "-extfile", "ext.cnf")
    cert, key = str(folder / "peer.pem"), str(folder / "peer.key")
    return TlsConfig(root_ca_certificate=str(folder / "ca.pem"), listen_certificate=cert,
                     listen_private_key=key, connect_certificate=cert, connect_private_key=key)


@pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl is needed to make test certificates")
def test_tls_links_carry_messages(tmp_path: Path, runtime_port: int) -> None:
    cfg = TransportConfig(port=runtime_port, tls=_certificates(tmp_path))
    with Transport(cfg) as a, Transport(cfg) as b:
        assert (a.role, b.role) == ("hub", "spoke")
        inbox = Inbox(a, "t/tls")
        assert keeps_arriving(b.publisher("t/tls"), inbox, b"secret")
    # a peer without the CA cannot join: nothing arrives
    plain = TransportConfig(port=runtime_port + 0, tls=None)
    with Transport(cfg) as a, Transport(plain, role="spoke") as intruder:
        inbox = Inbox(a, "t/tls")
        assert not keeps_arriving(intruder.publisher("t/tls"), inbox, b"intruder", timeout=1.5)


@pytest.mark.parametrize(("options", "match"), [
    ({"port": 0}, r"--port 0: .*>= 1"),
    ({"port": 70000}, r"--port 70000: .*<= 65535"),
    ({"connect": ["127.0.0.1:7447"]}, r"--connect .*<protocol>/<address>"),  # the protocol is missing
])
def test_command_line_transport_options_are_checked_like_the_file(options: dict, match: str) -> None:
    # they once went unchecked into the launcher's children, which each failed on their own
    with pytest.raises(ValueError, match=match):
        with_overrides(TransportConfig(), **options)


def test_command_line_transport_options_replace_only_what_is_given() -> None:
    base = TransportConfig(port=7000, connect=["tcp/10.0.0.2:7447"])
    assert with_overrides(base) is base
    assert with_overrides(base, connect=[]).connect == [] and with_overrides(base, connect=[]).port == 7000
    # a port alone means the automatic endpoints on it: the explicit ones would leave it unused
    moved = with_overrides(base, port=7001)
    assert (moved.port, moved.listen, moved.connect, moved.automatic) == (7001, [], [], True)
    both = with_overrides(base, port=7001, connect=["tcp/10.0.0.3:7447"])
    assert (both.port, both.connect) == (7001, ["tcp/10.0.0.3:7447"])


@pytest.mark.parametrize("argv", [
    ["replay", "x.mcap"], ["record"], ["launch", "etc/robot.toml"], ["status"], ["experiment", "paper"],
    ["demo"], ["rfid", "publish", "x.csv"], ["inspect", "tree"], ["inspect", "serve", "--http-port"],
])
def test_every_port_option_refuses_an_impossible_port(argv: list[str], capsys: pytest.CaptureFixture) -> None:
    from mmr.cli import main

    bad = "70000" if argv[-1] == "--http-port" else "0"
    with pytest.raises(SystemExit) as exit_:
        main([*argv, *([] if argv[-1] == "--http-port" else ["--port"]), bad])
    assert exit_.value.code == 2 and f"{bad} is not a port number" in capsys.readouterr().err


def test_mmr_echo_prints_each_message_and_names_what_it_cannot_read(
        runtime_port: int, capsys: pytest.CaptureFixture) -> None:
    import json

    from mmr import messages as m
    from mmr.cli import main

    def publish() -> None:
        with Transport(TransportConfig(port=runtime_port)) as tr:
            objects, odom = tr.publisher("r9/objects/sonar"), tr.publisher("r9/odom")
            time.sleep(0.8)  # the echo's subscription reaches this session
            for i in range(3):
                o = m.ObjectMsg(id="unknown", c_id=0.0, type="person", c_type=0.5,
                                pose=(1.5, -0.25, 0, 0, 0, 0), pose_err=(0.1, 0.1, -1, -1, -1, -1),
                                t=float(i))
                objects.put(m.encode(m.DetectedObjects(header=m.Header(stamp=float(i), frame_id="world"),
                                                       objects=[o])))
                objects.put(b"\x93not mmr")
                odom.put(m.encode(m.Odometry(header=m.Header(stamp=float(i), frame_id="world"), x=0.5, y=0.0,
                                             yaw=0.0)))
                time.sleep(0.1)

    sender = threading.Thread(target=publish)
    sender.start()
    assert main(["echo", "r9/**", "--port", str(runtime_port), "--duration", "4"]) == 0
    sender.join()
    out, err = capsys.readouterr()
    lines = out.splitlines()
    assert sum("detected_objects t=" in ln and "person unknown (1.50, -0.25)" in ln for ln in lines) == 3
    assert sum(line.startswith("r9/odom  odometry") for line in lines) == 3
    assert err.count("r9/objects/sonar: not an mmr message: ") == 1  # said once per key, counted
    assert "6 messages, 3 undecodable" in err
    sender = threading.Thread(target=publish)
    sender.start()
    assert main(["echo", "r9/odom", "--port", str(runtime_port), "--count", "2", "--json",
                 "--duration", "10"]) == 0
    sender.join()
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [(r["key"], r["kind"], r["x"]) for r in rows] == [("r9/odom", "odometry", 0.5)] * 2


def test_mmr_echo_reads_the_ros2_side_of_the_bridge(runtime_port: int, capsys: pytest.CaptureFixture) -> None:
    import json

    from mmr.cli import main
    from mmr.ros2 import encode_cdr, ros_header, typestore

    T = typestore().types
    point = T["geometry_msgs/msg/Point"](x=1.0, y=2.0, z=0.0)
    level = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
    pose = T["geometry_msgs/msg/Pose"](position=point, orientation=level)
    persons = encode_cdr(T["geometry_msgs/msg/PoseArray"](header=ros_header(12.5, "odom"), poses=[pose]),
                         "geometry_msgs/msg/PoseArray")

    def publish() -> None:
        with Transport(TransportConfig(port=runtime_port)) as tr:
            pub = tr.publisher("mmr/persons")
            time.sleep(0.8)  # the echo's subscription reaches this session
            for _ in range(2):
                pub.put(persons)
                time.sleep(0.1)

    for argv, check in (
        ([], lambda out, err: "a ROS 2 message (CDR), not an mmr message: give its type with --ros2" in err),
        (["--ros2", "geometry_msgs/msg/PoseArray"],
         lambda out, err: out.count("mmr/persons  geometry_msgs/msg/PoseArray t=12.500 odom poses: 1 "
                                    "[(1.00, 2.00)]") == 2),
        (["--ros2", "geometry_msgs/msg/PoseArray", "--json"],
         lambda out, err: json.loads(out.splitlines()[0])["poses"][0]["position"]["y"] == 2.0),
    ):
        sender = threading.Thread(target=publish)
        sender.start()
        assert main(["echo", "mmr/persons", "--port", str(runtime_port), "--duration", "2", *argv]) == 0
        sender.join()
        out, err = capsys.readouterr()
        assert check(out, err), (argv, out, err)
    with pytest.raises(SystemExit):
        main(["echo", "--ros2", "PoseArray"])
    assert "did you mean geometry_msgs/msg/PoseArray" in capsys.readouterr().err


@pytest.mark.parametrize(("argv", "bad", "needle"), [
    (["echo", "--duration"], "nan", "nan is not a finite number >= 0"),  # once: an echo that ended at once
    (["replay", "x.mcap", "--speed"], "-1", "-1 is not a finite number >= 0"),  # once: as fast as possible
    (["launch", "etc/robot.toml", "--duration"], "inf", "inf is not a finite number >= 0"),
    (["rfid", "publish", "x.csv", "--wait"], "nan", "nan is not a finite number >= 0"),
    (["experiment", "paper", "--gate"], "0", "0 is not a finite number > 0"),
    (["status", "--listen-time"], "0", "0 is not a finite number > 0"),
])
def test_durations_speeds_and_waits_are_finite_numbers(argv: list[str], bad: str, needle: str,
                                                       capsys: pytest.CaptureFixture) -> None:
    from mmr.cli import main

    with pytest.raises(SystemExit) as exit_:
        main([*argv, bad])
    assert exit_.value.code == 2 and needle in capsys.readouterr().err


def test_waiting_for_subscribers_names_the_keys_nobody_consumes(runtime_port: int) -> None:
    from mmr.transport import wait_for_subscribers

    with Transport(TransportConfig(port=runtime_port)) as tr:
        tr.subscriber("w1/consumed", lambda _s: None)
        pubs = {k: tr.publisher(k) for k in ("w1/consumed", "w1/ground_truth")}
        start = time.monotonic()
        assert wait_for_subscribers(pubs, 10.0, settle=0.3) == ["w1/ground_truth"]
        assert time.monotonic() - start < 3.0  # one consumed key ends the wait soon, not the whole 10 s
        assert wait_for_subscribers({"w1/consumed": pubs["w1/consumed"]}, 5.0) == []



@pytest.mark.parametrize("argv", [["echo", "robot//x"], ["echo", ""], ["status", "--robot", "/robot"],
                                  ["replay", "x.bag", "--laser-topic", "/scan", "--laser-key", "a//b"],
                                  ["record", "x.mcap", "--keys", "r/#"]])
def test_key_arguments_that_zenoh_refuses_are_usage_errors(argv: list[str],
                                                           capsys: pytest.CaptureFixture) -> None:
    from mmr.cli import main

    # they once reached Zenoh, which raised ZError with a traceback
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2 and "not a key expression" in capsys.readouterr().err
