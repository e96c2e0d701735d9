"""Property-based tests of the fusion core (hypothesis), with the benchmark's plain reference
implementation of MPI.md as the oracle."""

from __future__ import annotations

import math
from types import SimpleNamespace

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from benchmarks.bench_mpi import ReferenceMPI, as_tuple
from mpi import UNKNOWN, DetectedObject, Integrator, InvalidObject, fuse_pose, wrap_angle

PROFILE = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])

ids = st.sampled_from([UNKNOWN, "ana", "bob"])
types = st.sampled_from([UNKNOWN, "person", "chair"])
confs = st.one_of(st.sampled_from([0.0, 0.3, 0.5, 0.7, 1.0]), st.floats(0.0, 1.0))
coord = st.one_of(st.sampled_from([0.0, 0.5, 1.0, -1.0]), st.floats(-3.0, 3.0))
angle = st.one_of(st.sampled_from([math.pi, -3.1, 3.1, 0.0]), st.floats(-math.pi, math.pi))
error = st.one_of(st.just(-1.0), st.just(0.0), st.sampled_from([0.25, 0.5]), st.floats(0.0, 1.5))


@st.composite
def objects(draw, t=None):
    id_ = draw(ids)
    type_ = draw(types)
    pose = [draw(coord), draw(coord), draw(coord), draw(angle), draw(angle), draw(angle)]
    err = [draw(error) for _ in range(6)]
    return DetectedObject(id_, 0.0 if id_ == UNKNOWN else draw(confs), type_,
                          0.0 if type_ == UNKNOWN else draw(confs), pose, err,
                          draw(st.floats(0.0, 5.0)) if t is None else t,
                          draw(st.sampled_from(["a", "b", ""])))


@st.composite
def streams(draw):
    """Objects in rough time order (sometimes late), with occasional ticks."""
    n = draw(st.integers(1, 30))
    t = 0.0
    out = []
    for _ in range(n):
        t += draw(st.sampled_from([0.0, 0.05, 0.1, 0.3, 0.8, 1.2]))
        if draw(st.integers(0, 9)) == 0:
            out.append(("tick", t))
        else:
            late = draw(st.sampled_from([0.0, 0.0, 0.0, 0.1, 1.5]))
            o = draw(objects(t=t - late))
            out.append(("obj", o))
            if draw(st.integers(0, 3)) == 0:  # a near-duplicate in the same perception (a second box)
                shift = draw(st.sampled_from([0.0, 0.02, 0.04, 0.06, 0.5]))
                pose = [o.pose[0] + shift, *o.pose[1:]]
                out.append(("obj", DetectedObject(o.id, o.c_id, o.type, o.c_type, pose, o.pose_err, o.t,
                                                  o.source)))
    return out


integrator_settings = st.fixed_dictionaries({
    "match": st.sampled_from(["first", "best"]),
    "merge_duplicates": st.booleans(),
    "distinct_per_perception": st.booleans(),
    "min_pose_err": st.sampled_from([0.0, 0.05]),
    "min_angle_err": st.sampled_from([0.0, 0.1]),
    "require_position": st.booleans(),
    "theta": st.sampled_from([1.0, 2.0]),
    "max_distance": st.sampled_from([math.inf, 2.0]),
    "growth_per_type": st.sampled_from([{}, {"chair": {"position": 0.1, "angle": 1.0}},
                                        {"person": {"position": 4.0}, UNKNOWN: {"position": 0.5}}]),
})


def run(m, stream):
    for kind, item in stream:
        out = m.tick(item) if kind == "tick" else m.process(item)
        yield out, m.events


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(streams(), integrator_settings)
def test_integrator_equals_the_reference_implementation(stream, kw):
    fast = Integrator(**kw)
    ref = ReferenceMPI(**kw)
    for (a, ev), (b, ref_ev) in zip(run(fast, stream), run(ref, stream), strict=True):
        assert [(e.kind, e.uid) for e in ev] == ref_ev
        assert [as_tuple(o) for o in a] == [as_tuple(o) for o in b]


@st.composite
def spread_streams(draw):
    """Many objects over a larger area, so that the grid index (more than 8 objects) is exercised."""
    n = draw(st.integers(10, 60))
    t = 0.0
    out = []
    for _ in range(n):
        t += draw(st.sampled_from([0.0, 0.02, 0.05, 0.2]))
        o = draw(objects(t=t - draw(st.sampled_from([0.0, 0.0, 0.3]))))
        s = draw(st.sampled_from([1.0, 4.0, 10.0]))
        p = list(o.pose)
        p[0] *= s
        p[1] *= s
        out.append(("obj", DetectedObject(o.id, o.c_id, o.type, o.c_type, p, o.pose_err, o.t, o.source)))
    return out


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(spread_streams(), integrator_settings, st.sampled_from([None, 0.5, 40.0]))
def test_integrator_equals_the_reference_on_spread_streams(stream, kw, theta):
    if theta is not None:
        kw = {**kw, "theta": theta}
    fast = Integrator(**kw)
    ref = ReferenceMPI(**kw)
    for (a, ev), (b, ref_ev) in zip(run(fast, stream), run(ref, stream), strict=True):
        assert [(e.kind, e.uid) for e in ev] == ref_ev
        assert [as_tuple(o) for o in a] == [as_tuple(o) for o in b]


@PROFILE
@given(streams(), integrator_settings)
def test_errors_are_never_negative_except_exactly_minus_one(stream, kw):
    for out, _ in run(Integrator(**kw), stream):
        for o in out:
            assert all(e >= 0.0 or e == -1.0 for e in o.pose_err), o
            assert all(-math.pi < a <= math.pi for a in o.pose[3:])


