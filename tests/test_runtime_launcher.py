"""The launcher: components as processes, restart after SIGKILL, logs, `mmr launch` / `mmr status`."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from mmr import messages
from mmr.config import ConfigError
from mmr.deployment import load_deployment, shipped_configs_used
from mmr.launcher import Launcher
from mmr.messages import DetectedObjects, Header, ObjectMsg
from mmr.transport import Transport

ROOT = Path(__file__).resolve().parent.parent


def write_deployment(tmp_path: Path, port: int, robot: str = "lt") -> Path:
    (tmp_path / "relay_a.toml").write_text(
        f'[component]\nname = "relay_a"\nrobot = "{robot}"\nheartbeat_period = 0.2\n'
        '[relay]\ninput = "objects/*"\noutput = "a/objects"\n')
    (tmp_path / "relay_b.toml").write_text(
        f'[component]\nname = "relay_b"\nrobot = "{robot}"\nheartbeat_period = 0.2\n'
        '[relay]\ninput = "a/objects"\noutput = "b/objects"\n')
    dep = tmp_path / "deployment.toml"
    dep.write_text(
        f'[deployment]\nname = "test"\nlog_dir = "{tmp_path / "logs"}"\nbackoff_initial = 0.2\n'
        f"heartbeat_timeout = 2.0\n[transport]\nport = {port}\n"
        '[[component]]\nname = "a"\nmodule = "mmr.relay"\nconfig = "relay_a.toml"\n'
        '[[component]]\nname = "b"\nmodule = "mmr.relay"\nconfig = "relay_b.toml"\n')
    return dep


def objects(seq: int) -> bytes:
    o = ObjectMsg(id="unknown", c_id=0.0, type="chair", c_type=0.5, pose=(1.0, 2.0, 0.0, 0.0, 0.0, 0.0),
                  pose_err=(0.2,) * 6, t=float(seq), source="gen")
    return messages.encode(DetectedObjects(header=Header(stamp=float(seq), frame_id="world", seq=seq),
                                           objects=[o]))


class Sink:
    def __init__(self, transport: Transport, key: str) -> None:
        self.seqs: list[int] = []
        self.lock = threading.Lock()
        transport.subscriber(key, self._on)

    def _on(self, sample) -> None:
        with self.lock:
            self.seqs.append(messages.decode(sample.payload.to_bytes(), DetectedObjects).header.seq)


def flows(pub, sink: Sink, start: int, n: int = 20, timeout: float = 10.0) -> bool:
    """Publishes seqs start..start+n until they all arrive through the chain (re-sending while it heals)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for s in range(start, start + n):
            pub.put(objects(s))
        time.sleep(0.3)
        with sink.lock:
            if set(range(start, start + n)) <= set(sink.seqs):
                return True
    return False


def test_launcher_restarts_a_sigkilled_component_and_the_system_goes_on(tmp_path: Path,
                                                                        runtime_port: int) -> None:
    events: list[str] = []
    with Launcher(write_deployment(tmp_path, runtime_port), on_event=events.append) as launcher:
        assert launcher.transport is not None and launcher.transport.role == "hub"
        assert launcher.wait_running(30), launcher.status()
        tr = launcher.transport
        sink = Sink(tr, "lt/b/objects")
        pub = tr.publisher("lt/objects/gen")
        assert flows(pub, sink, 0), "objects did not flow through relay a and relay b"

        old = launcher.pid("b")
        assert old is not None
        os.kill(old, signal.SIGKILL)
        deadline = time.monotonic() + 20
        while (launcher.pid("b") in (None, old)) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert launcher.pid("b") not in (None, old), "b was not restarted"
        assert launcher.wait_running(30), launcher.status()
        assert flows(pub, sink, 1000), "objects did not flow again after the restart"

        rows = {r.name: r for r in launcher.status()}
        assert rows["b"].restarts == 1 and rows["b"].last_exit == "killed by signal SIGKILL"
        assert rows["a"].restarts == 0 and rows["a"].state == "running" and rows["a"].received >= 40
        assert any("b: killed by signal SIGKILL" in e and "Restarting in 0.2 s (restart #1)" in e
                   for e in events), events
    assert all(r.pid == 0 for r in launcher.status())  # all stopped
    log_b = (tmp_path / "logs" / "b.log").read_text()
    assert log_b.count("=== ") == 2 and "stopped: received" in log_b  # two runs, the second clean
    assert "stopped: received" in (tmp_path / "logs" / "a.log").read_text()


