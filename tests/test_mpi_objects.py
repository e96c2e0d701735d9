"""The object of MPI.md section 1: construction, normalisation and strict validation."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from mpi import UNKNOWN, DetectedObject, FusedObject, Integrator, InvalidObject
from mpi.objects import as_detected, wrap_angle

GOOD = dict(id="ana", c_id=1.0, type="person", c_type=0.9, pose=(1, 2, 0, 0, 0, 0),
            pose_err=(0.1, 0.1, -1, -1, -1, -1), t=3.5, source="rfid")


def make(**changes):
    return DetectedObject(**{**GOOD, **changes})


def test_unknown_label_is_the_string_unknown():
    assert UNKNOWN == "unknown"


def test_a_valid_object_keeps_its_values_as_floats_in_tuples():
    o = make(pose=[1, 2, 0, 0.5, 0, 0], pose_err=[0.1, 0.2, 0.3, 0.4, -1, 0])
    assert o.pose == (1.0, 2.0, 0.0, 0.5, 0.0, 0.0) and isinstance(o.pose, tuple)
    assert o.pose_err == (0.1, 0.2, 0.3, 0.4, -1.0, 0.0)
    assert (o.id, o.c_id, o.type, o.c_type, o.t, o.source) == ("ana", 1.0, "person", 0.9, 3.5, "rfid")
    assert DetectedObject("a", 1, "b", 1, GOOD["pose"], GOOD["pose_err"], 0).source == ""


@pytest.mark.parametrize(("angle", "wrapped"), [
    (0.0, 0.0), (math.pi, math.pi), (-math.pi, math.pi), (1.5 * math.pi, -0.5 * math.pi),
    (-1.5 * math.pi, 0.5 * math.pi), (7.0, 7.0 - 2 * math.pi), (3 * math.pi, math.pi),
])
def test_angles_are_wrapped_to_minus_pi_exclusive_pi_inclusive(angle, wrapped):
    assert wrap_angle(angle) == pytest.approx(wrapped, abs=1e-12)
    o = make(pose=(0, 0, 0, angle, angle, angle))
    assert all(-math.pi < a <= math.pi for a in o.pose[3:])
    assert o.pose[3] == pytest.approx(wrapped, abs=1e-12)


@pytest.mark.parametrize(("changes", "field", "words"), [
    ({"id": ""}, "id", "non-empty string"),
    ({"id": 3}, "id", "non-empty string"),
    ({"type": None}, "type", "non-empty string"),
    ({"c_id": 1.5}, "c_id", "[0, 1]"),
    ({"c_id": -0.1}, "c_id", "[0, 1]"),
    ({"c_type": math.nan}, "c_type", "finite"),
    ({"c_type": "0.5"}, "c_type", "number"),
    ({"id": UNKNOWN, "c_id": 0.3}, "c_id", "exactly 0.0"),
    ({"type": UNKNOWN, "c_type": 0.1}, "c_type", "exactly 0.0"),
    ({"pose": (1, 2, 3, 4, 5)}, "pose", "6 values"),
    ({"pose": "123456"}, "pose", "sequence"),
    ({"pose": 7}, "pose", "sequence"),
    ({"pose": (1, 2, math.inf, 0, 0, 0)}, "pose[2]", "finite"),
    ({"pose": (1, 2, 0, math.nan, 0, 0)}, "pose[3]", "finite"),
    ({"pose_err": (0.1, -0.5, 0, 0, 0, 0)}, "pose_err[1]", "exactly -1"),
    ({"pose_err": (0.1, 0.1, math.inf, 0, 0, 0)}, "pose_err[2]", "finite"),
    ({"pose_err": (0.1, 0.1, 0, 0, 0, -2)}, "pose_err[5]", "exactly -1"),
    ({"pose_err": (0.1,) * 7}, "pose_err", "6 values"),
    # finite but beyond any map: their sums and products would overflow to inf and NaN inside fusion
    ({"pose": (-1e308, 0, 0, 0, 0, 0)}, "pose[0]", "within"),
    ({"pose": (0, 2e9, 0, 0, 0, 0)}, "pose[1]", "within"),
    ({"pose_err": (1e308, 1, -1, -1, -1, -1)}, "pose_err[0]", "at most"),
    ({"t": math.inf}, "t", "finite"),
    ({"t": "now"}, "t", "number"),
    ({"t": None}, "t", "number"),
    ({"source": 5}, "source", "string"),
])
def test_invalid_objects_raise_an_error_naming_field_and_rule(changes, field, words):
    with pytest.raises(InvalidObject) as info:
        make(**changes)
    err = info.value
    assert isinstance(err, ValueError)
    assert err.field == field
    assert words in str(err) and str(err).startswith(field)


def test_objects_are_immutable():
    o = make()
    with pytest.raises(AttributeError, match="immutable"):
        o.c_id = 0.0
    with pytest.raises(AttributeError):
        del o.t


def test_equality_and_fused_object_fields():
    assert make() == make() and make() != make(t=4.0)
    f = FusedObject(**GOOD, uid=7, sources=["rfid", "lidar"])
    assert f.uid == 7 and f.sources == ("rfid", "lidar") and isinstance(f, DetectedObject)
    d = f.as_dict()
    assert d["sources"] == ["rfid", "lidar"] and d["pose"] == [1.0, 2.0, 0.0, 0.0, 0.0, 0.0] and d["uid"] == 7
    with pytest.raises(InvalidObject, match="uid"):
        FusedObject(**GOOD, uid=-1)


def test_as_detected_validates_message_structs():
    from mmr.messages import ObjectMsg

    msg = ObjectMsg(id="ana", c_id=1.0, type="person", c_type=0.9, pose=(1, 2, 0, 4.0, 0, 0),
                    pose_err=(0.1, 0.1, 0.1, 0.2, -1, -1), t=2.0, source="rfid")
    o = as_detected(msg)
    assert type(o) is DetectedObject and o.pose[3] == pytest.approx(4.0 - 2 * math.pi)
    bad = ObjectMsg(id="ana", c_id=2.0, type="person", c_type=0.9, pose=(1, 2, 0, 0, 0, 0),
                    pose_err=(0.1,) * 6, t=2.0, source="rfid")
    with pytest.raises(InvalidObject, match="c_id"):
        as_detected(bad)
    with pytest.raises(InvalidObject, match="missing field"):
        as_detected(object())


def test_huge_finite_inputs_never_put_a_nan_into_the_fused_set():
    # two finite inputs at -+1e308 with an error of 1e308 once fused to x = NaN and broke every later input
    mpi = Integrator()

    def msg(x: float, e: float) -> SimpleNamespace:  # as a decoded message: validated by the MPI
        return SimpleNamespace(**{**GOOD, "pose": (x, 0, 0, 0, 0, 0), "pose_err": (e, 1, -1, -1, -1, -1)})

    for x in (-1e308, 1e308):
        with pytest.raises(InvalidObject, match="pose"):
            mpi.process(msg(x, 1e308))
    mpi.process(msg(1e8, 1e8))
    fused = mpi.process(msg(-1e8, 1e8))
    assert len(fused) == 1 and all(math.isfinite(v) for v in fused[0].pose)
    assert mpi.counters["rejected"] == 2 and mpi.rejected == {"rfid": {"pose_err": 2}}
