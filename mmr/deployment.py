"""Deployment files: the components of a whole robot, each with its module and config, plus `[transport]`.

    [deployment]
    name = "robot"
    log_dir = "out/logs"

    [transport]            # replaces every component's [transport] (passed down in MMR_TRANSPORT)
    port = 7447

    [[component]]
    name = "mpi"           # the launcher's label; the status key comes from the config's [component]
    module = "mpi"         # run as: python -m mpi etc/mpi.toml
    config = "mpi.toml"    # beside this file (else in the current directory, else the project's etc/)

Relative `config` paths are taken from the deployment file's folder, else from the current directory, else
from the project's `etc/` (`config_places`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import msgspec
import tomllib

from mmr.config import (
    ComponentSection,
    ConfigError,
    KeySegment,
    Positive,
    find_line,
    key_values,
    load,
    merged,
)
from mmr.transport import TransportConfig

__all__ = ["ComponentEntry", "Deployment", "DeploymentSection", "load_deployment"]


class DeploymentSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """`[deployment]`: how the launcher runs the components."""

    name: KeySegment = "robot"
    """A label for the deployment (shown in the status table); its launcher answers `mmr status` on
    `mmr/launcher/<name>`."""
    log_dir: str = "out/logs"
    """Folder of the per-component log files `<log_dir>/<component>.log` (relative: current directory)."""
    restart: bool = True
    """Restart a component that dies (each entry may turn it off)."""
    backoff_initial: Positive = 0.5
    """Seconds before the first restart; doubles on each quick death up to `backoff_max`."""
    backoff_max: Positive = 30.0
    """The longest wait between restarts, seconds."""
    backoff_reset: Positive = 30.0
    """Seconds of running after which a death counts as the first again (backoff back to initial)."""
    stop_timeout: Positive = 10.0
    """Seconds a component has to stop after SIGTERM before it is killed (SIGKILL)."""
    heartbeat_timeout: Positive = 5.0
    """Seconds without a heartbeat after which a live process is shown as `stale`."""


class ComponentEntry(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """One `[[component]]` of a deployment."""

    name: str
    """The launcher's label for it (log file name); unique in the deployment."""
    module: str
    """The Python module run as `python -m <module> <config>`."""
    config: str
    """Its TOML config (relative: beside the deployment file, else in the current directory, else in the
    project's etc/)."""
    args: list[str] = msgspec.field(default_factory=list)
    """Extra command-line arguments after the config path."""
    env: dict[str, str] = msgspec.field(default_factory=dict)
    """Extra environment variables."""
    restart: bool = True
    """Restart it when it dies (and `[deployment] restart` is on)."""