@pytest.mark.parametrize(("broken", "exit", "said"), [
    ("config", "exited with code 2", "key 'relay.outptu': unknown key"),  # an invalid config
    ("module", "exited with code 1", "No module named soundloc"),  # a module not on the path
])
def test_a_component_that_cannot_run_as_configured_is_not_restarted(
        tmp_path: Path, runtime_port: int, broken: str, exit: str, said: str) -> None:
    dep = write_deployment(tmp_path, runtime_port)
    if broken == "config":
        cfg = tmp_path / "relay_b.toml"
        cfg.write_text(cfg.read_text().replace('output = "b/objects"', 'outptu = "b/objects"'))
    else:
        text = dep.read_text()
        dep.write_text(text.replace('name = "b"\nmodule = "mmr.relay"', 'name = "b"\nmodule = "soundloc"'))
    events: list[str] = []
    with Launcher(dep, on_event=events.append) as launcher:
        assert launcher.wait_running(30, names=["a"])
        deadline = time.monotonic() + 20
        while not any("Not restarted" in e for e in events) and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)  # a restart would come after 0.2 s
        rows = {r.name: r for r in launcher.status()}
        assert (rows["b"].state, rows["b"].restarts, rows["b"].last_exit) == ("failed", 0, exit)
    msg = next(e for e in events if "Not restarted" in e)
    assert said in msg, msg
    if broken == "module":
        assert "PYTHONPATH" in msg, msg


