"""Typed attribute values as DSR types them (the type codes of DSR's JSON files).

Codes: 0 string, 1 int32, 2 float, 3 float vector, 4 bool, 5 byte vector, 6 uint32, 7 uint64,
8 double, 9 uint64 vector; newer DSR code adds 10-13, fixed float arrays of 2, 3, 4 and 6.
`check_value(code, value)` returns the value in its canonical Python form (float for 2/8, list of float
for vectors, bytes for 5, int for integers) or raises `AttrTypeError` naming what is wrong. Real DSR
files write uint64 values as strings or as numbers; `coerce_json_value` accepts both.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import Any


class AttrTypeError(ValueError):
    """An attribute value that does not match its type code, or an unknown type code."""


class AttrType(IntEnum):
    STRING = 0
    INT = 1
    FLOAT = 2
    FLOAT_VECTOR = 3
    BOOL = 4
    BYTE_VECTOR = 5
    UINT = 6
    UINT64 = 7
    DOUBLE = 8
    UINT64_VECTOR = 9
    VEC2 = 10
    VEC3 = 11
    VEC4 = 12
    VEC6 = 13


_FIXED_LEN = {AttrType.VEC2: 2, AttrType.VEC3: 3, AttrType.VEC4: 4, AttrType.VEC6: 6}
_INT_RANGE = {
    AttrType.INT: (-(2**31), 2**31 - 1),
    AttrType.UINT: (0, 2**32 - 1),
    AttrType.UINT64: (0, 2**64 - 1),
}

# Attribute names whose type DSR fixes; a value of another type for them is rejected.
KNOWN_ATTRS: dict[str, tuple[int, ...]] = {
    "rt_translation": (AttrType.FLOAT_VECTOR, AttrType.VEC3),
    "rt_rotation_euler_xyz": (AttrType.FLOAT_VECTOR, AttrType.VEC3),
    "rt_translation_velocity": (AttrType.FLOAT_VECTOR, AttrType.VEC3),
    "rt_timestamps": (AttrType.UINT64_VECTOR,),
    "parent": (AttrType.UINT64,),
    "level": (AttrType.INT,),
    "pos_x": (AttrType.FLOAT,),
    "pos_y": (AttrType.FLOAT,),
    "color": (AttrType.STRING,),
}


def type_code(code: Any) -> AttrType:
    if isinstance(code, bool) or not isinstance(code, int):
        raise AttrTypeError(f"attribute type code {code!r} is not an integer")
    try:
        return AttrType(code)
    except ValueError:
        raise AttrTypeError(f"unknown attribute type code {code} (known: 0-13)") from None


def _finite(x: Any, what: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise AttrTypeError(f"{what}: {x!r} is not a number")
    f = float(x)
    if not math.isfinite(f):
        raise AttrTypeError(f"{what}: {f} is not finite")
    return f


def _integer(x: Any, code: AttrType, what: str) -> int:
    if isinstance(x, bool) or not isinstance(x, int):
        raise AttrTypeError(f"{what}: {x!r} is not an integer")
    lo, hi = _INT_RANGE.get(code, (0, 2**64 - 1))
    if not lo <= x <= hi:
        raise AttrTypeError(f"{what}: {x} is out of range [{lo}, {hi}] of {code.name.lower()}")
    return x


def _c_string(value: Any, what: str) -> Any:
    if type(value) is not str:
        raise AttrTypeError(f"{what}: {value!r} is not a string")
    return value


def _c_bool(value: Any, what: str) -> Any:
    if type(value) is not bool:
        raise AttrTypeError(f"{what}: {value!r} is not a bool")
    return value


def _c_int(code: AttrType) -> Any:
    lo, hi = _INT_RANGE[code]

    def check(value: Any, what: str) -> Any:
        if type(value) is int and lo <= value <= hi:
            return value
        return _integer(value, code, what)
    return check


def _c_real(value: Any, what: str) -> Any:
    if type(value) is float and math.isfinite(value):
        return value
    return _finite(value, what)


def _c_bytes(value: Any, what: str) -> Any:
    if isinstance(value, (bytes, bytearray, memoryview)):
        return bytes(value)
    if isinstance(value, list) and all(isinstance(b, int) and not isinstance(b, bool) and 0 <= b <= 255
                                       for b in value):
        return bytes(value)
    raise AttrTypeError(f"{what}: {type(value).__name__} is not a byte vector")


def _c_floats(length: int | None) -> Any:
    def check(value: Any, what: str) -> Any:
        if not isinstance(value, (list, tuple)):
            raise AttrTypeError(f"{what}: {type(value).__name__} is not a vector")
        if length is not None and len(value) != length:
            raise AttrTypeError(f"{what}: {len(value)} elements, expected {length}")
        if all(type(x) is float for x in value) and all(map(math.isfinite, value)):
            return value if type(value) is list else list(value)
        return [_finite(x, what + " element") for x in value]
    return check


def _c_uints(value: Any, what: str) -> Any:
    if not isinstance(value, (list, tuple)):
        raise AttrTypeError(f"{what}: {type(value).__name__} is not a vector")
    return [_integer(x, AttrType.UINT64, what + " element") for x in value]


_CHECKS: dict[int, Any] = {
    AttrType.STRING: _c_string, AttrType.INT: _c_int(AttrType.INT), AttrType.FLOAT: _c_real,
    AttrType.FLOAT_VECTOR: _c_floats(None), AttrType.BOOL: _c_bool, AttrType.BYTE_VECTOR: _c_bytes,
    AttrType.UINT: _c_int(AttrType.UINT), AttrType.UINT64: _c_int(AttrType.UINT64), AttrType.DOUBLE: _c_real,
    AttrType.UINT64_VECTOR: _c_uints, AttrType.VEC2: _c_floats(2), AttrType.VEC3: _c_floats(3),
    AttrType.VEC4: _c_floats(4), AttrType.VEC6: _c_floats(6),
}
# plain int keys, not the AttrType members: an int code looked up among IntEnum keys is not the same
# object, so each lookup pays an __eq__ call (2.5x slower, on the hot path of Graph.apply)
_CHECKS = {int(k): v for k, v in _CHECKS.items()}
_WHAT = {int(c): f"{c.name.lower()} (type {int(c)})" for c in AttrType}


def check_value(code: int, value: Any) -> Any:
    """Validates `value` against type `code`; returns it in canonical form or raises AttrTypeError."""
    check = _CHECKS.get(code) if type(code) is int else None
    if check is None:
        type_code(code)  # raises with the reason
        check = _CHECKS[int(code)]
    return check(value, _WHAT[int(code)])


def check_attr(name: str, code: int, value: Any) -> Any:
    """check_value plus the fixed types of well-known attribute names (rt_translation, parent, ...)."""
    if not isinstance(name, str) or not name:
        raise AttrTypeError(f"attribute name {name!r} is not a non-empty string")
    allowed = KNOWN_ATTRS.get(name)
    if allowed is not None and code not in allowed:
        raise AttrTypeError(
            f"attribute {name!r}: type {code} given, DSR types it "
            f"{' or '.join(str(int(a)) for a in allowed)}")
    try:
        return check_value(code, value)
    except AttrTypeError as err:
        raise AttrTypeError(f"attribute {name!r}: {err}") from None


def infer(name: str, value: Any) -> tuple[int, Any]:
    """The (code, value) a plain Python value gets: the fixed type of a known name, else by Python type."""
    allowed = KNOWN_ATTRS.get(name)
    if allowed is not None:
        code = allowed[0]
        if code in (AttrType.FLOAT_VECTOR, AttrType.VEC3) and hasattr(value, "tolist"):
            value = value.tolist()
        return code, check_attr(name, code, value)
    if isinstance(value, bool):
        code = AttrType.BOOL
    elif isinstance(value, str):
        code = AttrType.STRING
    elif isinstance(value, int):
        code = AttrType.INT if -(2**31) <= value < 2**31 else AttrType.UINT64
    elif isinstance(value, float):
        code = AttrType.FLOAT
    elif isinstance(value, (bytes, bytearray)):
        code = AttrType.BYTE_VECTOR
    elif hasattr(value, "tolist") or isinstance(value, (list, tuple)):
        value = value.tolist() if hasattr(value, "tolist") else list(value)
        code = (AttrType.UINT64_VECTOR if value and all(isinstance(x, int) and not isinstance(x, bool)
                                                         for x in value) else AttrType.FLOAT_VECTOR)
    else:
        raise AttrTypeError(f"attribute {name!r}: no DSR type for a {type(value).__name__}")
    return int(code), check_attr(name, int(code), value)


def coerce_json_value(code: int, value: Any) -> Any:
    """A value as read from a DSR JSON file (uint64s may be strings) in canonical form."""
    c = type_code(code)
    if c in (AttrType.UINT64, AttrType.UINT, AttrType.INT) and isinstance(value, str):
        try:
            value = int(value)
        except ValueError:
            raise AttrTypeError(f"{c.name.lower()} (type {int(c)}): {value!r} is not an integer") from None
    elif c == AttrType.UINT64_VECTOR and isinstance(value, list):
        value = [int(x) if isinstance(x, str) and x.strip().lstrip("-").isdigit() else x for x in value]
    elif c in (AttrType.FLOAT, AttrType.DOUBLE) and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    return check_value(c, value)


def to_json_value(code: int, value: Any) -> Any:
    """A canonical value as DSR's JSON writes it (byte vectors as lists of ints)."""
    if code == AttrType.BYTE_VECTOR:
        return list(value)
    return value
