"""`mmr rfid calibrate`: the fit recovers the model's parameters from reads at known positions."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from components.rfid_locator.calibration import (
    CalibrationData,
    CalibrationError,
    fit,
    read_csv,
    synthesise,
    write_csv,
)
from components.rfid_locator.model import default_model

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "components" / "rfid_locator" / "examples" / "calibration_example.csv"


def mmr(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mmr", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=60)


def test_the_fit_recovers_the_parameters_within_its_standard_errors() -> None:
    truth = default_model().path_loss
    z_p0, z_n = [], []
    for seed in range(6):
        rows = synthesise(default_model(), np.random.default_rng(100 + seed))
        xy = np.array([[float(r["x_m"]), float(r["y_m"])] for r in rows])
        data = CalibrationData(xy=xy, antenna=np.array([int(r["antenna"]) for r in rows]),
                               rssi=np.array([float(r["rssi_dbm"]) for r in rows]))
        rep = fit(data, default_model())
        z_p0.append((rep.path_loss.p0_dbm - truth.p0_dbm) / rep.p0_se)
        z_n.append((rep.path_loss.exponent - truth.exponent) / rep.exponent_se)
        assert rep.path_loss.noise_db == pytest.approx(truth.noise_db, rel=0.15)
        assert rep.path_loss.shadowing_db == pytest.approx(truth.shadowing_db, abs=1.2)
    assert max(map(abs, z_p0)) < 3.0 and max(map(abs, z_n)) < 3.0, (z_p0, z_n)
    assert abs(np.mean(z_p0)) < 1.5 and abs(np.mean(z_n)) < 1.5  # the censoring bias stays small


def test_the_command_on_the_example_csv(tmp_path: Path) -> None:
    out = mmr("rfid", "calibrate", str(EXAMPLE), "--json", "-")
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    truth = default_model().path_loss
    pl, se = report["path_loss"], report["standard_errors"]
    assert abs(pl["p0_dbm"] - truth.p0_dbm) < 3 * se["p0_dbm"]
    assert abs(pl["exponent"] - truth.exponent) < 3 * se["exponent"]
    assert report["reads"] > 300 and report["groups"] == 56  # the far, wide positions get no reads
    text = mmr("rfid", "calibrate", str(EXAMPLE), "--fit-beam-width")
    assert text.returncode == 0 and "[path_loss]" in text.stdout and "beam_width" in text.stdout


def test_the_example_csv_is_what_example_csv_writes(tmp_path: Path) -> None:
    out = tmp_path / "ex.csv"
    r = mmr("rfid", "example-csv", str(out), "--seed", "1")
    assert r.returncode == 0, r.stderr
    assert out.read_text() == EXAMPLE.read_text()


@pytest.mark.parametrize(("text", "match"), [
    ("x_m,y_m,rssi_dbm\n1,0,-50\n", "missing column"),
    ("x_m,y_m,antenna,rssi_dbm\n1,0,1,abc\n", r":2: column 'rssi_dbm'"),
    ("x_m,y_m,antenna,rssi_dbm\n1,0,1,-50\n1,0,5,-50\n", r":3: antenna '5'"),
    ("x_m,y_m,antenna,rssi_dbm\n1,nan,1,-50\n", "not finite"),
    ("x_m,y_m,antenna,rssi_dbm\n", "no reads"),
    ("x_m,y_m,antenna,rssi_dbm\n1,0,1,-50\n1,0,2,500\n", r":3: column 'rssi_dbm': '500' dBm is outside"),
])
def test_bad_csvs_are_named(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(CalibrationError, match=match):
        read_csv(path, [1, 2])


def test_the_command_names_a_bad_csv(tmp_path: Path) -> None:
    path = tmp_path / "bad.csv"
    path.write_text("x_m,y_m,antenna,rssi_dbm\n1,0,1,abc\n")
    r = mmr("rfid", "calibrate", str(path))
    assert r.returncode == 2 and f"error: {path}:2: column 'rssi_dbm'" in r.stderr


def test_too_few_positions_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "few.csv"
    rows = [r for r in synthesise(default_model(), np.random.default_rng(0)) if r["x_m"] == "1.000"]
    write_csv(rows, path)
    with pytest.raises(CalibrationError, match=r"groups|same range"):
        fit(read_csv(path, [1, 2]), default_model())


def test_the_calibration_example_is_also_a_reads_recording(capsys: pytest.CaptureFixture[str]) -> None:
    # docs/rfid.md offers it to `mmr rfid locate` and `publish`: its tag is a person of etc/rfid_locator.toml
    from mmr.cli import main

    example = ROOT / "components" / "rfid_locator" / "examples" / "calibration_example.csv"
    assert main(["rfid", "locate", str(example)]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines()[1:-1] if line.strip()]
    assert len(rows) > 50 and {r[1] for r in rows} == {"Ale"}
