"""etc/rfid_locator.toml: it loads, agrees with the model the simulator uses, and typos are named."""

from __future__ import annotations

import math
from pathlib import Path

import msgspec
import pytest

from components.rfid_locator.model import default_model
from components.rfid_locator.settings import RfidLocatorConfig
from mmr.config import ConfigError, load

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "etc" / "rfid_locator.toml"


def test_the_shipped_config_is_the_simulators_reader() -> None:
    cfg = load(CONFIG, RfidLocatorConfig)
    model = default_model()  # what mmr/sim/rfid.py synthesises reads with
    assert cfg.path_loss == model.path_loss
    assert len(cfg.reader.antennas) == len(model.antennas) == 2
    for mine, sims in zip(cfg.reader.antennas, model.antennas, strict=True):
        a, b = msgspec.to_builtins(mine), msgspec.to_builtins(sims)
        assert a.keys() == b.keys() and all(math.isclose(a[k], b[k], abs_tol=1e-6) for k in a), (a, b)
    assert [math.degrees(a.yaw) for a in cfg.reader.antennas] == pytest.approx([30.0, -30.0], abs=1e-4)
    assert cfg.output.c_id == 1.0 and cfg.output.type == "person" and cfg.people


def test_a_typo_names_the_file_the_key_and_the_line(tmp_path: Path) -> None:
    text = CONFIG.read_text().replace("exponent = 2.2", "exponnent = 2.2")
    bad = tmp_path / "rfid.toml"
    bad.write_text(text)
    line = text.splitlines().index(next(t for t in text.splitlines() if t.startswith("exponnent"))) + 1
    with pytest.raises(ConfigError) as err:
        load(bad, RfidLocatorConfig)
    assert f"{bad}:{line}" in str(err.value) and "path_loss.exponnent" in str(err.value)


def test_a_wrong_type_in_an_antenna_is_named(tmp_path: Path) -> None:
    bad = tmp_path / "rfid.toml"
    bad.write_text(CONFIG.read_text().replace("id = 2", 'id = "two"'))
    with pytest.raises(ConfigError, match=r"reader\.antennas\.1\.id"):
        load(bad, RfidLocatorConfig)


@pytest.mark.parametrize(("old", "new", "key"), [
    # values that loaded and then overflowed the grid or the quadrature, naming no key
    ("range_max_m = 5.0", "range_max_m = inf", "grid.range_max_m"),
    ("range_max_m = 5.0", "range_max_m = 1e308", "grid.range_max_m"),
    ("shadowing_db = 3.0", "shadowing_db = 1e308", "path_loss.shadowing_db"),
    ("noise_db = 2.0", "noise_db = 1e308", "path_loss.noise_db"),
    ("model_error_db = 0.5", "model_error_db = 1e308", "grid.model_error_db"),
    ("range_step_m = 0.05", "range_step_m = 0.0001", "grid.range_step_m"),  # 17 million cells
    ("range_min_m = 0.2", "range_min_m = 0.0", "grid.range_min_m"),
    ("bearing_step = 0.0174533", "bearing_step = 1.0", "grid.bearing_step"),
])
def test_values_beyond_the_physics_are_named(tmp_path: Path, old: str, new: str, key: str) -> None:
    text = CONFIG.read_text()
    assert old in text
    bad = tmp_path / "rfid.toml"
    bad.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError) as err:
        load(bad, RfidLocatorConfig)
    assert err.value.key == key, str(err.value)
