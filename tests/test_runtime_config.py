"""mmr.config: TOML validated against msgspec structs, errors naming file, key and line."""

from __future__ import annotations

from pathlib import Path

import msgspec
import pytest

from mmr.component import load_config
from mmr.config import ComponentConfig, ConfigError, _name_table_keys, find_line, flatten, load
from mmr.transport import ENV_VAR, TransportConfig, transport_from_env, transport_to_env


class Legs(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    jump: float = 0.15
    sizes: list[int] = []


class Sensor(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    name: str
    rate: float


class LegsConfig(ComponentConfig):
    legs: Legs = msgspec.field(default_factory=Legs)
    sensor: list[Sensor] = msgspec.field(default_factory=list)


GOOD = """\
# a comment
[component]
name = "legs"
robot = "shelly"

[transport]
port = 17111

[legs]
jump = 0.2
sizes = [
  1,
  2,
]

[[sensor]]
name = "front"
rate = 10.0

[[sensor]]
name = "back"
rate = 5
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "legs.toml"
    path.write_text(text)
    return path


def test_good_config_loads_with_defaults(tmp_path: Path) -> None:
    cfg = load(write(tmp_path, GOOD), LegsConfig)
    assert cfg.component.name == "legs" and cfg.component.robot == "shelly"
    assert cfg.component.heartbeat_period == 1.0
    assert cfg.transport.port == 17111 and cfg.transport.listen == []
    assert cfg.legs.jump == 0.2 and cfg.legs.sizes == [1, 2]
    assert [s.name for s in cfg.sensor] == ["front", "back"] and cfg.sensor[1].rate == 5.0
    params = flatten(cfg)
    assert params["legs.jump"] == "0.2" and params["component.robot"] == "shelly"


def line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


@pytest.mark.parametrize(
    ("old", "new", "key", "needle", "reason"),
    [
        ('robot = "shelly"', 'robto = "shelly"', "component.robto", "robto", "did you mean 'robot'?"),
        ("jump = 0.2", 'jump = "far"', "legs.jump", 'jump = "far"', "expected `float`, got `str`"),
        ('name = "back"', 'nmae = "back"', "sensor.1.nmae", "nmae", "did you mean 'name'?"),
        ("rate = 5\n", 'rate = "5"\n', "sensor.1.rate", 'rate = "5"', "expected `float`"),
        ('name = "legs"\n', "", "component.name", "[component]", "missing required key"),
        ("port = 17111", "port = 0", "transport.port", "port = 0", ">= 1"),
        ("port = 17111", "port = 17111\ntsl = 1", "transport.tsl", "tsl = 1",
         "unknown key (not declared in the schema; a typo?)"),  # nothing near enough to suggest
        ("[legs]", "[legz]", "legz", "[legz]", "unknown key"),
        ('robot = "shelly"', 'robot = "a/b"', "component.robot", 'robot = "a/b"', "key segment"),
    ],
)
def test_bad_config_names_file_key_and_line(tmp_path: Path, old: str, new: str, key: str, needle: str,
                                            reason: str) -> None:
    assert old in GOOD
    text = GOOD.replace(old, new, 1)
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load(path, LegsConfig)
    err = info.value
    assert err.file == str(path)
    assert err.key == key
    assert err.line == line_of(text, needle), str(err)
    assert reason in str(err)
    assert str(err).startswith(f"{path}:{err.line}: key '{key}'")


def test_invalid_toml_and_missing_file(tmp_path: Path) -> None:
    path = write(tmp_path, GOOD.replace("jump = 0.2", "jump = = 0.2"))
    with pytest.raises(ConfigError, match=rf"{path.name}:10: .*invalid TOML"):
        load(path, LegsConfig)
    with pytest.raises(ConfigError) as info:
        load(tmp_path / "nope.toml", LegsConfig)
    assert str(info.value) == f"{tmp_path / 'nope.toml'}: cannot read: No such file or directory"


def test_a_choice_out_of_its_list_names_the_choices(tmp_path: Path) -> None:
    from mpi.component import MpiConfig

    text = (ROOT / "etc" / "mpi.toml").read_text()
    path = tmp_path / "mpi.toml"
    path.write_text(text.replace('clock = "odom"', 'clock = "odm"', 1))
    with pytest.raises(ConfigError, match=r"'mpi.clock': .*'odm'; expected one of 'inputs', 'odom', 'wall'"):
        load(path, MpiConfig)


def test_find_line_inline_tables_dotted_keys_and_strings() -> None:
    text = '[a]\nx = { y = 1, z = 2 }\nb.c = """\n[not.a.table]\nd = 1\n"""\n[e]\nf = [\n [1],\n]\ng = 1\n'
    assert find_line(text, "a.x.z") == 2  # inside an inline table: the table's line
    assert find_line(text, "a.b.c") == 3
    assert find_line(text, "a.d") == 1  # 'd = 1' sits inside a multi-line string: only [a] matches
    assert find_line(text, "e.g") == 11  # the array's continuation lines are no table headers
    assert find_line(text, "zz") == 0


def test_transport_overrides_env_then_options(tmp_path: Path) -> None:
    path = write(tmp_path, GOOD)
    env = {ENV_VAR: transport_to_env(TransportConfig(port=17112, connect=["tcp/127.0.0.1:17113"]))}
    cfg = load_config(path, LegsConfig, environ=env)
    assert cfg.transport.port == 17112 and cfg.transport.connect == ["tcp/127.0.0.1:17113"]
    cfg = load_config(path, LegsConfig, environ=env, port=17114, listen=["tcp/127.0.0.1:17115"])
    assert cfg.transport.port == 17114 and cfg.transport.listen == ["tcp/127.0.0.1:17115"]
    assert load_config(path, LegsConfig, environ={}).transport.port == 17111
    with pytest.raises(ValueError, match=f"{ENV_VAR}: .*unknown field `prot`"):
        transport_from_env({ENV_VAR: '{"prot": 1}'})


def test_shipped_runtime_configs_load() -> None:
    from mmr.deployment import load_deployment

    root = Path(__file__).resolve().parent.parent
    dep, where = load_deployment(root / "etc" / "robot.toml")
    assert [c.name for c in dep.component] == ["lidar", "vision", "faces", "rfid", "mpi", "dsr_bridge"]
    assert where["mpi"][1].name == "mpi" and dep.transport.port == 7447
    pytest.importorskip("mpi.integrator", reason="the fusion core (issue 9) is not in this tree")
    from mpi.component import MpiConfig

    cfg = load(root / "etc" / "mpi.toml", MpiConfig)
    assert cfg.fusion.merge_duplicates and cfg.fusion.min_pose_err > 0  # the remedies are on
    assert cfg.mpi.inputs == ["objects/*"] and cfg.mpi.frame == "world"


class _Override(msgspec.Struct, forbid_unknown_fields=True):
    depth: float = 0.0


class _Boxes(msgspec.Struct, forbid_unknown_fields=True):
    types: dict[str, _Override] = {}


class _WithTables(msgspec.Struct, forbid_unknown_fields=True):
    box: _Boxes = msgspec.field(default_factory=_Boxes)


@pytest.mark.parametrize(("body", "key", "line", "needle"), [
    ('[box.types.chair]\ndepth = 0.5\n[box.types.person]\ndepht = 0.3\n', "box.types.person.depht", 4,
     "unknown key"),
    ('[box.types.chair]\ndepth = "deep"\n[box.types.person]\ndepth = 0.3\n', "box.types.chair.depth", 2,
     "expected `float`"),
    ('[box]\ntypes = { table = { depth = 0.8 }, person = { dept = 1 } }\n', "box.types.person.dept", 2,
     "unknown key"),
])
def test_a_bad_key_in_a_dict_table_is_named_with_its_table_and_line(tmp_path: Path, body: str, key: str,
                                                                     line: int, needle: str) -> None:
    path = tmp_path / "v.toml"
    path.write_text(body)
    with pytest.raises(ConfigError) as info:
        load(path, _WithTables)
    assert (info.value.key, info.value.line) == (key, line), str(info.value)
    assert needle in str(info.value)


class _Inner(msgspec.Struct, forbid_unknown_fields=True):
    deep: dict[str, _Override] = {}


class _Nested(msgspec.Struct, forbid_unknown_fields=True):
    outer: dict[str, _Inner] = {}


def test_a_table_key_no_entry_reproduces_stays_unnamed() -> None:
    data = {"outer": {"a": {"deep": {"x": {"depth": 1.0}}}}}
    key = ["outer", "[...]", "deep", "[...]", "depth"]
    # an error no single entry gives (the search for the first `[...]` finds nothing): left as it is,
    # and the later `[...]` is not walked
    assert _name_table_keys(data, _Nested, key, "not this error") == key
    bad = {"outer": {"a": {"deep": {"x": {"depth": 1.0}}}, "b": {"deep": {"y": {"depth": "no"}}}}}
    with pytest.raises(msgspec.ValidationError) as info:
        msgspec.convert(bad, _Nested, strict=True)
    assert _name_table_keys(bad, _Nested, key, str(info.value)) == ["outer", "b", "deep", "y", "depth"]


ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize(("config", "schema", "old", "new", "key", "needle"), [
    # NaN loads as a float, so every numeric field took it: now it is refused wherever it stands
    ("lidar_legs.toml", "components.lidar_legs_cpp.settings:LidarLegsConfig",
     "mount = [0.0, 0.0, 0.3, 0.0]", "mount = [0.0, nan, 0.3, 0.0]", "laser.mount.1", "nan"),
    ("vision.toml", "components.vision.settings:VisionConfig",
     "shrink = 0.05", "shrink = nan", "box.shrink", "nan"),
    # a per-type override has [box]'s bounds: it once loaded and then failed on every detection
    ("vision.toml", "components.vision.settings:VisionConfig", "merge_distance = 0.15\ndepth = 0.5",
     "merge_distance = 0.15\ndepth = 0.5\nshrink = 0.7", "box.types.chair.shrink", "< 0.5"),
    # an infinite mount angle once failed later in a math domain error that named no key
    ("faces.toml", "components.vision.settings:FacesConfig", "pitch = -0.35, roll = 0.0",
     "pitch = -0.35, roll = inf", "camera.mount.roll", "<= 1000000000.0"),
    # a negative rate silently removed the laser's stream, a negative noise failed inside numpy
    ("sim.toml", "mmr.sim.config:SimConfig", "rate = 20.0            # Hz", "rate = -1.0", "laser.rate",
     "> 0"),
    ("sim.toml", "mmr.sim.config:SimConfig", "range_noise = 0.015", "range_noise = -1", "laser.range_noise",
     ">= 0"),
    ("sim.toml", "mmr.sim.config:SimConfig", "jitter = 0.04", "jitter = inf", "detector.jitter", "<="),
    # a key Zenoh refuses passed the check, and the component then failed at each start: a restart loop
    ("lidar_legs.toml", "components.lidar_legs_cpp.settings:LidarLegsConfig", 'ros2_key = ""',
     'ros2_key = "/scan"', "input.ros2_key", "the ROS topic /scan is the key scan"),
    ("mpi.toml", "mpi.component:MpiConfig", 'inputs = ["objects/*"]', 'inputs = ["objects//x"]',
     "mpi.inputs.0", "empty chunk"),
    # an infinite threshold passed the config check, and the component then failed at its start
    ("lidar_legs.toml", "components.lidar_legs_cpp.settings:LidarLegsConfig", 'model = ""',
     'model = ""\nmargin_threshold = inf', "detector.margin_threshold", "<="),
])
def test_non_finite_and_out_of_range_numbers_are_named(tmp_path: Path, config: str, schema: str, old: str,
                                                      new: str, key: str, needle: str) -> None:
    import importlib

    module, name = schema.split(":")
    cls = getattr(importlib.import_module(module), name)
    text = (ROOT / "etc" / config).read_text()
    assert old in text
    path = tmp_path / config
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError) as info:
        load(path, cls)
    assert info.value.key == key and info.value.line > 0, str(info.value)
    assert needle in str(info.value)


@pytest.mark.parametrize(("config", "schema", "old", "new", "key", "line_of"), [
    # keys of tables keyed by a type or an EPC: a typo there once loaded and was silently never used
    ("vision.toml", "components.vision.settings:VisionConfig", "[box.types.chair]", "[box.types.chiar]",
     "box.types.chiar", "[box.types.chiar]"),
    ("vision.toml", "components.vision.settings:VisionConfig", "[limits.person]", "[limits.persn]",
     "limits.persn", "[limits.persn]"),
    ("vision.toml", "components.vision.settings:VisionConfig", "default_confidence = 1.0",
     "default_confidence = 1.0\nconfidence = { persn = 0.9 }", "output.confidence.persn", "confidence = {"),
    ("rfid_locator.toml", "components.rfid_locator.settings:RfidLocatorConfig",
     '"E2801160600002084E6A4C11" = "Ale"', '"E2801160600002084E6A4C1O" = "Ale"',
     "people.E2801160600002084E6A4C1O", '"E2801160600002084E6A4C1O"'),
])
def test_a_typo_in_a_keyed_table_is_named(tmp_path: Path, config: str, schema: str, old: str, new: str,
                                          key: str, line_of: str) -> None:
    import importlib

    module, name = schema.split(":")
    cls = getattr(importlib.import_module(module), name)
    text = (ROOT / "etc" / config).read_text().replace(old, new, 1)
    path = tmp_path / config
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load(path, cls)
    line = next(i for i, t in enumerate(text.splitlines(), 1) if t.startswith(line_of))
    assert (info.value.key, info.value.line) == (key, line), str(info.value)


def test_a_file_loaded_without_overrides_is_named_alone(tmp_path: Path) -> None:
    # "(with --set lidar.* overrides)" once named a file that had none
    path = write(tmp_path, GOOD.replace('robot = "shelly"', 'robto = "shelly"'))
    with pytest.raises(ConfigError) as alone:
        load(path, LegsConfig, {}, "--set legs.* overrides")
    assert str(alone.value).startswith(f"{path}:") and "with --set" not in str(alone.value)
    with pytest.raises(ConfigError, match=r"\(with --set legs\.\* overrides\)"):
        load(path, LegsConfig, {"legs": {"jump": 0.3}}, "--set legs.* overrides")
