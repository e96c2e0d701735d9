"""Every rule of MPI.md with a hand-computed example: Algorithms 1 and 2, growth, forgetting, f_sort,
first and best match, uids and events, the remedies, and the settings."""

from __future__ import annotations

import math

import pytest

from mpi import (
    UNKNOWN,
    BestMatch,
    DetectedObject,
    FusionSettings,
    GrowthModel,
    Integrator,
    InvalidObject,
    InvalidSettings,
    LinearGrowth,
    NineSubsetSorter,
    SetOrderSorter,
    fuse_label,
    fuse_pose,
    load_settings,
)
from mpi.objects import make_fused

N = -1.0  # unknown coordinate
POS = (N, N, N, N, N, N)


def obj(x=0.0, err=0.3, t=0.0, id=UNKNOWN, c_id=0.0, type="person", c_type=0.5, source="s", y=0.0,
        yaw=0.0, yaw_err=N):
    return DetectedObject(id, c_id, type, c_type, (x, y, 0.0, yaw, 0.0, 0.0),
                          (err, err, N, yaw_err, N, N), t, source)


# --- Algorithm 1: label fusion (the same function serves id and type) ------------------------------

@pytest.mark.parametrize(("a", "b", "expected"), [
    (("ana", 0.6), ("ana", 0.9), ("ana", 0.9)),            # same known value: the higher confidence
    (("ana", 0.9), ("ana", 0.6), ("ana", 0.9)),
    ((UNKNOWN, 0.0), ("ana", 0.7), ("ana", 0.7)),          # first unknown: the second's
    (("ana", 0.7), (UNKNOWN, 0.0), ("ana", 0.7)),          # second unknown: the first's
    ((UNKNOWN, 0.0), (UNKNOWN, 0.0), (UNKNOWN, 0.0)),      # both unknown
    (("ana", 0.3), ("bob", 0.6), ("bob", 0.6)),            # different, sum 0.9 <= 1: the surer one
    (("ana", 0.6), ("bob", 0.3), ("ana", 0.6)),
    (("ana", 0.5), ("bob", 0.5), ("ana", 0.5)),            # sum exactly 1.0 fuses; tie keeps the candidate
    (("ana", 0.6), ("bob", 0.5), None),                    # sum 1.1 > 1: cannot fuse
    (("ana", 1.0), ("bob", 1.0), None),
])
def test_algorithm_1(a, b, expected):
    assert fuse_label(*a, *b) == expected


def test_algorithm_1_for_id_in_the_integrator():
    m = Integrator()
    m.process(obj(id="ana", c_id=0.7))
    m.process(obj(id="bob", c_id=0.4, x=0.1))          # 0.7 + 0.4 > 1: no fusion, a second object
    assert [(o.uid, o.id) for o in m.objects] == [(1, "ana"), (2, "bob")]
    m2 = Integrator()
    m2.process(obj(id="ana", c_id=0.3))
    m2.process(obj(id="bob", c_id=0.6, x=0.1))         # 0.3 + 0.6 <= 1: fuses, takes bob (0.6)
    assert [(o.uid, o.id, o.c_id) for o in m2.objects] == [(1, "bob", 0.6)]
    m2.process(obj(x=0.1))                             # unknown id fuses and keeps bob
    assert [(o.uid, o.id, o.c_id) for o in m2.objects] == [(1, "bob", 0.6)]


def test_algorithm_1_for_type_in_the_integrator():
    m = Integrator()
    m.process(obj(type="chair", c_type=0.9))
    m.process(obj(type="person", c_type=0.2, x=0.1))   # 0.9 + 0.2 > 1: a LIDAR 'person' at a chair leg
    assert [(o.uid, o.type) for o in m.objects] == [(1, "chair"), (2, "person")]
    m2 = Integrator()
    m2.process(obj(type="chair", c_type=0.4))
    m2.process(obj(type="table", c_type=0.5, x=0.1))   # sum 0.9: fuses, table wins
    assert [(o.type, o.c_type) for o in m2.objects] == [("table", 0.5)]
    m2.process(obj(type=UNKNOWN, c_type=0.0, x=0.1))
    assert [(o.type, o.c_type) for o in m2.objects] == [("table", 0.5)]