@PROFILE
@given(objects(), objects())
def test_fused_values_lie_between_the_inputs(a, b):
    res = fuse_pose(a.pose, a.pose_err, b.pose, b.pose_err)
    if res is None:
        return
    p, err, _ = res
    for k in range(6):
        e1, e2 = a.pose_err[k], b.pose_err[k]
        if e1 < 0 or e2 < 0:
            continue
        assert err[k] <= min(e1, e2) + 1e-12
        if k < 3:
            lo, hi = sorted((a.pose[k], b.pose[k]))
            assert lo - 1e-9 <= p[k] <= hi + 1e-9
        else:  # on the short arc from p1 towards p2
            d = wrap_angle(b.pose[k] - a.pose[k])
            moved = wrap_angle(p[k] - a.pose[k])
            assert abs(moved) <= abs(d) + 1e-9
            assert moved == 0.0 or d == 0.0 or (moved > 0) == (d > 0) or abs(moved) < 1e-9


@PROFILE
@given(objects(t=10.0), st.floats(0.0, 0.9))
def test_fusing_with_an_identical_copy_changes_nothing_but_t(o, dt):
    m = Integrator(require_position=False)
    (first,) = m.process(o)
    copy = DetectedObject(o.id, o.c_id, o.type, o.c_type, o.pose, o.pose_err, o.t + dt, o.source)
    (fused,) = m.process(copy)
    assert fused.t == o.t + dt
    assert (fused.id, fused.c_id, fused.type, fused.c_type, fused.pose, fused.pose_err, fused.uid,
            fused.sources) == (first.id, first.c_id, first.type, first.c_type, first.pose, first.pose_err,
                               first.uid, first.sources)


@PROFILE
@given(streams(), integrator_settings)
def test_the_same_input_sequence_gives_the_same_output(stream, kw):
    one = [([as_tuple(o) for o in out], list(ev)) for out, ev in run(Integrator(**kw), stream)]
    two = [([as_tuple(o) for o in out], list(ev)) for out, ev in run(Integrator(**kw), stream)]
    assert one == two


values = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-2, 2), st.just(-1.0),
                   st.booleans(), st.text(max_size=2), st.none())


@PROFILE
@given(st.one_of(ids, st.text(max_size=2), st.none()), values, st.one_of(types, st.integers()), values,
       st.lists(values, min_size=5, max_size=7) | st.tuples(*[coord] * 6) | st.tuples(*[angle] * 6),
       st.lists(values, min_size=6, max_size=6) | st.tuples(*[error] * 6), values,
       st.one_of(st.just("a"), st.integers()))
def test_the_fast_validation_path_agrees_with_the_full_checks(id_, c_id, type_, c_type, pose, err, t, src):
    from mpi.objects import _validate_full, validate

    def outcome(fn):
        try:
            return fn(id_, c_id, type_, c_type, pose, err, t, src)
        except InvalidObject as e:
            return e.field
    assert outcome(validate) == outcome(_validate_full)


bad_fields = st.sampled_from([
    {"c_id": 1.5}, {"c_type": math.nan}, {"id": ""}, {"pose": (0, 0, 0)},
    {"pose_err": (0.1, -0.2, 0, 0, 0, 0)},
    {"t": math.inf}, {"type": UNKNOWN, "c_type": 0.4}, {"pose": (0, 0, math.nan, 0, 0, 0)}, {"t": None},
])


@PROFILE
@given(streams(), bad_fields)
def test_invalid_objects_never_change_the_fused_set(stream, bad):
    m = Integrator(merge_duplicates=True)
    for _ in run(m, stream):
        pass
    before = [as_tuple(o) for o in m.objects]
    fields = dict(id="ana", c_id=0.9, type="person", c_type=0.9, pose=(0, 0, 0, 0, 0, 0),
                  pose_err=(0.5,) * 6, t=100.0, source="bad")
    fields.update(bad)
    try:
        m.process(SimpleNamespace(**fields))
    except InvalidObject:
        pass
    else:
        raise AssertionError(f"{bad} was accepted")
    assert [as_tuple(o) for o in m.objects] == before
    assert m.rejected["bad"] and m.counters["rejected"] == 1


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(streams(), integrator_settings, st.integers(2, 4))
def test_confirmation_only_hides_objects_seen_fewer_times(stream, kw, confirm_inputs):
    """Without merging, tentative objects fuse exactly as published ones do: the confirmed run's set is
    the plain run's set less the objects that have had fewer than `confirm_inputs` inputs (an object
    that an input of full confidence in C_id or C_type created or fused into is published at once)."""
    kw = {**kw, "merge_duplicates": False}
    plain = Integrator(**kw)
    confirmed = Integrator(**kw, confirm_below=1.0, confirm_inputs=confirm_inputs)
    inputs: dict[int, int] = {}
    trusted: set[int] = set()
    for kind, item in stream:
        if kind == "tick":
            a, b = plain.tick(item), confirmed.tick(item)
        else:
            try:
                a = plain.process(item)
            except InvalidObject:
                continue
            b = confirmed.process(item)
            for e in plain.events:
                if e.kind in ("created", "updated"):
                    inputs[e.uid] = inputs.get(e.uid, 0) + 1
                    if item.c_id >= 1.0 or item.c_type >= 1.0:
                        trusted.add(e.uid)
        shown = [as_tuple(o) for o in a if inputs.get(o.uid, 0) >= confirm_inputs or o.uid in trusted]
        assert [as_tuple(o) for o in b] == shown
