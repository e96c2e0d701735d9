"""The object O = (id, C_id, type, C_type, p, p_err, t) of MPI.md section 1, and its validation.

`DetectedObject` is what generators send; `FusedObject` is what the MPI keeps and publishes: the same
fields plus a stable `uid` and the `sources` that contributed to it. Both are immutable and are validated
when built, so a `DetectedObject` in hand is always valid.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from mpi.errors import InvalidObject

UNKNOWN = "unknown"
"""The label of an id or type that is not known; its confidence is exactly 0.0."""

TWO_PI = 2.0 * math.pi
FIELDS = ("id", "c_id", "type", "c_type", "pose", "pose_err", "t", "source")
POSE_NAMES = ("x", "y", "z", "yaw", "pitch", "roll")

Vec6 = tuple[float, float, float, float, float, float]

MAX_MAGNITUDE = 1e9
"""The largest position coordinate (m) and pose error accepted. Far beyond any map (UTM northings are
1e7 m), and small enough that the sums, products and squares of fusion stay finite: a finite 1e308 would
otherwise overflow to inf, and inf - inf to NaN, inside the fused set."""

_isfinite = math.isfinite
_remainder = math.remainder
_PI = math.pi
_set = object.__setattr__


def wrap_angle(a: float) -> float:
    """Wraps an angle in radians to (-pi, pi]."""
    a = _remainder(a, TWO_PI)
    return _PI if a <= -_PI else a


def _number(value: Any, field: str) -> float:
    if isinstance(value, (str, bytes, bool)) or value is None:
        raise InvalidObject(field, "must be a number", value)
    try:
        f = float(value)
    except (TypeError, ValueError):
        raise InvalidObject(field, "must be a number", value) from None
    if not _isfinite(f):
        raise InvalidObject(field, "must be finite", value)
    return f


def _label(value: Any, conf: Any, field: str, cfield: str) -> tuple[str, float]:
    if not isinstance(value, str) or not value:
        raise InvalidObject(field, "must be a non-empty string", value)
    c = _number(conf, cfield)
    if not 0.0 <= c <= 1.0:
        raise InvalidObject(cfield, "must lie in [0, 1]", conf)
    if value == UNKNOWN and c != 0.0:
        raise InvalidObject(cfield, f"must be exactly 0.0 when {field} is {UNKNOWN!r}", conf)
    return value, c


def _vec6(value: Any, field: str) -> list[float]:
    if type(value) is tuple or type(value) is list:  # fast path: plain finite numbers
        if len(value) == 6 and all(type(v) is float or type(v) is int for v in value):
            out = [float(v) for v in value]
            if all(map(_isfinite, out)):
                return out
    if isinstance(value, (str, bytes)) or (not isinstance(value, Sequence) and not hasattr(value, "__len__")):
        raise InvalidObject(field, "must be a sequence of 6 numbers", value)
    try:
        n = len(value)
    except TypeError:
        raise InvalidObject(field, "must be a sequence of 6 numbers", value) from None
    if n != 6:
        raise InvalidObject(field, f"must have 6 values (x, y, z, yaw, pitch, roll), not {n}", value)
    return [_number(v, f"{field}[{k}]") for k, v in enumerate(value)]


_NUM = frozenset((float, int))
_SEQ = frozenset((tuple, list))


def _validate_plain(id: Any, c_id: Any, type_: Any, c_type: Any, pose: Any, pose_err: Any, t: Any,
                    source: Any) -> tuple[str, float, str, float, Vec6, Vec6, float, str] | None:
    """The common case (plain str, float and tuple values, all valid) quickly; None sends the object to
    the full checks, which name what is wrong."""
    tp = type
    if not (tp(id) is str and tp(type_) is str and tp(source) is str and id and type_
            and tp(c_id) in _NUM and tp(c_type) in _NUM and tp(t) in _NUM
            and tp(pose) in _SEQ and tp(pose_err) in _SEQ and len(pose) == 6 and len(pose_err) == 6):
        return None
    c_id = float(c_id)
    c_type = float(c_type)
    t = float(t)
    if not (0.0 <= c_id <= 1.0 and 0.0 <= c_type <= 1.0 and _isfinite(t)):
        return None
    if (id == UNKNOWN and c_id != 0.0) or (type_ == UNKNOWN and c_type != 0.0):
        return None
    for v in pose:
        if tp(v) not in _NUM:
            return None
    for v in pose_err:
        if tp(v) not in _NUM or (v < 0.0 and v != -1.0):
            return None
    p = [float(v) for v in pose]
    e = [float(v) for v in pose_err]
    if not (all(map(_isfinite, p)) and all(map(_isfinite, e))):
        return None
    if max(abs(p[0]), abs(p[1]), abs(p[2]), *e) > MAX_MAGNITUDE:
        return None
    a, b, c = p[3], p[4], p[5]
    if not (-_PI < a <= _PI and -_PI < b <= _PI and -_PI < c <= _PI):
        return None
    return id, c_id, type_, c_type, tuple(p), tuple(e), t, source  # type: ignore[return-value]


def validate(id: Any, c_id: Any, type: Any, c_type: Any, pose: Any, pose_err: Any, t: Any,
             source: Any = "") -> tuple[str, float, str, float, Vec6, Vec6, float, str]:
    """Checks every rule of MPI.md section 1 and returns the normalised fields.

    Angles are wrapped to (-pi, pi]; sequences become tuples of floats.

    Raises:
        InvalidObject: naming the first field that breaks a rule.
    """
    fast = _validate_plain(id, c_id, type, c_type, pose, pose_err, t, source)
    if fast is not None:
        return fast
    return _validate_full(id, c_id, type, c_type, pose, pose_err, t, source)


def _validate_full(id: Any, c_id: Any, type: Any, c_type: Any, pose: Any, pose_err: Any, t: Any,
                   source: Any) -> tuple[str, float, str, float, Vec6, Vec6, float, str]:
    id, c_id = _label(id, c_id, "id", "c_id")
    type, c_type = _label(type, c_type, "type", "c_type")
    p = _vec6(pose, "pose")
    e = _vec6(pose_err, "pose_err")
    for k in range(6):
        ek = e[k]
        if ek < 0.0 and ek != -1.0:
            raise InvalidObject(f"pose_err[{k}]", "must be >= 0, or exactly -1 for an unknown coordinate",
                                pose_err[k])
        if ek > MAX_MAGNITUDE:
            raise InvalidObject(f"pose_err[{k}]", f"must be at most {MAX_MAGNITUDE:g}", pose_err[k])
    for k in range(3):
        if abs(p[k]) > MAX_MAGNITUDE:
            raise InvalidObject(f"pose[{k}]", f"must lie within +-{MAX_MAGNITUDE:g} m", pose[k])
    for k in (3, 4, 5):
        p[k] = wrap_angle(p[k])
    tf = _number(t, "t")
    if not isinstance(source, str):
        raise InvalidObject("source", "must be a string", source)
    return id, c_id, type, c_type, tuple(p), tuple(e), tf, source  # type: ignore[return-value]


class DetectedObject:
    """One detected object: the paper's O = (id, C_id, type, C_type, p, p_err, t), plus its source.

    Args:
        id: identity (a person's name, a tag's owner), or ``UNKNOWN``.
        c_id: confidence of `id`, in [0, 1]; exactly 0.0 when `id` is ``UNKNOWN``.
        type: class ("person", "chair", ...), or ``UNKNOWN``.
        c_type: confidence of `type`, in [0, 1]; exactly 0.0 when `type` is ``UNKNOWN``.
        pose: (x, y, z, yaw, pitch, roll) in the fused frame, metres and radians; angles are wrapped
            to (-pi, pi].
        pose_err: one half-width per coordinate (metres, radians), >= 0, or exactly -1 when that
            coordinate is unknown.
        t: perception time, seconds.
        source: the generator that produced it.

    Raises:
        InvalidObject: (a ValueError) naming the field and the rule it breaks.
    """

    __slots__ = FIELDS

    id: str
    c_id: float
    type: str
    c_type: float
    pose: Vec6
    pose_err: Vec6
    t: float
    source: str

    def __init__(self, id: str, c_id: float, type: str, c_type: float, pose: Sequence[float],
                 pose_err: Sequence[float], t: float, source: str = "") -> None:
        v = validate(id, c_id, type, c_type, pose, pose_err, t, source)
        _set(self, "id", v[0])
        _set(self, "c_id", v[1])
        _set(self, "type", v[2])
        _set(self, "c_type", v[3])
        _set(self, "pose", v[4])
        _set(self, "pose_err", v[5])
        _set(self, "t", v[6])
        _set(self, "source", v[7])

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"{type(self).__name__} is immutable (tried to set {name!r})")

    def __delattr__(self, name: str) -> None:
        raise AttributeError(f"{type(self).__name__} is immutable (tried to delete {name!r})")

    _names: tuple[str, ...] = FIELDS

    def _values(self) -> tuple:
        return tuple(getattr(self, name) for name in self._names)

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return self._values() == other._values()  # type: ignore[union-attr]

    def __hash__(self) -> int:
        return hash(self._values())

    def __repr__(self) -> str:
        inner = ", ".join(f"{n}={getattr(self, n)!r}" for n in self._names)
        return f"{type(self).__name__}({inner})"

    def as_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (tuples as lists), e.g. for JSON or a message."""
        out = {n: getattr(self, n) for n in self._names}
        for n in ("pose", "pose_err", "sources"):
            if n in out:
                out[n] = list(out[n])
        return out


