"""TOML configs validated against msgspec structs, with errors naming the file, the key and the line.

A config schema is a `msgspec.Struct(kw_only=True, forbid_unknown_fields=True)` whose fields are the
file's tables; each field is documented where it is declared (units, default, why). A component's
config is a subclass of `ComponentConfig` (the common `[component]` and `[transport]` tables) that adds
its own tables:

    class LegsSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
        jump_distance: float = 0.15   # metres between consecutive points that splits a segment

    class LegsConfig(ComponentConfig):
        legs: LegsSection = LegsSection()

    cfg = mmr.config.load("etc/lidar_legs.toml", LegsConfig)

A missing key, a wrong type, a value out of its declared range (`msgspec.Meta(ge=..)`, or one of the
shared number types below: `Finite`, `Positive`, `NonNegative`, `Fraction`), NaN anywhere, or an unknown
key raises `ConfigError`, e.g. `etc/x.toml:7: key 'component.nmae': unknown key (not in ComponentSection)`.
tomllib keeps no positions, so the line is found by scanning the text for the key within its table.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Annotated, Any, TypeVar

import msgspec
import tomllib

from mmr.keys import KEY_EXPR, SEGMENT, key_problem, segment_problem
from mmr.transport import TransportConfig

T = TypeVar("T")

LARGEST = 1e9
"""The magnitude beyond which no setting (metres, seconds, hertz, pixels) is meant: it keeps infinity
out of the fields declared with the types below."""
Finite = Annotated[float, msgspec.Meta(ge=-LARGEST, le=LARGEST)]
"""A finite number, e.g. a mount's coordinate or angle."""
Positive = Annotated[float, msgspec.Meta(gt=0.0, le=LARGEST)]
"""A finite number above 0, e.g. a rate or a scale."""
NonNegative = Annotated[float, msgspec.Meta(ge=0.0, le=LARGEST)]
"""A finite number at or above 0, e.g. a noise's standard deviation."""
Fraction = Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
"""A number in [0, 1], e.g. a probability."""
KeyExpr = Annotated[str, msgspec.Meta(pattern=KEY_EXPR)]
"""A Zenoh key expression (`mmr.keys`): refused at load when Zenoh would refuse it at the first use."""
OptionalKeyExpr = Annotated[str, msgspec.Meta(pattern=f"^$|{KEY_EXPR}")]
"""A key expression, or "" for an input that is off."""
KeySegment = Annotated[str, msgspec.Meta(pattern=SEGMENT)]
"""A name that becomes one chunk of a key (letters, digits, '_', '-')."""

__all__ = [
    "ComponentConfig",
    "ComponentSection",
    "ConfigError",
    "Finite",
    "Fraction",
    "KeyExpr",
    "KeySegment",
    "NonNegative",
    "OptionalKeyExpr",
    "Positive",
    "TransportConfig",
    "find_line",
    "flatten",
    "invalid_key",
    "key_values",
    "load",
    "load_data",
    "merged",
]


class ConfigError(ValueError):
    """A config that cannot be used; `file`, `key` (dotted path) and `line` (1-based, 0 unknown)."""

    def __init__(self, file: str, key: str, line: int, reason: str) -> None:
        where = f"{file}:{line}" if line else file
        super().__init__(f"{where}: key '{key}': {reason}" if key else f"{where}: {reason}")
        self.file, self.key, self.line, self.reason = file, key, line, reason


class ComponentSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """The `[component]` table every component's config has."""

    name: str
    """The component's name: its status key is `<robot>/status/<name>`; unique within a robot."""
    robot: str = "robot"
    """The robot's name, the first segment of every key expression of this component."""
    heartbeat_period: Annotated[float, msgspec.Meta(gt=0.0, le=60.0)] = 1.0
    """Seconds between status heartbeats on `<robot>/status/<name>`."""
    queue_size: Annotated[int, msgspec.Meta(ge=1, le=10_000_000)] = 100_000
    """Bound of each subscription's inbound queue (messages); overflow is counted (see mmr.component)."""
    log_level: str = "INFO"
    """Python logging level name: DEBUG, INFO, WARNING, ERROR."""
    silent_after: Annotated[float, msgspec.Meta(ge=0.0, le=3600.0)] = 10.0
    """Seconds after the start at which an input the component expects to hear from (a sensor stream:
    a wrong key, or no publisher) is said in the log, once, and counted in `silent_inputs` (0: never)."""

    def __post_init__(self) -> None:
        for field in ("name", "robot"):
            problem = segment_problem(getattr(self, field))
            if problem:
                raise invalid_key(field, problem)
        if self.log_level.upper() not in ("DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL"):
            raise invalid_key("log_level", f"{self.log_level!r} is not DEBUG, INFO, WARNING, ERROR, CRITICAL")




class ComponentConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """Base of every component's config: `[component]` and `[transport]`; subclasses add tables."""

    component: ComponentSection
    transport: TransportConfig = msgspec.field(default_factory=TransportConfig)


# --- loading --------------------------------------------------------------------------------------


def load(path: str | Path, schema: type[T], overrides: Mapping[str, Any] | None = None,
         why: str = "") -> T:
    """Reads the TOML file at `path` and validates it against `schema`; `overrides` (nested tables, e.g.
    {"detector": {"jitter": 0.2}}) are laid over the file first, key by key, and validated with it (with
    `why`, the file's name in errors says "with <why>").

    Raises:
        ConfigError: the file is missing or unreadable, is not valid TOML, or does not fit the schema
            (unknown key, missing key, wrong type, value out of range); the message names the file,
            the dotted key and the line.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(str(path), "", 0, f"cannot read: {err.strerror or err}") from err
    except UnicodeDecodeError as err:
        raise ConfigError(str(path), "", 0, f"not a text (UTF-8) file: {err.reason} at byte {err.start}"
                          ) from err
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        m = re.search(r"line (\d+)", str(err))
        raise ConfigError(str(path), "", int(m.group(1)) if m else 0, f"invalid TOML: {err}") from err
    if overrides:
        data = merged(data, overrides)
    named = f"{path} (with {why})" if overrides and why else str(path)  # no overrides: the file alone
    return load_data(data, schema, file=named, text=text)


def merged(table: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """`table` with `overrides` laid over it, nested tables merged key by key."""
    out = dict(table)
    for k, v in overrides.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = merged(out[k], v)
        else:
            out[k] = v
    return out


def key_values(settings: Iterable[str], option: str, example: str) -> dict[str, Any]:
    """``KEY=VALUE`` strings (TOML values; a dotted KEY names a nested table: ``detector.jitter=0.2``)
    as a table; a malformed one is a ValueError naming `option`."""
    table: dict[str, Any] = {}
    for item in settings:
        key, sep, value = item.partition("=")
        parts = [k.strip() for k in key.split(".")]
        if not sep or not all(parts):
            raise ValueError(f"{option} {item!r}: expected KEY=VALUE, e.g. {example}")
        try:
            parsed = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError as err:
            bare = value.strip()
            hint = (f"; a string is quoted, and the quotes kept from the shell: '{key}=\"{bare}\"'"
                    if bare and bare[0] not in "\"'[{" else "")
            raise ValueError(f"{option} {item!r}: {value!r} is not a TOML value ({err}){hint}") from err
        where = table
        for k in parts[:-1]:
            where = where.setdefault(k, {})
            if not isinstance(where, dict):
                raise ValueError(f"{option} {item!r}: {k} is both a value and a table")
        where[parts[-1]] = parsed
    return table


def load_data(data: dict[str, Any], schema: type[T], *, file: str = "<config>", text: str = "") -> T:
    """Validates already-parsed config data against `schema` (the TOML `text`, if given, gives lines)."""
    nan = _nan_key(data)
    if nan is not None:  # TOML has a nan literal, but no setting means "not a number"
        raise ConfigError(file, ".".join(str(k) for k in nan), find_line(text, nan) if text else 0,
                          "nan is not a usable value")
    try:
        return msgspec.convert(data, schema, strict=True)
    except msgspec.ValidationError as err:
        key, reason = _explain(str(err))
        key = _name_table_keys(data, schema, key, str(err))
        if "matching regex" in reason and (_names(KEY_EXPR, reason) or _names(SEGMENT, reason)):
            value = _value_at(data, key)
            reason = key_problem(str(value)) if _names(KEY_EXPR, reason) else segment_problem(str(value))
        if reason.startswith("unknown key") and (near := _nearest_key(schema, key)):
            reason = f"unknown key (not declared in the schema; did you mean '{near}'?)"
        if reason.startswith("Invalid enum value"):
            allowed = _literal_values(schema, key)
            if allowed:
                reason = f"{reason}; expected one of {', '.join(repr(v) for v in allowed)}"
        line = find_line(text, key) if text else 0
        raise ConfigError(file, ".".join(str(k) for k in key), line, reason) from err


def _names(pattern: str, reason: str) -> bool:
    """Whether msgspec's `reason` quotes `pattern` (it prints the regex as a repr: backslashes doubled)."""
    return pattern in reason or pattern.replace("\\", "\\\\") in reason