# --- Algorithm 2: pose fusion -------------------------------------------------------------------

def pose1(v, e, k=0):
    """A 6-pose and error with coordinate k set, x known (e=0.5 at 0) when k is an angle."""
    p = [0.0] * 6
    err = [N] * 6
    p[k] = v
    err[k] = e
    if k >= 3:
        err[0] = 0.5
    return tuple(p), tuple(err)


def fp(a, b, k=0, **kw):
    return fuse_pose(*pose1(*a, k), *pose1(*b, k), **kw)


def test_both_known_overlapping():
    p, e, dist = fp((0.0, 1.0), (1.5, 1.0))
    # d = 1.5, e = 2: p = 0 + 1.5 * 1 / 2 = 0.75, err = min(1 - 0.75, 1 - 0.75) = 0.25
    assert p[0] == pytest.approx(0.75) and e[0] == pytest.approx(0.25)
    assert dist == pytest.approx((1.5 / 2.0) ** 2)
    p, e, _ = fp((0.0, 0.5), (1.0, 1.5))
    # d = 1, e = 2: p = 0 + 1 * 0.5 / 2 = 0.25, err = min(0.5 - 0.25, 1.5 - 0.75) = 0.25
    assert p[0] == pytest.approx(0.25) and e[0] == pytest.approx(0.25)
    # unknown coordinates stay unknown
    assert e[1:] == (N, N, N, N, N)


def test_touching_boxes_fuse_into_a_point_and_apart_boxes_do_not():
    p, e, _ = fp((0.0, 0.5), (1.0, 0.5))  # |d| = e exactly
    assert p[0] == pytest.approx(0.5) and e[0] == 0.0
    assert fp((0.0, 0.5), (1.0 + 1e-9, 0.5)) is None
    assert fp((0.0, 0.5), (-1.0 - 1e-9, 0.5)) is None


def test_zero_errors():
    p, e, dist = fp((3.0, 0.0), (3.0, 0.0))  # e = 0 and d = 0: p1, err 0
    assert p[0] == 3.0 and e[0] == 0.0 and dist == 0.0
    assert fp((3.0, 0.0), (3.001, 0.0)) is None


def test_one_known_takes_its_value_and_none_known_gives_minus_one():
    pa = (1.0, 2.0, 3.0, 0.0, 0.0, 0.0)
    pb = (1.1, 9.0, 7.0, 0.0, 0.0, 0.0)
    p, e, _ = fuse_pose(pa, (0.5, 0.4, N, N, N, N), pb, (0.5, N, 0.2, N, N, N))
    assert p[1] == 2.0 and e[1] == 0.4       # only the first knows y
    assert p[2] == 7.0 and e[2] == 0.2       # only the second knows z
    assert e[3:] == (N, N, N)                # neither knows the angles


def test_angle_fusion_takes_the_short_arc_across_pi():
    # yaw 3.0 +- 0.3 and -3.1 +- 0.1: d = -6.1 + 2 pi = 0.18319, e = 0.4
    p, e, _ = fp((3.0, 0.3), (-3.1, 0.1), k=3)
    d = -6.1 + 2 * math.pi
    assert p[3] == pytest.approx(3.0 + d * 0.3 / 0.4)
    assert e[3] == pytest.approx(min(0.3 - d * 0.3 / 0.4, 0.1 - d * 0.1 / 0.4))
    # 3.1 +- 0.3 and -3.1 +- 0.1: the fused yaw passes pi and wraps to the negative side
    p, e, _ = fp((3.1, 0.3), (-3.1, 0.1), k=3)
    d = 2 * math.pi - 6.2
    assert p[3] == pytest.approx(3.1 + d * 0.75 - 2 * math.pi)
    assert -math.pi < p[3] < -3.1
    # 0.2 >= 0.183 overlaps on the short arc (plain subtraction would see 6.1 rad); 0.1 does not
    assert fp((3.0, 0.1), (-3.1, 0.1), k=3) is not None
    assert fp((3.0, 0.05), (-3.1, 0.05), k=3) is None