class FusedObject(DetectedObject):
    """An object of the fused set: a `DetectedObject` with a stable `uid` and its contributing `sources`.

    `source` is the generator of the last input that updated it; `sources` lists every generator that
    contributed, in the order they first did.
    """

    __slots__ = ("sources", "uid")
    _names = (*FIELDS, "uid", "sources")

    uid: int
    sources: tuple[str, ...]

    def __init__(self, id: str, c_id: float, type: str, c_type: float, pose: Sequence[float],
                 pose_err: Sequence[float], t: float, source: str = "", *, uid: int,
                 sources: Sequence[str] = ()) -> None:
        super().__init__(id, c_id, type, c_type, pose, pose_err, t, source)
        if isinstance(uid, bool) or not isinstance(uid, int) or uid < 0:
            raise InvalidObject("uid", "must be a non-negative integer", uid)
        if isinstance(sources, str) or not all(isinstance(s, str) for s in sources):
            raise InvalidObject("sources", "must be a sequence of strings", sources)
        _set(self, "uid", uid)
        _set(self, "sources", tuple(sources))


_new = object.__new__


def make_fused(id: str, c_id: float, type: str, c_type: float, pose: Vec6, pose_err: Vec6, t: float,
               source: str, uid: int, sources: tuple[str, ...]) -> FusedObject:
    """Builds a FusedObject from values that are already valid (the MPI's own results): no checks."""
    o = _new(FusedObject)
    _set(o, "id", id)
    _set(o, "c_id", c_id)
    _set(o, "type", type)
    _set(o, "c_type", c_type)
    _set(o, "pose", pose)
    _set(o, "pose_err", pose_err)
    _set(o, "t", t)
    _set(o, "source", source)
    _set(o, "uid", uid)
    _set(o, "sources", sources)
    return o


def as_detected(obj: Any) -> DetectedObject:
    """Returns `obj` as a valid DetectedObject: itself if it already is one (they are validated when
    built), else a new one from its attributes (e.g. an `mmr.messages.ObjectMsg`), validated.

    Raises:
        InvalidObject: when a field is missing or breaks a rule.
    """
    if isinstance(obj, DetectedObject):
        return obj
    try:
        values = [getattr(obj, n) for n in FIELDS[:7]]
    except AttributeError as err:
        field = getattr(err, "name", None) or "object"
        raise InvalidObject(field, "missing field", type(obj).__name__) from None
    return DetectedObject(*values, getattr(obj, "source", ""))