class Deployment(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    deployment: DeploymentSection = msgspec.field(default_factory=DeploymentSection)
    transport: TransportConfig = msgspec.field(default_factory=TransportConfig)
    component: list[ComponentEntry] = msgspec.field(default_factory=list)


class _ComponentOnly(msgspec.Struct, kw_only=True):
    """A component config read only for its `[component]` table (the rest is the component's job)."""

    component: ComponentSection


PROJECT_ETC = Path(__file__).resolve().parents[1] / "etc"
"""The project's own configs: where a relative `config` found nowhere else is looked for, so that a
deployment file copied elsewhere (to set a robot's mounts and keys) still finds them."""


def config_places(config: str, deployment: Path) -> list[Path]:
    """Where a `[[component]]`'s relative `config` is looked for, in order: the deployment file's folder,
    the current directory, the project's `etc/`."""
    p = Path(config)
    places: list[Path] = []
    for place in (deployment.parent / p, p, PROJECT_ETC / p):  # once each: the cwd may be one of the others
        if all(place.absolute() != seen.absolute() for seen in places):
            places.append(place)
    return places


def config_path(config: str, deployment: Path) -> Path:
    """Where a `[[component]]`'s `config` is: an absolute path as it is; a relative one in the first of
    `config_places` that has it (so the shipped files run from anywhere, an older file naming
    `etc/x.toml` still runs from the project's root, and a copied deployment file finds the project's
    configs). The path returned may not exist."""
    p = Path(config)
    if p.is_absolute():
        return p
    places = config_places(config, deployment)
    return next((c for c in places if c.is_file()), places[0])


def load_deployment(path: str | Path) -> tuple[Deployment, dict[str, tuple[Path, ComponentSection]]]:
    """Loads a deployment file; returns it and, per entry name, its resolved config path and `[component]`.

    Raises:
        ConfigError: the file does not fit the schema, names a config that does not exist, or repeats
            a name or a status key; the message names the file, the key and the line.
    """
    path = Path(path)
    dep = load(path, Deployment)
    text = path.read_text(encoding="utf-8")
    if not dep.component:
        raise ConfigError(str(path), "component", 0, "no [[component]] entries: nothing to run")
    where: dict[str, tuple[Path, ComponentSection]] = {}
    keys: dict[str, str] = {}
    for i, entry in enumerate(dep.component):
        if entry.name in where:
            raise ConfigError(str(path), f"component.{i}.name", find_line(text, ["component", i, "name"]),
                              f"name {entry.name!r} is used twice")
        config = config_path(entry.config, path)
        if not config.is_file():
            tried = ("looked for " + ", ".join(str(c.absolute()) for c in config_places(entry.config, path))
                     if not Path(entry.config).is_absolute() else "")
            raise ConfigError(str(path), f"component.{i}.config", find_line(text, ["component", i, "config"]),
                              f"config {entry.config!r} of {entry.name!r} does not exist" +
                              (f" ({tried})" if tried else ""))
        try:
            section = entry_section(entry, config)
        except ConfigError:
            raise
        except ValueError as err:  # a malformed --set among the entry's args
            raise ConfigError(str(path), f"component.{i}.args", find_line(text, ["component", i, "args"]),
                              str(err)) from err
        key = f"{section.robot}/status/{section.name}"
        if key in keys:
            raise ConfigError(str(path), f"component.{i}.config", find_line(text, ["component", i, "config"]),
                              f"{entry.name!r} and {keys[key]!r} both report on {key}: give their "
                              f"configs different [component] names")
        keys[key] = entry.name
        where[entry.name] = (config, section)
    return dep, where


def entry_section(entry: ComponentEntry, config: Path) -> ComponentSection:
    """The `[component]` table of an entry's config, with the entry's `--set` of it laid over: it
    decides the component's status key as much as the file does.

    Raises:
        ConfigError: the config does not fit (naming the file, or "with the entry's --set").
        ValueError: a `--set` among the entry's args is not KEY=VALUE.
    """
    given = entry_settings(entry)
    own = {"component": given["component"]} if "component" in given else {}
    try:
        raw = merged(tomllib.loads(config.read_text(encoding="utf-8")), own)
        return msgspec.convert(raw, _ComponentOnly).component
    except (tomllib.TOMLDecodeError, msgspec.ValidationError, UnicodeDecodeError, OSError):
        load(config, _ComponentOnly, own, why="the entry's --set")  # the precise ConfigError
        raise


def settings_in(args: list[str]) -> list[str]:
    """The `--set` values among a component's command-line arguments (`--set X` and `--set=X`)."""
    found = []
    for i, arg in enumerate(args):
        if arg == "--set" and i + 1 < len(args):
            found.append(args[i + 1])
        elif arg.startswith("--set="):
            found.append(arg.removeprefix("--set="))
    return found


def entry_settings(entry: ComponentEntry) -> dict[str, Any]:
    """The settings an entry's `args` replace in its config (`--set`), as nested tables; a malformed one
    is a ValueError naming it. The in-process experiment lays them over the configs as the component
    does."""
    return key_values(settings_in(entry.args), f"{entry.name}: --set", 'component.name="x"')


def shipped_configs_used(where: dict[str, tuple[Path, ComponentSection]], deployment: Path) -> list[str]:
    """For a deployment file outside the project's `etc/`, a line for each entry whose config was found
    only there (a misnamed config of one's own beside the copy would otherwise go unnoticed)."""
    if deployment.resolve().parent == PROJECT_ETC:
        return []
    return [f"{name}: the project's {config} (none beside {deployment})"
            for name, (config, _section) in where.items() if config.resolve().parent == PROJECT_ETC]