def test_angle_arcs_of_pi_or_more_always_overlap():
    p, e, _ = fp((0.0, 2.0), (3.0, 1.5), k=4)  # e = 3.5 >= pi
    assert p[4] == pytest.approx(3.0 * 2.0 / 3.5) and e[4] >= 0.0
    assert fp((0.5, 1.6), (-2.6, 1.6), k=5) is not None  # d wraps to 3.1 - 2 pi... |d| <= pi <= e


def test_a_pose_without_a_common_position_coordinate_does_not_fuse_unless_configured():
    pa, ea = (0.0,) * 6, (0.5, 0.5, N, N, N, N)
    pb, eb = (9.0,) * 6, (N, N, 0.5, N, N, N)
    assert fuse_pose(pa, ea, pb, eb) is None
    p, e, _ = fuse_pose(pa, ea, pb, eb, require_position=False)
    assert p[:3] == (0.0, 0.0, 9.0) and e[:3] == (0.5, 0.5, 0.5)
    m = Integrator(require_position=False)
    m.process(obj(x=0.0))
    m.process(DetectedObject(UNKNOWN, 0.0, "person", 0.5, (50, 50, 0, 0, 0, 0), POS, 0.0, "x"))
    assert len(m) == 1
    assert len(Integrator().process(obj(x=0.0))) == 1


# --- growth of the older object -------------------------------------------------------------------

def test_the_older_candidate_grows_before_fusion():
    m = Integrator()
    m.process(obj(x=0.0, err=0.1, t=0.0))
    # without growth e = 0.2 < d = 0.6; with it the candidate's error is 0.1 + 2 m/s * 0.25 s = 0.6
    (f,) = m.process(obj(x=0.6, err=0.1, t=0.25))
    assert f.uid == 1 and f.t == 0.25
    assert f.pose[0] == pytest.approx(0.6 * 0.6 / 0.7)
    assert f.pose_err[0] == pytest.approx(min(0.6 - 0.6 * 0.6 / 0.7, 0.1 - 0.6 * 0.1 / 0.7))
    # with the paper's product reading (0.1 * 0.5 = 0.05) these would not have fused
    m2 = Integrator(growth_position=0.0)
    m2.process(obj(x=0.0, err=0.1, t=0.0))
    assert len(m2.process(obj(x=0.6, err=0.1, t=0.25))) == 2


def test_an_older_input_grows_and_the_fused_time_is_the_newest():
    m = Integrator()
    m.process(obj(x=0.0, err=0.1, t=1.0))
    (f,) = m.process(obj(x=0.6, err=0.1, t=0.75))  # the input is older: its error becomes 0.6
    assert f.t == 1.0
    assert f.pose[0] == pytest.approx(0.0 + 0.6 * 0.1 / 0.7)
    assert f.pose_err[0] == pytest.approx(min(0.1 - 0.6 * 0.1 / 0.7, 0.6 - 0.6 * 0.6 / 0.7))


def test_growth_rates_per_type_and_for_angles():
    m = Integrator(growth_per_type={"chair": {"position": 0.1, "angle": 0.2}})
    m.process(obj(x=0.0, err=0.1, t=0.0, type="chair", yaw=0.0, yaw_err=0.1))
    # after 1 s a person would grow by 2 m, a chair by 0.1 m: 0.2 + 0.1 = 0.3 < 0.4 does not fuse
    assert len(m.process(obj(x=0.4, err=0.1, t=1.0, type="chair", yaw=0.0, yaw_err=0.1))) == 2
    (f,) = Integrator().process(obj(x=0.0, yaw=3.0, yaw_err=0.1))
    m3 = Integrator()
    m3.process(obj(x=0.0, yaw=3.0, yaw_err=0.1, t=0.0))
    # yaw grows by 2 pi rad/s * 0.1 s; 0.1 + 0.628 + 0.1 >= |d| = 0.8
    (f,) = m3.process(obj(x=0.0, yaw=2.2, yaw_err=0.1, t=0.1))
    e1 = 0.1 + 2 * math.pi * 0.1
    assert f.pose[3] == pytest.approx(3.0 - 0.8 * e1 / (e1 + 0.1))
    g = LinearGrowth(2.0, 1.0, {"chair": (0.5, 0.25)})
    assert g.increment("chair", 2.0) == (1.0, 1.0, 1.0, 0.5, 0.5, 0.5)
    assert g.increment("person", 1.0) == (2.0, 2.0, 2.0, 1.0, 1.0, 1.0)
    assert g.horizon("chair", 2.0) == pytest.approx(4.0) and g.forget_measure("chair", 4.0) <= 2.0