def _value_at(data: Any, key: list[str | int]) -> Any:
    for part in key:
        try:
            data = data[part]
        except (KeyError, IndexError, TypeError):
            return None
    return data


def _type_at(schema: type, key: list[str | int]) -> Any:
    """msgspec's type info of the value at `key` (a path into `schema`), None when there is none."""
    import msgspec.inspect as mi

    t: Any = mi.type_info(schema)
    for part in key:
        if isinstance(t, mi.UnionType):  # an optional table: its struct
            t = next((u for u in t.types if isinstance(u, (mi.StructType, mi.DictType))), t)
        if isinstance(t, mi.StructType):
            t = next((f.type for f in t.fields if f.encode_name == part), None)
        elif isinstance(t, mi.DictType):
            t = t.value_type
        elif isinstance(t, (mi.ListType, mi.TupleType)) and isinstance(part, int):
            t = t.item_type if isinstance(t, mi.ListType) else t.item_types[part]
        else:
            return None
    return t


def _literal_values(schema: type, key: list[str | int]) -> tuple[Any, ...]:
    """The values a Literal field at `key` (a path into `schema`) allows; () when it is not one."""
    import msgspec.inspect as mi

    t = _type_at(schema, key)
    if isinstance(t, mi.UnionType):
        t = next((u for u in t.types if isinstance(u, mi.LiteralType)), t)
    return tuple(t.values) if isinstance(t, mi.LiteralType) else ()


def _nearest_key(schema: type, key: list[str | int]) -> str:
    """The declared key of the table at `key[:-1]` closest to the unknown `key[-1]` ("" when none is)."""
    import difflib

    import msgspec.inspect as mi

    t = _type_at(schema, key[:-1])
    if isinstance(t, mi.UnionType):
        t = next((u for u in t.types if isinstance(u, mi.StructType)), t)
    if not isinstance(t, mi.StructType):
        return ""
    close = difflib.get_close_matches(str(key[-1]), [f.encode_name for f in t.fields], n=1, cutoff=0.7)
    return close[0] if close else ""


def _nan_key(value: Any, path: tuple[str | int, ...] = ()) -> list[str | int] | None:
    """The path of the first NaN in parsed TOML data, or None."""
    if isinstance(value, float):
        return list(path) if math.isnan(value) else None
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for k, v in items:
        found = _nan_key(v, (*path, k))
        if found is not None:
            return found
    return None


def invalid_key(key: str, reason: str) -> ValueError:
    """The error a schema's `__post_init__` raises for one of its keys (dotted, from that struct's table,
    e.g. "box.types.chiar"): the ConfigError then names the key and its line, as for msgspec's own."""
    return ValueError(f"`{key}`: {reason}")


_KEYED = re.compile(r"`(?P<key>[^`]+)`: (?P<reason>.*)", re.S)
_AT = re.compile(r"^(?P<msg>.*?)(?: - at `\$(?P<path>[^`]*)`)?$", re.S)
_UNKNOWN = re.compile(r"Object contains unknown field `(?P<f>[^`]+)`")
_MISSING = re.compile(r"Object missing required field `(?P<f>[^`]+)`")


def _explain(message: str) -> tuple[list[str | int], str]:
    m = _AT.match(message)
    msg = m.group("msg") if m else message
    path = _split_path(m.group("path") or "") if m else []
    if u := _UNKNOWN.fullmatch(msg):
        return [*path, u.group("f")], "unknown key (not declared in the schema; a typo?)"
    if u := _MISSING.fullmatch(msg):
        return [*path, u.group("f")], "missing required key"
    if u := _KEYED.fullmatch(msg):
        return [*path, *_parts(u.group("key"))], u.group("reason")
    return path, msg.replace("Expected", "expected")


_TABLE_KEY = "[...]"  # msgspec's path element for a value in a dict: it does not say which key


def _split_path(path: str) -> list[str | int]:
    out: list[str | int] = []
    for name, index, any_key in re.findall(r"\.([^.\[]+)|\[(\d+)\]|(\[\.\.\.\])", path):
        out.append(_TABLE_KEY if any_key else int(index) if index else name)
    return out