def test_config_paths_are_found_beside_the_deployment_file_from_any_directory(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # the shipped files once named etc/x.toml, found only from the project's root
    monkeypatch.chdir(tmp_path)
    for name in ("robot.toml", "paper.toml"):
        _, where = load_deployment(ROOT / "etc" / name)
        assert where and all(path.parent == ROOT / "etc" for path, _ in where.values()), where
    # a file naming its configs from the current directory still works there
    (tmp_path / "etc").mkdir()
    (tmp_path / "etc" / "mpi.toml").write_text((ROOT / "etc" / "mpi.toml").read_text())
    old_style = tmp_path / "deployments" / "d.toml"
    old_style.parent.mkdir()
    old_style.write_text('[[component]]\nname = "mpi"\nmodule = "mpi"\nconfig = "etc/mpi.toml"\n')
    assert load_deployment(old_style)[1]["mpi"][0] == Path("etc/mpi.toml")
    # a shipped deployment copied elsewhere (to set a robot's mounts) finds the project's configs
    copied = tmp_path / "my_robot" / "ros2_robot.toml"
    copied.parent.mkdir()
    copied.write_text((ROOT / "etc" / "ros2_robot.toml").read_text())
    _, where = load_deployment(copied)
    assert where["lidar"][0] == ROOT / "etc" / "lidar_legs.toml"
    beside = copied.parent / "lidar_legs.toml"  # one config of its own beside it wins
    beside.write_text((ROOT / "etc" / "lidar_legs.toml").read_text())
    _, where = load_deployment(copied)
    assert where["lidar"][0] == beside
    said = shipped_configs_used(where, copied)  # what `mmr launch` says of the others
    assert f"vision: the project's {ROOT / 'etc' / 'vision.toml'} (none beside {copied})" in said
    assert not any(line.startswith("lidar:") for line in said)
    shipped = ROOT / "etc" / "robot.toml"
    assert shipped_configs_used(load_deployment(shipped)[1], shipped) == []


def test_deployment_errors_name_key_and_line(tmp_path: Path, runtime_port: int) -> None:
    dep = write_deployment(tmp_path, runtime_port)
    text = dep.read_text()
    dep.write_text(text.replace('config = "relay_b.toml"', 'config = "missing.toml"'))
    with pytest.raises(ConfigError, match=r"deployment.toml:15: key 'component.1.config': .*does not exist "
                                          rf"\(looked for {tmp_path}/missing.toml, .*, "
                                          rf"{ROOT}/etc/missing.toml"):
        load_deployment(dep)
    # run from the deployment's own folder, that folder is said once, not twice
    here = os.getcwd()
    try:
        os.chdir(tmp_path)
        once = rf"\(looked for {tmp_path}/missing.toml, {ROOT}/etc/missing.toml\)"
        with pytest.raises(ConfigError, match=once):
            load_deployment(dep)
    finally:
        os.chdir(here)
    typo = 'modul = "mmr.relay"\nconfig = "relay_b'
    dep.write_text(text.replace('module = "mmr.relay"\nconfig = "relay_b', typo))
    with pytest.raises(ConfigError, match=r"deployment.toml:14: key 'component.1.modul': unknown key"):
        load_deployment(dep)
    dep.write_text(text.replace("relay_b.toml", "relay_a.toml"))
    with pytest.raises(ConfigError, match="both report on lt/status/relay_a"):
        load_deployment(dep)
    # a deployment without components, a stop timeout that never ends, an endpoint that is no locator
    dep.write_text(text[:text.index("[[component]]")])
    with pytest.raises(ConfigError, match="no \\[\\[component\\]\\] entries"):
        load_deployment(dep)
    dep.write_text(text.replace("heartbeat_timeout = 2.0", "heartbeat_timeout = 2.0\nstop_timeout = inf"))
    with pytest.raises(ConfigError, match=r"deployment\.stop_timeout"):
        load_deployment(dep)
    dep.write_text(text.replace(f"port = {runtime_port}", 'connect = ["tcp/not an endpoint"]'))
    with pytest.raises(ConfigError, match=r"transport\.connect"):
        load_deployment(dep)
    # not UTF-8: named, not a UnicodeDecodeError
    dep.write_bytes(b"\xff\xfe" + text.encode())
    with pytest.raises(ConfigError, match="not a text"):
        load_deployment(dep)


def test_an_entrys_set_of_component_decides_its_status_key(tmp_path: Path, runtime_port: int) -> None:
    from mmr.component import load_config
    from mmr.relay import RelayConfig
    from mmr.transport import TransportConfig, transport_to_env

    dep = write_deployment(tmp_path, runtime_port)
    text = dep.read_text()
    # two entries of one config, told apart by their args, as etc/ros2_robot.toml's entries are
    one = text.replace('config = "relay_b.toml"',
                       'config = "relay_a.toml"\nargs = ["--set", \'component.name="b2"\']')
    dep.write_text(one)
    _, where = load_deployment(dep)
    assert (where["a"][1].name, where["b"][1].name) == ("relay_a", "b2")
    dep.write_text(one.replace('"--set", \'component.name="b2"\'', '"--set=component.name=b2"'))
    with pytest.raises(ConfigError, match=r"component\.1\.args.*'b2' is not a TOML value"):
        load_deployment(dep)
    dep.write_text(one.replace('component.name="b2"', 'component.nam="b2"'))
    with pytest.raises(ConfigError, match=r"with the entry's --set.*component\.nam"):
        load_deployment(dep)
    # under the launcher, MMR_TRANSPORT is [transport]: a --set of it would be silently lost
    env = {"MMR_TRANSPORT": transport_to_env(TransportConfig(port=runtime_port))}
    with pytest.raises(ValueError, match="MMR_TRANSPORT"):
        load_config(tmp_path / "relay_a.toml", RelayConfig, environ=env, settings=["transport.port=17999"])


def test_mmr_launch_and_status_commands(tmp_path: Path, runtime_port: int) -> None:
    dep = write_deployment(tmp_path, runtime_port + 0)
    mmr = [sys.executable, "-m", "mmr"]
    launch = subprocess.Popen([*mmr, "launch", str(dep), "--no-table"], cwd=ROOT, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
    try:
        status = None
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            status = subprocess.run([*mmr, "status", str(dep), "--json", "--listen-time", "0.5"], cwd=ROOT,
                                    capture_output=True, text=True, timeout=30)
            if status.returncode == 0:
                break
            time.sleep(0.3)
        assert status is not None and status.returncode == 0, status.stdout + status.stderr
        rows = json.loads(status.stdout)
        assert sorted(r["name"] for r in rows) == ["a", "b"]
        assert all(r["state"] == "running" and r["status_pid"] > 0 for r in rows)
        assert all(r["pid"] == r["status_pid"] for r in rows)  # the launcher's processes, as it says
        table = subprocess.run([*mmr, "status", "--port", str(runtime_port), "--listen-time", "0.3"],
                               cwd=ROOT, capture_output=True, text=True, timeout=30)
        assert table.returncode == 0 and "relay_a" in table.stdout and "running" in table.stdout
        # a component killed and restarted: another terminal sees the restart and how it ended
        os.kill(next(r["status_pid"] for r in rows if r["name"] == "b"), signal.SIGKILL)
        deadline, b = time.monotonic() + 30, {}
        while time.monotonic() < deadline and not (b.get("restarts") == 1 and b.get("state") == "running"):
            time.sleep(0.3)
            status = subprocess.run([*mmr, "status", str(dep), "--json", "--listen-time", "0.5"], cwd=ROOT,
                                    capture_output=True, text=True, timeout=30)
            b = next(r for r in json.loads(status.stdout) if r["name"] == "b")
        assert (b["restarts"], b["last_exit"], b["state"]) == (1, "killed by signal SIGKILL", "running"), b
    finally:
        launch.send_signal(signal.SIGINT)
        out, _ = launch.communicate(timeout=30)
    assert launch.returncode == 0, out
    assert "a: started" in out and "stopped: a exited with code 0, b exited with code 0" in out, out
    # a component that failed makes the launch fail, so that a script or CI sees it (it returned 0)
    cfg = tmp_path / "relay_b.toml"
    cfg.write_text(cfg.read_text().replace('output = "b/objects"', 'outptu = "b/objects"'))
    failed = subprocess.run([*mmr, "launch", str(dep), "--no-table", "--duration", "3"], cwd=ROOT,
                            capture_output=True, text=True, timeout=60)
    assert failed.returncode == 1, failed.stderr
    said = "did not end cleanly: b (exited with code 2: its config is invalid)"
    assert said in failed.stderr, failed.stderr


def test_mmr_launch_check_runs_every_components_check(tmp_path: Path, runtime_port: int) -> None:
    dep = write_deployment(tmp_path, runtime_port)
    mmr = [sys.executable, "-m", "mmr", "launch", str(dep), "--check"]
    ok = subprocess.run(mmr, cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0 and "2 of 2 components ok" in ok.stdout, ok.stdout + ok.stderr
    cfg = tmp_path / "relay_a.toml"
    cfg.write_text(cfg.read_text().replace('input = "objects/*"', "input = 5"))
    bad = subprocess.run(mmr, cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 1, bad.stdout
    assert "FAIL  a (exit code 2)" in bad.stdout and "relay_a.toml:6: key 'relay.input'" in bad.stdout
    assert "1 of 2 components ok" in bad.stdout
    cfg.write_text(cfg.read_text().replace("heartbeat_period = 0.2", "heartbeat_period = -1"))
    dep_level = subprocess.run(mmr, cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert dep_level.returncode == 2
    assert "relay_a.toml:4: key 'component.heartbeat_period'" in dep_level.stdout
    # a module that is no component (here the standard library's `this`) exits 0 without answering
    cfg.write_text(cfg.read_text().replace("heartbeat_period = -1", "heartbeat_period = 0.2"))
    cfg.write_text(cfg.read_text().replace("input = 5", 'input = "objects/*"'))
    b_entry = 'module = "mmr.relay"\nconfig = "relay_b'
    dep.write_text(dep.read_text().replace(b_entry, b_entry.replace("mmr.relay", "this")))
    foreign = subprocess.run(mmr, cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert foreign.returncode == 1, foreign.stdout
    assert "FAIL  b (its module did not answer --check" in foreign.stdout
    # the launcher's own --port is checked before any child is started with it
    bad_port = subprocess.run([*mmr, "--port", "70000"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert bad_port.returncode == 2 and "--port: 70000 is not a port number" in bad_port.stderr
    assert "FAIL" not in bad_port.stdout


def test_components_stop_when_the_launcher_is_killed(tmp_path: Path, runtime_port: int) -> None:
    dep = write_deployment(tmp_path, runtime_port)
    launch = subprocess.Popen([sys.executable, "-m", "mmr", "launch", str(dep), "--no-table"], cwd=ROOT,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    pids: list[int] = []
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and len(pids) < 2:
            cmd = [sys.executable, "-m", "mmr", "status", str(dep), "--json", "--listen-time", "0.3"]
            st = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=30)
            pids = [r["status_pid"] for r in json.loads(st.stdout or "[]") if r["state"] == "running"]
        assert len(pids) == 2, "the components did not come up"
    finally:
        launch.kill()
        launch.wait(10)

    def alive(pid: int) -> bool:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True

    deadline = time.monotonic() + 15
    while any(alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = [p for p in pids if alive(p)]
    for p in left:
        os.kill(p, signal.SIGKILL)
    assert not left, "components outlived their launcher"
    assert "the launcher (pid" in (tmp_path / "logs" / "a.log").read_text()


def test_status_book_rates_staleness_and_restarts() -> None:
    from mmr.messages import ComponentStatus
    from mmr.status_view import StatusBook, render_table

    def beat(t: float, received: int, pid: int = 10, state: str = "running") -> ComponentStatus:
        return ComponentStatus(component="mpi", state=state, t=t, period=0.0,
                               counters={"received": received, "published": received // 2, "dropped": 1},
                               rejected={"malformed": 2}, pid=pid)

    book = StatusBook(heartbeat_timeout=0.2)
    book.update("r/status/mpi", beat(100.0, 1000))
    book.update("r/status/mpi", beat(101.0, 3000))
    v = book.view("r/status/mpi", name="mpi", pid=10)
    assert (v.rate_in, v.rate_out, v.received, v.dropped) == (2000.0, 1000.0, 3000, 1)
    assert v.state == "running" and v.rejected_by == {"malformed": 2}
    assert book.view("r/status/mpi", pid=11).state == "starting"  # a heartbeat of an earlier process
    book.update("r/status/mpi", beat(102.0, 10, pid=11))  # restarted: counters start again
    assert book.view("r/status/mpi").rate_in == 0.0
    time.sleep(0.25)
    assert book.view("r/status/mpi").state == "stale"
    assert book.view("r/status/other").state == "no heartbeat"
    from rich.console import Console

    console = Console(width=200, record=True)
    console.print(render_table([book.view("r/status/mpi", name="mpi")]))
    text = console.export_text()
    assert "mpi" in text and "stale" in text and "malformed 2" in text


def test_the_status_table_shows_components_words_as_they_are() -> None:
    from rich.console import Console

    from mmr.status_view import ComponentView, render_table

    # a rejection reason or an exit line with brackets was taken for markup: "[/]" raised MarkupError
    row = ComponentView(name="lidar", state="running", rejected=1, rejected_by={"invalid [component]": 1},
                        last_exit="exit 1: [/] [bold]not markup")
    console = Console(width=200, record=True)
    console.print(render_table([row], "t"))
    text = console.export_text()
    assert "invalid [component]" in text and "[/] [bold]not markup" in text
    # the MPI's rejections per generator say whose objects they were
    mpi = ComponentView(name="mpi", rejected=3, rejected_by={"frame": 3},
                        counters={"rejected_from_sonar": 3, "rejected_from_lidar": 0})
    console.print(render_table([mpi]))
    assert "3 (frame 3) from sonar 3" in console.export_text()
    # a step() that raises: the count of errors is in the state, not only in the log
    buggy = ComponentView(name="soundloc", state="running", counters={"errors": 22, "silent_inputs": 1})
    console.print(render_table([buggy]))
    assert "running (1 input silent) (22 errors)" in console.export_text()