# --- forgetting ---------------------------------------------------------------------------------

def test_an_input_older_than_theta_allows_is_dropped():
    m = Integrator()
    m.process(obj(x=0.0, t=10.0))
    assert len(m.process(obj(x=5.0, t=8.9))) == 1          # f_u(1.1 s) = 2.2 m > 2: dropped
    assert m.events == [] and m.counters["dropped_old"] == 1
    assert len(m.process(obj(x=5.0, t=9.1))) == 2          # f_u(0.9 s) = 1.8 m: kept, a new object
    assert m.events[0].kind == "created"


def test_an_old_input_into_a_set_emptied_by_forgetting_is_kept():
    m = Integrator()
    m.process(obj(t=5.0))
    m.tick(7.0)                                              # empties the set
    assert len(m.process(obj(t=3.0))) == 1                   # nothing newer is left to compare with


def test_a_far_future_stamp_locks_the_paper_out_and_max_future_keeps_it_out():
    # the paper (max_future inf): one input stamped 1e12 makes every later one "too old", for good
    paper = Integrator()
    paper.process(obj(t=1e12))
    paper.tick(10.0)
    paper.process(obj(x=1.0, t=10.0))
    assert paper.counters["dropped_old"] == 1 and [o.t for o in paper.objects] == [1e12]
    # max_future: once there is a clock, an input that far ahead of it is invalid ...
    m = Integrator(max_future=5.0)
    m.tick(10.0)
    with pytest.raises(InvalidObject, match="after the clock"):
        m.process(obj(t=1e12, source="broken"))
    assert m.rejected == {"broken": {"t": 1}}
    assert len(m.process(obj(t=14.9))) == 1  # within 5 s of the clock: a sensor ahead of odometry
    # ... and one that came before the first tick is forgotten by it, so the stream goes on
    late = Integrator(max_future=5.0)
    late.process(obj(x=3.0, t=1e12))
    late.tick(10.0)
    assert [(e.kind, e.reason) for e in late.events] == [("removed", "forgotten")]
    assert len(late.process(obj(t=10.0))) == 1 and late.counters["dropped_old"] == 0


def test_stale_objects_are_removed_before_fusion():
    m = Integrator()
    m.process(obj(x=0.0, t=0.0))
    m.process(obj(x=9.0, t=0.99))                            # f_u(0.99) = 1.98 m: kept
    assert [o.uid for o in m.objects] == [1, 2]
    m.process(obj(x=0.0, t=1.01))                            # f_u(1.01) = 2.02 m > 2: uid 1 goes
    assert [(e.kind, e.uid) for e in m.events] == [("removed", 1), ("created", 3)]
    assert m.events[0].reason == "forgotten" and m.counters["forgotten"] == 1
    assert [o.uid for o in m.objects] == [2, 3]


def test_forgetting_uses_the_type_rate_and_theta():
    m = Integrator(theta=1.0, growth_per_type={"chair": {"position": 0.1}})
    m.process(obj(x=0.0, t=0.0, type="chair"))
    m.process(obj(x=9.0, t=9.9, type="table"))               # chair: 0.1 * 9.9 = 0.99 <= 1
    assert [o.type for o in m.objects] == ["chair", "table"]
    m.tick(10.1)                                              # chair: 1.01 > 1; table: 2 * 0.2 = 0.4
    assert [o.type for o in m.objects] == ["table"]
    m.tick(10.41)                                             # table: 2 * 0.51 = 1.02 > 1
    assert m.objects == [] and [e.kind for e in m.events] == ["removed"]


def test_tick_forgets_without_input():
    m = Integrator()
    m.process(obj(t=0.0))
    assert len(m.tick(0.9)) == 1 and m.events == []
    assert m.tick(1.1) == [] and [(e.kind, e.uid) for e in m.events] == [("removed", 1)]
    with pytest.raises(ValueError, match="finite"):
        m.tick(math.nan)