def _name_table_keys(data: Any, schema: type, key: list[str | int], error: str) -> list[str | int]:
    """Replaces each `[...]` in an error's path (a value of a dict table, `[box.types.person]`) by the
    dict key whose value alone reproduces the error, so that the message and its line name it."""
    for i, part in enumerate(key):
        if part != _TABLE_KEY:
            continue
        parent: Any = data
        for p in key[:i]:
            parent = parent[p]  # the path up to here exists: msgspec walked it
        if not isinstance(parent, dict):
            break
        for name in parent:
            alone = _with_only(data, key[:i], name)
            try:
                msgspec.convert(alone, schema, strict=True)
            except msgspec.ValidationError as err:
                if str(err) == error:
                    key = [*key[:i], name, *key[i + 1:]]
                    break
        else:
            break  # no entry alone gives the error: the path below it cannot be walked
    return key


def _with_only(data: Any, path: list[str | int], name: str) -> Any:
    """A copy of `data` in which the dict at `path` keeps only its entry `name`."""
    if not path:
        return {name: data[name]}
    head, rest = path[0], path[1:]
    copy = list(data) if isinstance(data, list) else dict(data)
    copy[head] = _with_only(data[head], rest, name)  # type: ignore[index]
    return copy


# --- finding a key's line -------------------------------------------------------------------------

_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")
_PART = r"""(?:[A-Za-z0-9_\-]+|"[^"]*"|'[^']*')"""
_KEY = re.compile(rf"^\s*({_PART}(?:\s*\.\s*{_PART})*)\s*=")


def _parts(dotted: str) -> list[str]:
    return [p.strip().strip("\"'") for p in re.findall(r"""(?:"[^"]*"|'[^']*'|[^.]+)""", dotted)]


def find_line(text: str, key: list[str | int] | str) -> int:
    """The 1-based line where the dotted `key` (list items as ints) is defined in the TOML `text`.

    A key defined inside an inline table or a multi-line value gives the line of its nearest defined
    ancestor; a missing key gives the line of its table's header. 0 when nothing matches.
    """
    if isinstance(key, str):
        key = [int(p) if p.isdigit() else p for p in _parts(key)]
    target = [str(k) for k in key]
    table: list[str] = []
    counts: dict[tuple[str, ...], int] = {}
    best_line, best_len = 0, 0
    in_multiline: str | None = None
    depth = 0  # open brackets/braces of a multi-line array or table value
    for number, raw in enumerate(text.splitlines(), start=1):
        if in_multiline:
            if raw.count(in_multiline) % 2 == 1:
                in_multiline = None
            continue
        if depth > 0:
            depth += _balance(raw)
            continue
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if h := _HEADER.match(raw):
            names = _parts(h.group(2))
            if h.group(1) == "[[":
                base = tuple(names)
                index = counts.get(base, -1) + 1
                counts[base] = index
                table = [*names, str(index)]
            else:
                table = _with_indices(names, counts)
            path = table
        elif k := _KEY.match(raw):
            path = [*table, *_parts(k.group(1))]
            rest = raw[k.end():]
            for quote in ('"""', "'''"):
                if rest.count(quote) % 2 == 1:
                    in_multiline = quote
            if in_multiline is None:
                depth = max(0, _balance(rest))
        else:
            continue
        n = _common_prefix(path, target)
        if n == len(path) and n > best_len:
            best_line, best_len = number, n
            if n == len(target):
                break
    return best_line


def _balance(text: str) -> int:
    """Opened minus closed brackets and braces, outside strings and comments."""
    text = re.sub(r'"(?:[^"\\]|\\.)*"|\'[^\']*\'', "", text).split("#", 1)[0]
    return text.count("[") + text.count("{") - text.count("]") - text.count("}")


def _with_indices(names: list[str], counts: dict[tuple[str, ...], int]) -> list[str]:
    """`[a.b]` after `[[a]]` means a[last].b: insert the array indices seen so far."""
    out: list[str] = []
    for name in names:
        out.append(name)
        index = counts.get(tuple(n for n in out if not n.isdigit()))
        if index is not None:
            out.append(str(index))
    return out


def _common_prefix(a: list[str], b: list[str]) -> int:
    n = 0
    for x, y in zip(a, b, strict=False):
        if x != y:
            break
        n += 1
    return n


def flatten(value: Any, prefix: str = "") -> dict[str, str]:
    """A config struct as `{"table.key": "value"}` strings (the status query's `parameters`)."""
    out: dict[str, str] = {}
    raw = msgspec.to_builtins(value)
    stack: list[tuple[str, Any]] = [(prefix, raw)]
    while stack:
        name, v = stack.pop()
        if isinstance(v, dict):
            for k, item in v.items():
                stack.append((f"{name}.{k}" if name else str(k), item))
        else:
            out[name] = str(v)
    return dict(sorted(out.items()))
