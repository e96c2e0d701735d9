"""The scenario of issue 9: a person walks 2 m while a LIDAR-like stream (20 Hz, type only, low
confidence, a small error) and an RFID-like stream (2 Hz while the person is near, id with confidence 1.0,
a larger error) report it. With the remedies on, one fused person keeps the id long after the RFID stops;
with the literal defaults the weakness of MPI.md section 5 shows: twins, and the id lost."""

from __future__ import annotations

import random

import pytest

from mpi import UNKNOWN, DetectedObject, Integrator

REMEDIES = {"merge_duplicates": True, "min_pose_err": 0.1}
RFID_UNTIL = 4.0  # s: the RFID sees the person only at the start
DURATION = 12.0  # s


def person_at(t: float) -> tuple[float, float]:
    return 1.5 + min(2.0, 0.2 * t), 0.3  # 2 m in 10 s, then standing


def stream(seed: int) -> list[DetectedObject]:
    rng = random.Random(seed)
    out = []
    for i in range(int(DURATION * 20)):
        t = i / 20 + rng.uniform(0.0, 0.004)
        x, y = person_at(t)
        # LIDAR leg detector: centroid noise 7 cm, but it claims 5 cm (as a real detector's config may)
        pose = (x + rng.gauss(0, 0.07), y + rng.gauss(0, 0.07), 0.0, 0.0, 0.0, 0.0)
        err = (0.05, 0.05, -1, -1, -1, -1)
        out.append(DetectedObject(UNKNOWN, 0.0, "person", 0.18, pose, err, t, "lidar"))
        if i % 10 == 5 and t < RFID_UNTIL:
            pose = (x + rng.gauss(0, 0.35), y + rng.gauss(0, 0.35), 0.0, 0.0, 0.0, 0.0)
            err = (0.5, 0.5, -1, -1, -1, -1)
            out.append(DetectedObject("ana", 1.0, "person", 1.0, pose, err, t + 0.01, "rfid"))
    out.sort(key=lambda o: o.t)
    return out


def replay(settings: dict, seed: int) -> dict:
    m = Integrator(**settings)
    identified = False
    outputs = kept = twins = kept_after_rfid = after_rfid = 0
    for o in stream(seed):
        persons = [p for p in m.process(o) if p.type == "person"]
        has_id = any(p.id == "ana" for p in persons)
        identified = identified or has_id
        if identified:
            outputs += 1
            kept += has_id
            twins += len(persons) > 1
            if o.t > RFID_UNTIL:
                after_rfid += 1
                kept_after_rfid += has_id
    final = [p for p in m.objects if p.type == "person"]
    return {"kept": kept / outputs, "twins": twins / outputs, "kept_after_rfid": kept_after_rfid / after_rfid,
            "final": final, "counters": m.counters}


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_with_the_remedies_one_person_keeps_the_id(seed):
    r = replay(REMEDIES, seed)
    assert r["kept"] == 1.0 and r["kept_after_rfid"] == 1.0
    assert r["twins"] < 0.08  # short-lived twins remain, as MPI.md section 5 reports
    (person,) = r["final"]
    x, y = person_at(DURATION)
    assert person.id == "ana" and person.c_id == 1.0 and person.uid == 1
    assert abs(person.pose[0] - x) < 0.2 and abs(person.pose[1] - y) < 0.2
    assert set(person.sources) == {"lidar", "rfid"}
    assert r["counters"]["merged"] >= 1


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_literal_algorithm_shows_the_documented_weakness(seed):
    """MPI.md section 5: a fusion shrinks the error, the next detection misses and starts a twin,
    f_sort feeds the unknown-id twin first, the identified object starves and is forgotten."""
    r = replay({}, seed)
    assert r["twins"] > 0.5
    assert r["kept"] < 0.7 and r["kept_after_rfid"] < 0.2
    assert all(p.id == UNKNOWN for p in r["final"])
    assert r["counters"]["forgotten"] >= 1