# --- f_sort ----------------------------------------------------------------------------------

def fused(uid, type, id):
    return make_fused(id, 0.0 if id == UNKNOWN else 0.5, type, 0.0 if type == UNKNOWN else 0.5,
                      (0.0,) * 6, (0.5, 0.5, N, N, N, N), 0.0, "s", uid, ("s",))


def test_f_sort_orders_the_nine_subsets_type_major():
    # uids scrambled against the classes; two objects in (tR, iO) and two in (tO, iO)
    labels = {1: ("chair", "bob"), 2: (UNKNOWN, UNKNOWN), 3: ("person", "bob"), 4: ("chair", "ana"),
              5: ("person", UNKNOWN), 6: (UNKNOWN, "ana"), 7: ("table", "carl"), 8: ("person", "ana"),
              9: (UNKNOWN, "bob"), 10: ("chair", UNKNOWN), 11: ("person", "carl")}
    objs = [fused(uid, *tl) for uid, tl in labels.items()]
    r = obj(id="ana", c_id=0.5, type="person")
    groups = [[o.uid for o in g] for g in NineSubsetSorter().groups(r, objs)]
    #          tR,iR  tR,iU  tR,iO     tU,iR  tU,iU  tU,iO  tO,iR  tO,iU  tO,iO
    assert groups == [[8], [5], [3, 11], [6], [2], [9], [4], [10], [1, 7]]


def test_f_sort_with_an_unknown_input_label_has_no_class_r():
    labels = {1: ("person", "bob"), 2: (UNKNOWN, UNKNOWN), 3: ("person", UNKNOWN), 4: ("chair", UNKNOWN),
              5: (UNKNOWN, "ana")}
    objs = [fused(uid, *tl) for uid, tl in labels.items()]
    r = obj(id=UNKNOWN, type=UNKNOWN, c_type=0.0)
    groups = [[o.uid for o in g] for g in NineSubsetSorter().groups(r, objs)]
    # (tU,iU) (tU,iO) (tO,iU) (tO,iO): unknown-valued objects are in U, every known value is O
    assert groups == [[2], [5], [3, 4], [1]]
    r2 = obj(id=UNKNOWN, type="person")
    assert [[o.uid for o in g] for g in NineSubsetSorter().groups(r2, objs)] == [[3], [1], [2], [5], [4]]
    assert [[o.uid for o in g] for g in SetOrderSorter().groups(r2, objs)] == [[1, 2, 3, 4, 5]]


def test_f_sort_decides_which_object_the_input_fuses_with():
    m = Integrator()
    m.process(obj(x=0.0, t=0.0, type="chair", c_type=0.5))    # uid 1
    m.process(obj(x=0.1, t=0.0, type="person", c_type=0.6))   # uid 2: 0.5 + 0.6 > 1, a new object
    m.process(obj(x=0.05, t=0.0, type="chair", c_type=0.5))   # fuses with the chair, not the person
    assert [(e.kind, e.uid) for e in m.events] == [("updated", 1)]
    m.process(obj(x=0.05, t=0.0, type=UNKNOWN, c_type=0.0))   # both fusable: set order (oldest)
    assert [(e.kind, e.uid) for e in m.events] == [("updated", 1)]


# --- first vs best match ------------------------------------------------------------------------

def test_first_match_takes_the_first_and_best_the_closest_in_the_first_class():
    def setup(**kw):
        m = Integrator(**kw)
        m.process(obj(x=0.0, err=0.3))     # uid 1
        m.process(obj(x=1.0, err=0.3))     # uid 2 (d = 1 > 0.6)
        return m
    r = obj(x=0.75, err=0.5)               # fusable with both; normalised distances 0.879 and 0.098
    first = setup()
    first.process(r)
    assert [(e.kind, e.uid) for e in first.events] == [("updated", 1)]
    best = setup(match="best")
    best.process(r)
    assert [(e.kind, e.uid) for e in best.events] == [("updated", 2)]
    assert best.get(2).pose[0] == pytest.approx(1.0 + (-0.25) * 0.3 / 0.8)
    # best looks only inside the first class that has a fusable candidate
    m = Integrator(match="best")
    m.process(obj(x=0.0, err=0.3))                       # uid 1, id unknown
    m.process(obj(x=1.0, err=0.3, id="bob", c_id=0.9))   # uid 2, id known: class iO for an unknown id
    m.process(r)
    assert [(e.kind, e.uid) for e in m.events] == [("updated", 1)]


