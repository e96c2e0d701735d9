"""A short run of the paper's experiment through the launched system (sim, sensor components, MPI over
Zenoh), scored against ground truth; then its recording replayed into a lone MPI gives the same output
as the fusion core fed the same inputs offline. Ports 17620-17629."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from mmr.experiment.offline import consistent, events_of, fuse_offline, load_mpi_config
from mmr.experiment.recording import Recorder, read_mcap, replay, select, write_mcap
from mmr.experiment.runner import ROOT, ExperimentOptions, ExperimentResult, available_entries, run_experiment

DURATION = 6.0


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> ExperimentResult:
    _, where, _ = available_entries(ROOT / "etc" / "paper.toml")
    if "mpi" not in where:
        pytest.skip("the MPI component is not available")
    out = tmp_path_factory.mktemp("experiment")
    return run_experiment(ExperimentOptions(scenario="away", duration=DURATION, port=17620, out_dir=out))


def _person(run: ExperimentResult) -> dict[str, dict[str, object]]:
    return run.evaluation.tables["person"]


def test_the_fused_person_exists_near_the_truth(run: ExperimentResult) -> None:
    fused = _person(run)["Fused"]
    assert fused["type_count"] > 0, run.missing
    assert fused["err_mean"] is not None and fused["err_mean"] < 0.4
    assert run.evaluation.extra["at_most_one_person"] >= 0.95


def test_fused_rate_is_about_the_sum_of_the_sensors(run: ExperimentResult) -> None:
    person = _person(run)
    sensors = sum(v["fps"] for k, v in person.items() if k != "Fused")
    assert sensors > 0
    assert person["Fused"]["fps"] >= 0.9 * sensors
    assert person["Fused"]["fps"] <= 1.05 * sensors  # one fused output per input, not more


def test_the_person_keeps_the_id_the_rfid_gave(run: ExperimentResult) -> None:
    if "RFID" in run.evaluation.extra["missing_columns"]:
        pytest.skip("no RFID component")
    assert _person(run)["RFID"]["id_count"] > 0
    assert run.evaluation.id_kept is not None and run.evaluation.id_kept >= 0.99


def test_the_chair_is_one_fused_object(run: ExperimentResult) -> None:
    if "objDetect" in run.evaluation.extra["missing_columns"]:
        pytest.skip("no object detection component: nothing sees the chair")
    chair = run.evaluation.tables["chair"]
    assert chair["Fused"]["type_count"] > 0
    assert chair["Fused"]["err_mean"] < 0.8
    assert len(run.evaluation.extra["object_uids"]["chair"]) == 1


def test_mot_metrics_are_reported(run: ExperimentResult) -> None:
    mot = run.evaluation.mot
    assert set(mot) == {"MOTA", "MOTP", "IDF1", "num_switches"}
    assert 0.0 < mot["IDF1"] <= 1.0
    assert set(run.evaluation.to_json()) == {"tables", "id_kept", "mot", "inputs"}
    from mmr import messages as m

    sent = sum(len(m.decode(r.payload, m.DetectedObjects).objects)
               for r in run.records if "/objects/" in r.key)
    assert run.evaluation.inputs == sent > 0


def test_replaying_the_objects_gives_the_same_fused_output(run: ExperimentResult, tmp_path: Path) -> None:
    from mmr.deployment import ComponentEntry, Deployment, DeploymentSection
    from mmr.launcher import Launcher
    from mmr.transport import TransportConfig

    path = tmp_path / "run.mcap"
    write_mcap(path, run.records)
    records = select(read_mcap(path), "objects")
    assert len(records) == len(select(run.records, "objects"))
    mpi_config = ROOT / "etc" / "mpi.toml"
    expected = fuse_offline(records, mpi_config)
    assert expected
    _, where, _ = available_entries(ROOT / "etc" / "paper.toml")
    dep = Deployment(deployment=DeploymentSection(name="replay", log_dir=str(tmp_path)),
                     component=[ComponentEntry(name="mpi", module="mpi", config=str(mpi_config))])
    recorder = Recorder()
    lone = (dep, {"mpi": where["mpi"]})
    with Launcher(lone, transport=TransportConfig(port=17621), log_dir=tmp_path) as la:
        assert la.wait_running(30)
        tr = la.transport
        tr.subscriber("robot/mpi/events", recorder.callback)
        pubs = {}

        def publish(key: str, payload: bytes) -> None:
            if key not in pubs:
                pubs[key] = tr.publisher(key, block=True)
            pubs[key].put(payload)

        time.sleep(0.5)
        replay(records, publish, speed=4.0)
        deadline = time.monotonic() + 10
        final = expected[-1][1:]
        while time.monotonic() < deadline and all(e[1:] != final for e in events_of(recorder.snapshot())):
            time.sleep(0.1)
    replayed = events_of(recorder.snapshot())
    assert consistent(replayed, expected) is None, consistent(replayed, expected)
    if not load_mpi_config(mpi_config).mpi.fold_updates:  # nothing folded: event for event the core's
        first_difference = next(((a, b) for a, b in zip(replayed, expected, strict=False) if a != b),
                                (len(replayed), len(expected)))
        assert replayed == expected, first_difference
    # and the live MPI saw the same inputs: about as many events (the order in which inputs of different
    # processes arrive, and so the folding within bursts, may differ)
    live = events_of(run.records)
    assert abs(len(live) - len(expected)) <= 0.05 * len(expected)


def test_a_recording_is_scored_again_with_other_fusion_settings(run: ExperimentResult, tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from mmr.cli import main

    path = tmp_path / "run.mcap"
    write_mcap(path, run.records)
    same, other = tmp_path / "same.json", tmp_path / "other.json"
    md = tmp_path / "tables.md"
    assert main(["experiment", "paper", "--scenario", "away", "--from-recording", str(path),
                 "--json", str(same), "--markdown", str(md), "--error-structure"]) == 0
    text = md.read_text()
    # --error-structure: each sensor's error as the table has it, in the JSON and printed
    structure = json.loads(same.read_text())["error_structure"]
    lidar = json.loads(same.read_text())["tables"]["person"]["LIDAR"]
    assert structure["sources"]["LIDAR"]["err_mean"] == pytest.approx(lidar["err_mean"], abs=1e-4)
    assert "how each source's position error is made" in capsys.readouterr().out
    fused_err = json.loads(same.read_text())["tables"]["person"]["Fused"]["err_mean"]
    assert "**away, person**" in text and "**away, chair**" in text
    row = next(line for line in text.splitlines() if line.startswith("| mean err (m) |"))
    assert row.rstrip(" |").endswith(f"{fused_err:.2f} / 0.08")  # the fused cell beside the paper's 0.08
    # the recorded objects through the core with the deployment's own settings: the live run's table, up
    # to the order in which inputs of different processes reached the live MPI and the recorder
    live = _person(run)["Fused"]
    again = json.loads(same.read_text())["tables"]["person"]["Fused"]
    assert abs(again["type_count"] - live["type_count"]) <= max(3, 0.05 * live["type_count"])
    assert again["err_mean"] == pytest.approx(live["err_mean"], abs=0.01)
    # forgetting after 0.05 s of growth cuts the person into many short tracks
    assert main(["experiment", "paper", "--scenario", "away", "--from-recording", str(path),
                 "--fusion", "theta=0.1", "--fusion", "confirm_below=0.0", "--json", str(other)]) == 0
    mot = json.loads(other.read_text())["mot"]
    assert mot["num_switches"] > json.loads(same.read_text())["mot"]["num_switches"]
    # an ablation of the recording: the object detector's inputs never reach the MPI
    ablation = tmp_path / "ablation.json"
    assert main(["experiment", "paper", "--scenario", "away", "--from-recording", str(path),
                 "--sensors", "lidar,rfid,faces", "--json", str(ablation)]) == 0
    person = json.loads(ablation.read_text())["tables"]["person"]
    assert person["objDetect"]["type_count"] == 0 and person["LIDAR"]["type_count"] > 0
    assert person["Fused"]["type_count"] < again["type_count"]
    capsys.readouterr()
    assert main(["experiment", "paper", "--from-recording", str(path), "--fusion", "thetta=1"]) == 2
    assert "thetta" in capsys.readouterr().err


def told_to(capsys: pytest.CaptureFixture[str]) -> str:
    """What the command said on stderr, its lines (wrapped to the terminal) joined."""
    return " ".join(capsys.readouterr().err.split())


def test_a_recording_is_scored_with_its_own_scenario_duration_and_fusion_settings(
        run: ExperimentResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    import msgspec

    from mmr import messages as m
    from mmr.cli import main
    from mmr.experiment.recording import Record

    # the same run as if its MPI had run with theta = 0.1: its heartbeats say so
    def with_theta(r: Record) -> Record:
        if not r.key.endswith("/status/mpi"):
            return r
        st = m.decode(r.payload, m.ComponentStatus)
        st = msgspec.structs.replace(st, parameters={**st.parameters, "fusion.theta": "0.1"})
        return Record(r.log_ns, r.key, m.encode(st))

    path, tuned = tmp_path / "run.mcap", tmp_path / "tuned.mcap"
    write_mcap(path, run.records)
    write_mcap(tuned, [with_theta(r) for r in run.records])
    own, told, plain = tmp_path / "own.json", tmp_path / "told.json", tmp_path / "plain.json"
    capsys.readouterr()
    assert main(["experiment", "paper", "--from-recording", str(tuned), "--json", str(own)]) == 0
    said = told_to(capsys)
    assert "settings its MPI ran with" in said and "theta=0.1 (here 2.0)" in said
    assert main(["experiment", "paper", "--from-recording", str(path), "--fusion", "theta=0.1",
                 "--json", str(told)]) == 0
    assert json.loads(own.read_text()) == json.loads(told.read_text())
    # another MPI config named: its settings, and a word that the recorded ones differ
    assert main(["experiment", "paper", "--from-recording", str(tuned), "--mpi-config",
                 str(ROOT / "etc" / "mpi.toml"), "--json", str(plain)]) == 0
    assert "the recorded MPI ran with other [fusion] settings: theta=0.1" in told_to(capsys)
    assert json.loads(plain.read_text())["mot"] != json.loads(own.read_text())["mot"]
    # the recording's scenario and duration: the sensors' rates are the live run's, to the digit
    live, again = _person(run), json.loads(plain.read_text())["tables"]["person"]
    assert again["LIDAR"]["fps"] == live["LIDAR"]["fps"]
    assert main(["experiment", "paper", "--from-recording", str(path), "--scenario", "closer"]) == 2
    assert "is a run of scenario 'away', not 'closer'" in told_to(capsys)
    # a misspelt sensor is an error, not an ablation of everything
    assert main(["experiment", "paper", "--from-recording", str(path), "--sensors", "lidr"]) == 2
    assert "unknown sensor 'lidr' (did you mean 'lidar'?)" in told_to(capsys)


def test_recordings_that_say_less_or_other_things_are_still_scored(run: ExperimentResult, tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    import json

    import msgspec

    from mmr import messages as m
    from mmr.cli import main
    from mmr.experiment.recording import Record

    def edited(r: Record, *, old: bool) -> Record | None:
        if r.key.endswith("/status/mpi") and old:  # a setting of another version of the MPI
            st = m.decode(r.payload, m.ComponentStatus)
            return Record(r.log_ns, r.key, m.encode(msgspec.structs.replace(
                st, parameters={**st.parameters, "fusion.forget_after": "3.0"})))
        if not old and (r.stamp or 0.0) > DURATION / 2 and "/status/" not in r.key:
            return None  # a run cut short halfway: everything after is missing
        if r.key.endswith("/sim/ground_truth") and old:  # recorded before the ground truth named its scenario
            gt = m.decode(r.payload, m.GroundTruth)
            return Record(r.log_ns, r.key, m.encode(msgspec.structs.replace(gt, scenario="")))
        if r.key.endswith("/objects/vision"):  # a sensor of one's own in the recording
            return Record(r.log_ns, r.key.replace("/objects/vision", "/objects/sonar"), r.payload)
        return r

    old, short = tmp_path / "old.mcap", tmp_path / "short.mcap"
    write_mcap(old, [e for r in run.records if (e := edited(r, old=True)) is not None])
    write_mcap(short, [e for r in run.records if (e := edited(r, old=False)) is not None])
    capsys.readouterr()
    assert main(["experiment", "paper", "--from-recording", str(old)]) == 2
    assert "unknown setting(s) ['forget_after']" in (said := told_to(capsys)) and "--mpi-config" in said
    assert main(["experiment", "paper", "--from-recording", str(old), "--mpi-config",
                 str(ROOT / "etc" / "mpi.toml"), "--sensors", "lidar,sonar"]) == 0
    said = told_to(capsys)
    assert "the recorded MPI settings are not readable here" in said and "carries no MPI" not in said
    assert "does not name its scenario" in said and "scored as 'away'" in said
    out = tmp_path / "short.json"
    assert main(["experiment", "paper", "--from-recording", str(short), "--json", str(out)]) == 0
    assert f"has ground truth for {DURATION / 2:.1f} s of the {DURATION:g} s asked" in told_to(capsys)
    person = json.loads(out.read_text())["tables"]["person"]
    # per covered second, not per second asked (that would halve it); the LIDAR's rate is not even over
    # a run (one run: 19.9 persons/s over the first half against 17.0 over the whole)
    assert person["LIDAR"]["fps"] == pytest.approx(_person(run)["LIDAR"]["fps"], rel=0.3)


def test_the_in_process_run_agrees_with_the_live_one(run: ExperimentResult) -> None:
    """The same workers fed the same simulated streams in one process: the live run's tables, up to what
    the running system adds (the order of arrival at the MPI, odometry arriving after a scan)."""
    from mmr.experiment.inprocess import run_in_process

    here = run_in_process(ExperimentOptions(scenario="away", duration=DURATION))
    live = _person(run)
    for source in ("LIDAR", "objDetect", "RFID", "Fused"):
        a, b = here.evaluation.tables["person"][source], live[source]
        assert abs(a["type_count"] - b["type_count"]) <= max(3, 0.05 * b["type_count"]), source
        if b["err_mean"] is not None:
            assert a["err_mean"] == pytest.approx(b["err_mean"], abs=0.01), source
    assert here.evaluation.mot["MOTA"] == pytest.approx(run.evaluation.mot["MOTA"], abs=0.05)
