"""The confirmation remedy (`confirm_below`): one-off weak detections never become fused objects."""

from __future__ import annotations

from mpi import UNKNOWN, DetectedObject, Integrator

ERR = (0.1, 0.1, -1.0, -1.0, -1.0, -1.0)


def leg(x: float, t: float, c_type: float = 0.18) -> DetectedObject:
    return DetectedObject(UNKNOWN, 0.0, "person", c_type, (x, 0.0, 0.0, 0.0, 0.0, 0.0), ERR, t, "lidar")


def tag(x: float, t: float) -> DetectedObject:
    return DetectedObject("ale", 1.0, "person", 1.0, (x, 0.0, 0.0, 0.0, 0.0, 0.0), ERR, t, "rfid")


def test_off_by_default_a_single_detection_is_a_fused_object() -> None:
    m = Integrator()
    assert len(m.process(leg(1.0, 0.0))) == 1
    assert [e.kind for e in m.events] == ["created"]


def test_a_weak_detection_waits_for_a_second_one_then_is_created() -> None:
    m = Integrator(confirm_below=0.5)
    assert m.process(leg(1.0, 0.0)) == [] and m.events == []
    fused = m.process(leg(1.05, 0.05))
    assert len(fused) == 1
    assert [(e.kind, e.uid) for e in m.events] == [("created", 1)]  # the tentative object's uid
    m.process(leg(1.1, 0.10))
    assert [e.kind for e in m.events] == ["updated"]
    assert m.counters["tentative"] == 1 and m.counters["confirmed"] == 1


def test_a_strong_detection_is_created_at_once() -> None:
    m = Integrator(confirm_below=0.5)
    assert len(m.process(tag(1.0, 0.0))) == 1
    assert [e.kind for e in m.events] == ["created"]


def test_a_one_off_weak_detection_is_forgotten_without_a_trace() -> None:
    m = Integrator(confirm_below=0.5)
    m.process(tag(1.0, 0.0))
    m.process(leg(4.0, 0.1))  # a false leg far from the person: tentative
    assert len(m.objects) == 1
    m.process(tag(1.0, 0.9))
    m.process(tag(1.0, 1.8))  # 1.7 s after the false leg: its error grew past theta
    assert [e.kind for e in m.events] == ["updated"]  # no "removed" for what was never published
    assert m.counters["unconfirmed"] == 1
    m.tick(10.0)
    assert [e.kind for e in m.events] == ["removed"]


def test_merging_keeps_the_confirmed_uid_over_an_older_tentative_one() -> None:
    m = Integrator(confirm_below=0.5, merge_duplicates=True)
    m.process(leg(2.0, 0.0))  # uid 1, tentative
    m.process(tag(1.0, 0.0))  # uid 2: too far from uid 1's box to fuse (0.2 m boxes, 1 m apart)
    # an input that fuses with uid 2 and reaches uid 1 after growth merges them
    m.process(tag(1.5, 0.5))
    uids = [o.uid for o in m.objects]
    assert uids == [2]
    assert all(e.uid == 2 for e in m.events if e.kind != "removed")
    assert not [e for e in m.events if e.kind == "removed"]


def test_confirm_inputs_three_keeps_out_a_false_detection_seen_twice() -> None:
    m = Integrator(confirm_below=0.5, confirm_inputs=3)
    m.process(leg(4.0, 0.0))
    m.process(leg(4.02, 0.05))  # a second, coinciding false detection: still tentative
    assert m.objects == [] and m.events == []
    m.tick(2.0)
    assert m.events == [] and m.counters["unconfirmed"] == 1
    m.process(leg(1.0, 3.0))
    m.process(leg(1.02, 3.05))
    assert m.objects == []
    m.process(leg(1.04, 3.10))  # the third input confirms it
    assert [e.kind for e in m.events] == ["created"] and len(m.objects) == 1


def test_two_tentative_objects_that_merge_pool_their_inputs() -> None:
    m = Integrator(confirm_below=0.5, confirm_inputs=3, merge_duplicates=True)
    m.process(leg(1.0, 0.0))  # uid 1
    m.process(leg(1.3, 0.0))  # uid 2: its 0.2 m box does not reach uid 1's
    assert [o.uid for o in m.objects] == []
    m.process(leg(1.15, 0.05))  # fuses with uid 1 (2 inputs), which then reaches uid 2: merged, 3 inputs
    assert [(e.kind, e.uid) for e in m.events] == [("created", 1)]
    assert [o.uid for o in m.objects] == [1]
    assert m.counters["unconfirmed"] == 0  # uid 2's input lives on in uid 1: merged, not lost


def test_the_size_of_the_set_leaves_tentative_objects_out() -> None:
    m = Integrator(confirm_below=0.5)
    m.process(tag(1.0, 0.0))  # confirmed at once
    m.process(leg(4.0, 0.1))  # tentative
    assert len(m) == len(m.objects) == 1


def test_a_tentative_object_never_absorbs_a_confirmed_one() -> None:
    m = Integrator(confirm_below=0.5, confirm_inputs=3, merge_duplicates=True)
    m.process(leg(2.0, 0.0))  # uid 1, tentative
    m.process(tag(1.0, 0.0))  # uid 2, confirmed at once (full confidence)
    m.process(leg(2.0, 0.5))  # uid 1's second input; grown, its box now reaches uid 2's
    assert [o.uid for o in m.objects] == [2]
    assert not [e for e in m.events if e.kind == "removed"]


def test_confirm_inputs_below_two_is_refused() -> None:
    import pytest

    from mpi import InvalidSettings

    with pytest.raises(InvalidSettings, match="confirm_inputs"):
        Integrator(confirm_inputs=1)


def test_a_strong_input_confirms_the_tentative_object_it_fuses_into() -> None:
    # the tag's reading would have created a published object on its own; fusing into a tentative leg
    # must not make it wait for the leg's remaining confirmations
    m = Integrator(confirm_below=0.5, confirm_inputs=3)
    assert m.process(leg(1.0, 0.0)) == []
    fused = m.process(tag(1.05, 0.05))
    assert [(o.uid, o.id) for o in fused] == [(1, "ale")]
    assert [(e.kind, e.uid) for e in m.events] == [("created", 1)]
    assert m.counters["confirmed"] == 1 and m.counters["created"] == 1