# --- uids and events ---------------------------------------------------------------------------

def test_uids_are_stable_and_never_reused():
    m = Integrator()
    m.process(obj(x=0.0, t=0.0))
    m.process(obj(x=5.0, t=0.0))
    for k in range(1, 20):
        m.process(obj(x=0.01 * k, t=0.05 * k))
        assert [o.uid for o in m.objects] == [1, 2] if 0.05 * k <= 1.0 else True
    assert (m.get(1).pose[0] > 0.1 and m.get(2).pose[0] == 5.0) or m.get(2) is None
    m.tick(100.0)
    assert m.objects == []
    m.process(obj(t=100.0))
    assert [o.uid for o in m.objects] == [3]
    assert m.counters["created"] == 3


def test_sources_are_collected():
    m = Integrator()
    m.process(obj(source="lidar"))
    m.process(obj(source="rfid"))
    (f,) = m.process(obj(source="lidar"))
    assert f.sources == ("lidar", "rfid") and f.source == "lidar"


# --- remedies --------------------------------------------------------------------------------

def twin_stream():
    # A at x=0 (t=0), B at x=1 (t=0.2, A's error 0.5 is too small to reach), then R at x=0.5 (t=0.4)
    return [obj(x=0.0, err=0.1, t=0.0), obj(x=1.0, err=0.1, t=0.2), obj(x=0.5, err=0.2, t=0.4)]


def test_merge_duplicates_merges_objects_that_have_become_fusable():
    literal = Integrator()
    for o in twin_stream():
        literal.process(o)
    assert [o.uid for o in literal.objects] == [1, 2]
    m = Integrator(merge_duplicates=True)
    for o in twin_stream():
        m.process(o)
    # R fuses with A (grown to 0.1 + 2 * 0.4 = 0.9):
    # x = 0.5 * 0.9 / 1.1, err = min(0.9 - x, 0.2 - 0.5 * 0.2 / 1.1)
    xa = 0.5 * 0.9 / 1.1
    ea = min(0.9 - xa, 0.2 - 0.5 * 0.2 / 1.1)
    # A' (t 0.4) and B (t 0.2, grown to 0.5) now overlap: d = 1 - xa <= ea + 0.5; B merges into A (older uid)
    d = 1.0 - xa
    assert d <= ea + 0.5
    (f,) = m.objects
    assert f.uid == 1 and f.t == 0.4
    assert f.pose[0] == pytest.approx(xa + d * ea / (ea + 0.5))
    assert f.pose_err[0] == pytest.approx(min(ea - d * ea / (ea + 0.5), 0.5 - d * 0.5 / (ea + 0.5)))
    assert [(e.kind, e.uid, e.reason) for e in m.events] == [("updated", 1, ""), ("removed", 2, "merged"),
                                                              ("updated", 1, "")]
    assert m.events[1].into == 1 and m.counters["merged"] == 1


def two_chairs_in_frames(frames: int = 4, dt: float = 0.5) -> list[DetectedObject]:
    """A camera's frames, each with two chairs 1.2 m apart (errors 0.35 m), and in the first frame a
    duplicate box of the first chair, as a detector's NMS sometimes lets through."""
    out = []
    for k in range(frames):
        t = dt * k
        out.append(obj(x=2.0, y=0.6, err=0.35, t=t, type="chair", c_type=0.9, source="vision"))
        if k == 0:
            out.append(obj(x=2.02, y=0.62, err=0.35, t=t, type="chair", c_type=0.9, source="vision"))
        out.append(obj(x=2.0, y=-0.6, err=0.35, t=t, type="chair", c_type=0.9, source="vision"))
    return out


