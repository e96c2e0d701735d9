"""`mmr experiment paper --in-process`: the simulator and the sensor components' workers in one process,
fused by the core offline. Deterministic; its --sim overrides reach the simulated sensors and its --set
overrides the sensor components' configs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mmr.cli import main
from mmr.config import ConfigError, key_values, merged
from mmr.experiment.inprocess import run_in_process
from mmr.experiment.runner import ExperimentOptions

DURATION = 8.0


def _person(result) -> dict:
    return result.evaluation.tables["person"]


@pytest.fixture(scope="module")
def default_run():
    return run_in_process(ExperimentOptions(scenario="away", duration=DURATION))


def test_the_same_configs_give_the_same_tables(default_run) -> None:
    again = run_in_process(ExperimentOptions(scenario="away", duration=DURATION))
    assert again.evaluation.to_json() == default_run.evaluation.to_json()
    person = _person(default_run)
    assert person["LIDAR"]["type_count"] > 100 and person["objDetect"]["type_count"] > 10
    assert person["Fused"]["err_mean"] < 0.15


def test_a_sim_override_reaches_the_simulated_detector(default_run) -> None:
    # boxes jittered by 40 % of their size: the object detector's person is located worse
    worse = run_in_process(ExperimentOptions(scenario="away", duration=DURATION),
                           sim={"detector": {"jitter": 0.4}})
    assert _person(worse)["objDetect"]["err_mean"] > _person(default_run)["objDetect"]["err_mean"] + 0.005
    # the LIDAR's inputs do not depend on the camera's noise
    assert _person(worse)["LIDAR"] == _person(default_run)["LIDAR"]


def test_a_component_override_reaches_that_worker_only(default_run) -> None:
    # RFID windows of 0.25 s instead of 0.5 s: about twice the estimates while the tag is in range
    faster = run_in_process(ExperimentOptions(scenario="away", duration=DURATION),
                            components={"rfid": {"window": {"window_s": 0.25}}})
    assert _person(faster)["RFID"]["type_count"] > 1.5 * _person(default_run)["RFID"]["type_count"] > 0
    assert _person(faster)["LIDAR"] == _person(default_run)["LIDAR"]
    # a typo in a component's key is the component's own config error, naming the key
    with pytest.raises(ConfigError, match="windw_s"):
        run_in_process(ExperimentOptions(scenario="away", duration=1.0),
                       components={"rfid": {"window": {"windw_s": 0.25}}})
    # an entry that does not run is named, not ignored
    with pytest.raises(ValueError, match="--set vision"):
        run_in_process(ExperimentOptions(scenario="away", duration=1.0, sensors=["lidar"]),
                       components={"vision": {"box": {"shrink": 0.1}}})


def test_a_deployment_entrys_set_args_apply_in_process_as_in_its_process(default_run, tmp_path) -> None:
    # the same deployment with the RFID entry's window set by its args, as a process would be started
    root = Path(__file__).resolve().parents[1]
    text = (root / "etc" / "paper.toml").read_text()
    entry = 'config = "rfid_locator.toml"'
    assert entry in text
    text = text.replace(entry, f'{entry}\nargs = ["--set", "window.window_s=0.25"]')
    # the simulator entry's own speed is the process's business: in process the run replaces it
    assert 'config = "sim.toml"\n' in text
    text = text.replace('config = "sim.toml"\n', 'config = "sim.toml"\nargs = ["--set", "sim.speed=2.0"]\n')
    text = text.replace('config = "', f'config = "{root}/etc/')
    (tmp_path / "paper.toml").write_text(text)
    faster = run_in_process(ExperimentOptions(scenario="away", duration=DURATION,
                                              deployment=tmp_path / "paper.toml"))
    assert _person(faster)["RFID"]["type_count"] > 1.5 * _person(default_run)["RFID"]["type_count"] > 0
    assert _person(faster)["LIDAR"] == _person(default_run)["LIDAR"]


def test_workers_get_what_their_components_subscribe_to(default_run) -> None:
    # the laser renamed: its scans go to sensors/laser/rear, which the LIDAR component does not read
    renamed = run_in_process(ExperimentOptions(scenario="away", duration=DURATION),
                             sim={"laser": {"name": "rear"}})
    assert _person(renamed)["LIDAR"]["type_count"] == 0
    assert _person(renamed)["objDetect"] == _person(default_run)["objDetect"]
    # records are stamped with simulation time, so a replay of a --record file is paced by it
    stamps = [r.log_ns for r in default_run.records]
    assert stamps == sorted(stamps) and len(set(stamps)) > 0.5 * len(stamps)  # the MPI's share its input's
    assert stamps[-1] / 1e9 == pytest.approx(DURATION, abs=0.1)


def test_an_ablation_leaves_the_sensor_out(default_run) -> None:
    lidar_only = run_in_process(ExperimentOptions(scenario="away", duration=DURATION, sensors=["lidar"]))
    person = _person(lidar_only)
    assert person["objDetect"]["type_count"] == 0 and person["RFID"]["type_count"] == 0
    assert person["LIDAR"] == _person(default_run)["LIDAR"]
    assert set(lidar_only.evaluation.extra["left_out"]) == {"objDetect", "faceRecog", "RFID"}


def test_key_values_nest_dotted_keys_and_name_bad_ones() -> None:
    assert key_values(["detector.jitter=0.2", "laser.range_noise=0.02", "seed=3"], "--sim", "x=1") == {
        "detector": {"jitter": 0.2}, "laser": {"range_noise": 0.02}, "seed": 3}
    with pytest.raises(ValueError, match=r"--sim 'detector\.jitter'"):
        key_values(["detector.jitter"], "--sim", "x=1")
    with pytest.raises(ValueError, match=r"not a TOML value.*quoted.*: 'detector\.jitter=\"abc\"'"):
        key_values(["detector.jitter=abc"], "--sim", "x=1")
    assert merged({"a": {"b": 1, "c": 2}}, {"a": {"b": 3}}) == {"a": {"b": 3, "c": 2}}


def test_the_command_runs_and_refuses_what_it_cannot_use(tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r.json"
    assert main(["experiment", "paper", "--scenario", "closer", "--duration", "4", "--in-process",
                 "--sim", "detector.jitter=0.1", "--set", "lidar.detector.min_points=4",
                 "--fusion", "confirm_inputs=2", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["tables"]["person"]["LIDAR"]["type_count"] > 40
    capsys.readouterr()
    # a typo in a simulator key is an error naming it, not ignored
    assert main(["experiment", "paper", "--duration", "2", "--in-process",
                 "--sim", "detector.jiter=0.2"]) == 2
    assert "jiter" in capsys.readouterr().err
    # what --scenario and --duration decide is not silently replaced
    assert main(["experiment", "paper", "--in-process", "--sim", "sim.scenario='closer'"]) == 2
    assert "--sim sim.scenario" in capsys.readouterr().err
    # --sim and --set change nothing in a live run, so they are refused there
    assert main(["experiment", "paper", "--sim", "detector.jitter=0.2"]) == 2
    assert "--in-process" in capsys.readouterr().err
    assert main(["experiment", "paper", "--set", "rfid.window.window_s=0.25"]) == 2
    assert "--in-process" in capsys.readouterr().err
    # --set names an entry's table and key
    assert main(["experiment", "paper", "--duration", "1", "--in-process", "--set", "rfid=1"]) == 2
    assert "ENTRY.TABLE.KEY" in capsys.readouterr().err
    assert main(["experiment", "paper", "--in-process", "--port", "7999"]) == 2
    assert "--port and --out are for a live run" in capsys.readouterr().err
    # a deployment that cannot be read is an error naming it, with a recording as without
    assert main(["experiment", "paper", "--from-recording", str(tmp_path / "r.mcap"), "--deployment",
                 str(tmp_path / "nowhere.toml")]) == 2
    assert "nowhere.toml" in capsys.readouterr().err
    # what a worker rejects is said: a --set value that makes it reject every input leaves no silent hole
    assert main(["experiment", "paper", "--duration", "2", "--in-process",
                 "--set", "lidar.laser.frame_id='elsewhere'"]) == 0
    assert "lidar rejected" in capsys.readouterr().err