def test_distinct_per_perception_keeps_one_frames_objects_apart_and_fuses_its_duplicates():
    # the paper's rules (with merge_duplicates): a frame's chair fuses with whichever grown chair comes
    # first, and twins merge: the chairs' positions blend
    merged = Integrator(merge_duplicates=True)
    for o in two_chairs_in_frames():
        merged.process(o)
    assert any(abs(abs(o.pose[1]) - 0.6) > 0.2 for o in merged.objects)
    m = Integrator(merge_duplicates=True, distinct_per_perception=True)
    for o in two_chairs_in_frames():
        m.process(o)
    ys = sorted(round(o.pose[1], 2) for o in m.objects)
    assert len(m.objects) == 2 and ys == pytest.approx([-0.6, 0.6], abs=0.05)
    assert m.counters["created"] == 2  # the duplicate box went into the first chair, not a third
    # objects seen apart stay apart when merging, even once a later frame's boxes overlap
    (a, b) = m.objects
    assert m._apart == {a.uid: {b.uid}, b.uid: {a.uid}}
    # an input without a source has no perception: the paper's rules
    anonymous = Integrator(merge_duplicates=True, distinct_per_perception=True)
    for o in two_chairs_in_frames():
        anonymous.process(DetectedObject(o.id, o.c_id, o.type, o.c_type, o.pose, o.pose_err, o.t, ""))
    assert [o.pose for o in anonymous.objects] == [o.pose for o in merged.objects]


def test_what_a_merged_object_was_kept_apart_from_its_survivor_is_kept_apart_from():
    m = Integrator(merge_duplicates=True, distinct_per_perception=True)
    m.process(obj(x=0.5, err=0.1, t=0.0, source="lidar"))       # 1
    m.process(obj(x=0.0, err=0.1, t=0.0, source="cam"))         # 2
    m.process(obj(x=3.0, err=0.1, t=0.0, source="cam"))         # 3, seen apart from 2
    assert m._apart == {2: {3}, 3: {2}}
    m.process(obj(x=0.25, err=0.3, t=0.1, source="lidar"))      # fuses with 1, then 2 merges into 1
    assert [(e.kind, e.uid, e.into) for e in m.events] == [("updated", 1, None), ("removed", 2, 1),
                                                            ("updated", 1, None)]
    assert m._apart == {1: {3}, 3: {1}}  # 1 now holds 2's view, which was not 3


def test_min_pose_err_floors_fused_errors():
    m = Integrator()
    m.process(obj(x=0.0, err=0.5))
    (f,) = m.process(obj(x=1.0, err=0.5))      # touching: err 0
    assert f.pose_err[0] == 0.0
    m = Integrator(min_pose_err=0.05, min_angle_err=0.02)
    m.process(obj(x=0.0, err=0.5, yaw_err=0.0))
    (f,) = m.process(obj(x=1.0, err=0.5, yaw_err=0.0))
    assert f.pose_err[:3] == (0.05, 0.5, N) and f.pose_err[3] == 0.02 and f.pose_err[4] == N
    (g,) = Integrator(min_pose_err=0.05).process(obj(err=0.01))
    assert g.pose_err[0] == 0.05               # the floor holds for created objects too


def test_max_distance_gates_corner_matches():
    r = obj(x=0.9, y=0.9, err=0.5)             # inside the box (|d| = 0.9 <= 1) but normalised 1.62
    m = Integrator(max_distance=1.0)
    m.process(obj(err=0.5))
    assert len(m.process(r)) == 2
    m = Integrator()
    m.process(obj(err=0.5))
    assert len(m.process(r)) == 1


# --- invalid input and settings --------------------------------------------------------------------

def test_invalid_input_is_counted_per_source_and_leaves_the_set_unchanged():
    from mmr.messages import ObjectMsg

    m = Integrator()
    m.process(obj())
    before = m.objects
    bad = ObjectMsg(id="ana", c_id=1.0, type="person", c_type=0.9, pose=(0, 0, 0, 0, 0, math.nan),
                    pose_err=(0.1,) * 6, t=0.1, source="vision")
    with pytest.raises(InvalidObject, match=r"pose\[5\]"):
        m.process(bad)
    assert m.objects == before and m.events == []
    assert m.rejected == {"vision": {"pose": 1}} and m.counters["rejected"] == 1
    good = ObjectMsg(id="ana", c_id=1.0, type="person", c_type=0.9, pose=(0, 0, 0, 0, 0, 0),
                     pose_err=(0.1,) * 6, t=0.1, source="vision")
    assert m.process(good)[0].id == "ana"


def test_settings_defaults_are_the_paper():
    s = FusionSettings()
    assert (s.theta, s.match, s.growth_position, s.growth_angle) == (2.0, "first", 2.0, 2 * math.pi)
    remedies = (s.merge_duplicates, s.min_pose_err, s.min_angle_err, s.max_distance,
                s.distinct_per_perception)
    assert remedies == (False, 0.0, 0.0, math.inf, False)
    assert s.require_position is True


@pytest.mark.parametrize(("settings", "words"), [
    ({"thetaa": 2.0}, r"unknown setting\(s\) \['thetaa'\] \(did you mean 'theta'\?\)"),
    ({"theta": -1.0}, "theta"),
    ({"theta": "2"}, "theta"),
    ({"match": "closest"}, "match"),
    ({"min_pose_err": -0.1}, "min_pose_err"),
    ({"growth_position": math.inf}, "growth_position"),
    ({"theta": math.nan}, "theta: nan is not a usable value"),
    ({"growth_per_type": {"chair": {"speed": 1.0}}}, "speed"),
])
def test_bad_settings_are_named(settings, words):
    with pytest.raises(InvalidSettings, match=words):
        Integrator(**settings)
    with pytest.raises(InvalidSettings, match=words):
        Integrator.from_config(settings)


def test_settings_from_a_toml_file(tmp_path):
    path = tmp_path / "mpi.toml"
    path.write_text('[fusion]\ntheta = 1.5\nmatch = "best"\nmerge_duplicates = true\nmin_pose_err = 0.05\n'
                    '[fusion.growth_per_type.chair]\nposition = 0.1\n')
    s = load_settings(path)
    m = Integrator.from_settings(s)
    assert m.theta == 1.5 and m.matcher.name == "best" and m.merge_duplicates
    assert m.growth.rates("chair") == (0.1, 2 * math.pi) and m.growth.rates("person") == (2.0, 2 * math.pi)
    path.write_text('[fusion]\ntheta = 1.5\nmin_pose_eer = 0.05\n')
    with pytest.raises(InvalidSettings, match=r"mpi.toml:3.*min_pose_eer"):
        load_settings(path)
    path.write_text('[other]\n')
    with pytest.raises(InvalidSettings, match=r"no \[fusion\]"):
        load_settings(path)


# --- replaceable strategies -------------------------------------------------------------------

class SquareGrowth(GrowthModel):
    """A made-up f_u = dt^2 (m), to check that any model plugs in (its horizon found by bisection)."""

    def increment(self, type, dt):
        return (dt * dt,) * 3 + (0.0,) * 3

    def forget_measure(self, type, dt):
        return dt * dt


def test_strategies_are_replaceable():
    m = Integrator(growth=SquareGrowth())                 # theta 2: forgotten after sqrt(2) s
    m.process(obj(x=0.0, err=0.1, t=0.0))
    m.process(obj(x=0.6, err=0.1, t=0.5))                 # grown by 0.25: 0.35 + 0.1 < 0.6, apart
    assert len(m) == 2
    assert len(m.tick(1.4)) == 2 and len(m.tick(1.42)) == 1  # 1.4^2 = 1.96 <= 2 < 1.42^2
    assert SquareGrowth().horizon("x", 2.0) == pytest.approx(math.sqrt(2.0))
    # ana (0.6) and bob (0.6) cannot fuse; an unsure bob (0.3) could fuse with either
    for sorter, expected in ((NineSubsetSorter(), 2), (SetOrderSorter(), 1)):
        m = Integrator(sorter=sorter)
        m.process(obj(id="ana", c_id=0.6))
        m.process(obj(id="bob", c_id=0.6))
        m.process(obj(id="bob", c_id=0.3))
        assert [(e.kind, e.uid) for e in m.events] == [("updated", expected)]
    assert Integrator(matcher=BestMatch()).matcher.name == "best"
