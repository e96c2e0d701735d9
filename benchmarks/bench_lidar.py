"""LIDAR leg detector: one 768-beam scan through segmentation, features and classification.

The C++ core (`Detector.detect`: jump-distance segmentation, 25 features per segment, cv::ml::Boost,
legs into persons) against the same pipeline in numpy with scikit-learn's AdaBoost (trees of the same
depth and number, trained on the same features), measured in the same run on one core (the process is
pinned to one CPU). Scans: leg_tracker's real ones when ../shared/data is there, else ray-cast rooms
with people. The baseline's features are checked against the C++ ones first, so both do the same work.
Target (issue 4): under 0.2 ms per scan (5,000 scans/s).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from components.lidar_legs_cpp import feature_names, scan_features
from components.lidar_legs_cpp.bags import ScanRecord
from components.lidar_legs_cpp.detector import DEFAULT_MODEL, LegDetector

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "laser" / "leg_tracker"
FAR_JUMP, JUMP_CAP, MAX_RADIUS, SIMILAR_WIDTH, NEIGHBOURHOOD = 10.0, 0.3, 10.0, 0.08, 1.0
CONVEXITY_CAP, OCCLUSION_CAP, EXPECTED_WIDTH, ADJACENT_BEAMS = 1.0, 0.5, 0.1, 2


def occlusion(beam: np.ndarray, r: np.ndarray, outside: int, end: int) -> float:
    """Range of valid point `outside` minus range of valid point `end`; +inf past ADJACENT_BEAMS."""
    if abs(int(beam[outside]) - int(beam[end])) > ADJACENT_BEAMS:
        return np.inf
    return float(r[beam[outside]] - r[beam[end]])


def incidence(cov: np.ndarray, root: float, c: np.ndarray) -> float:
    """|cos| between the points' main axis and the ray to the centroid (0 for a blob)."""
    if not (root > 1e-12 * (cov[0, 0] + cov[1, 1]) and np.hypot(*c) > 1e-9):
        return 0.0
    axis = 0.5 * np.arctan2(2 * cov[0, 1], cov[0, 0] - cov[1, 1])
    return abs(np.cos(axis - np.arctan2(c[1], c[0])))


def numpy_features(
    scan: ScanRecord, jump: float = 0.13, min_points: int = 3
) -> tuple[np.ndarray, np.ndarray]:
    """The C++ core's segmentation and features (features.hpp), in numpy: (features, centroids)."""
    r = scan.ranges.astype(np.float64)
    valid = np.isfinite(r) & (r >= scan.range_min) & (r <= scan.range_max)
    idx = np.nonzero(valid)[0]
    a = scan.angle_min + scan.angle_increment * idx
    pts = np.stack([r[idx] * np.cos(a), r[idx] * np.sin(a)], axis=1)
    if len(pts) == 0:
        return np.zeros((0, len(feature_names())), np.float32), np.zeros((0, 2))
    step = np.hypot(*np.diff(pts, axis=0).T)
    cuts = np.nonzero(step > jump)[0] + 1
    bounds = np.r_[0, cuts, len(pts)]
    runs = [(bounds[i], bounds[i + 1]) for i in range(len(bounds) - 1)]
    rows, cents = [], []
    for k, (s, e) in enumerate(runs):
        p = pts[s:e]
        n = len(p)
        if n < min_points:
            continue
        c = p.mean(axis=0)
        d = p - c
        cov = d.T @ d / n
        med = np.median(p, axis=0)
        gap_b = np.hypot(*(pts[s] - pts[s - 1])) if k > 0 else -1.0
        gap_a = np.hypot(*(pts[e] - pts[e - 1])) if k + 1 < len(runs) else -1.0
        occ_b = occlusion(idx, r, s - 1, s) if k > 0 else np.inf
        occ_a = occlusion(idx, r, e, e - 1) if k + 1 < len(runs) else np.inf
        occ = np.clip([occ_b, occ_a], -OCCLUSION_CAP, OCCLUSION_CAP)
        ins_u, ins_v = p[0] - p[1:-1], p[-1] - p[1:-1]
        ins_ok = (np.hypot(*ins_u.T) >= 1e-9) & (np.hypot(*ins_v.T) >= 1e-9)
        ins = np.abs(
            np.arctan2(
                ins_u[:, 0] * ins_v[:, 1] - ins_u[:, 1] * ins_v[:, 0], (ins_u * ins_v).sum(axis=1)
            )
        )[ins_ok]
        ins_mean, ins_std = (ins.mean(), ins.std()) if len(ins) else (np.pi, 0.0)
        span = abs(np.arctan2(p[0, 0] * p[-1, 1] - p[0, 1] * p[-1, 0], p[0] @ p[-1]))
        beams = abs(float(idx[e - 1]) - float(idx[s]))
        rc = np.hypot(*c)
        spaced = beams >= 1 and span >= 1e-12 and rc >= 1e-9
        expected = EXPECTED_WIDTH / (rc * span / beams) if spaced else 1.0
        tr, det2 = cov[0, 0] + cov[1, 1], np.sqrt(0.25 * (cov[0, 0] - cov[1, 1]) ** 2 + cov[0, 1] ** 2)
        l_max, l_min = 0.5 * tr + det2, max(0.0, 0.5 * tr - det2)
        z = (d**2).sum(axis=1)
        suu, suv, svv = (d[:, 0] ** 2).sum(), (d[:, 0] * d[:, 1]).sum(), (d[:, 1] ** 2).sum()
        suz, svz = (d[:, 0] * z).sum(), (d[:, 1] * z).sum()
        det = suu * svv - suv * suv
        radius, circ, convexity = MAX_RADIUS, l_min * n, 0.0
        if det > 1e-12 * (suu + svv) ** 2:
            ca, cb = 0.5 * (svv * suz - suv * svz) / det, 0.5 * (suu * svz - suv * suz) / det
            rr = np.sqrt(z.sum() / n + ca * ca + cb * cb)
            if np.isfinite(rr) and rr < MAX_RADIUS:
                radius = rr
                bulge = np.hypot(c[0] + ca, c[1] + cb) - np.hypot(*c)
                convexity = np.clip(bulge, -CONVEXITY_CAP, CONVEXITY_CAP)
                circ = ((rr - np.hypot(p[:, 0] - c[0] - ca, p[:, 1] - c[1] - cb)) ** 2).sum()
        st = np.hypot(*np.diff(p, axis=0).T)
        u, v = p[1:-1] - p[:-2], p[2:] - p[1:-1]
        lc = np.hypot(*(p[2:] - p[:-2]).T)
        ok = (st[:-1] > 1e-9) & (st[1:] > 1e-9) & (lc > 1e-9)
        cross = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
        direction = 1.0 if p[0, 0] * p[-1, 1] - p[0, 1] * p[-1, 0] >= 0 else -1.0
        curv = (2 * np.abs(cross[ok]) / (st[:-1][ok] * st[1:][ok] * lc[ok])).mean() if ok.any() else 0.0
        turn = (-direction * np.arctan2(cross[ok], (u * v).sum(axis=1)[ok])).mean() if ok.any() else 0.0
        rows.append(
            [
                n,
                np.sqrt(z.sum() / (n - 1)),
                np.hypot(*(p - med).T).mean(),
                JUMP_CAP if gap_b < 0 else min(gap_b, JUMP_CAP),
                JUMP_CAP if gap_a < 0 else min(gap_a, JUMP_CAP),
                np.hypot(*(p[-1] - p[0])),
                1 - l_min / l_max if l_max > 0 else 0.0,
                l_min * n,
                circ,
                radius,
                st.sum(),
                st.std(),
                curv,
                turn,
                np.hypot(*c),
                0.0,
                0.0,
                0.0,
                convexity,
                ins_mean,
                ins_std,
                occ.min(),
                occ.max(),
                incidence(cov, det2, c),
                n / expected,
            ]
        )
        cents.append(c)
    f = np.array(rows, dtype=np.float64).reshape(-1, len(feature_names()))
    cents = np.array(cents).reshape(-1, 2)
    if len(f):
        dist = np.hypot(cents[:, None, 0] - cents[None, :, 0], cents[:, None, 1] - cents[None, :, 1])
        np.fill_diagonal(dist, np.inf)
        similar = np.abs(f[:, None, 5] - f[None, :, 5]) < SIMILAR_WIDTH
        f[:, 15] = np.minimum(dist.min(axis=1), FAR_JUMP)
        f[:, 16] = np.minimum(np.where(similar, dist, np.inf).min(axis=1), FAR_JUMP)
        f[:, 17] = (dist <= NEIGHBOURHOOD).sum(axis=1)
    return f.astype(np.float32), cents


def load_scans(limit: int = 400) -> tuple[list[ScanRecord], str]:
    bag = DATA / "training_scans_res_0.33" / "negative_2.bag"
    if bag.exists():
        from components.lidar_legs_cpp.bags import iter_scans

        scans = []
        for topic in ("/left_scan", "/rear_scan", "/right_scan"):
            scans += list(iter_scans(bag, topic))[: limit // 3]
        return scans, f"{len(scans)} real 768-beam scans of negative_2.bag"
    from tests.test_lidar_worker import person_scan

    scans = []
    for i in range(limit):
        m = person_scan(1.0 + 3.0 * (i % 10) / 10, -1.0 + 0.2 * (i % 11), t=float(i))
        scans.append(
            ScanRecord(
                m.header.stamp,
                "laser",
                m.ranges.to_numpy(),
                m.angle_min,
                m.angle_increment,
                m.range_min,
                m.range_max,
            )
        )
    return scans, f"{len(scans)} ray-cast 768-beam scans (../shared/data absent)"


def main() -> None:
    from sklearn.ensemble import AdaBoostClassifier
    from sklearn.tree import DecisionTreeClassifier

    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    scans, what = load_scans()
    det = LegDetector(DEFAULT_MODEL)
    clf = det.classifier
    p = clf.params

    # the baseline's features are the C++ ones
    worst = 0.0
    for s in scans[:50]:
        fc, _, _ = scan_features(s.ranges, s.angle_min, s.angle_increment, s.range_min, s.range_max)
        fn, _ = numpy_features(s)
        assert fc.shape == fn.shape, (fc.shape, fn.shape)
        worst = max(worst, float(np.max(np.abs(fc - fn) / (1e-3 + np.abs(fc)), initial=0.0)))
    # scikit-learn AdaBoost of the same size, trained on the same kind of features (a sample of scans
    # labelled by the C++ model, so that both classify alike)
    feats = np.concatenate(
        [
            scan_features(s.ranges, s.angle_min, s.angle_increment, s.range_min, s.range_max)[0]
            for s in scans[::2]
        ]
    )
    labels = (clf.margins(feats) > clf.threshold).astype(int)
    labels[:2] = [0, 1]  # both classes present even if the scans hold no leg
    sk = AdaBoostClassifier(
        DecisionTreeClassifier(max_depth=p["max_depth"]), n_estimators=p["weak_count"], random_state=0
    ).fit(feats, labels)

    def cpp(s: ScanRecord) -> int:
        return len(det.detect(s.ranges, s.angle_min, s.angle_increment, s.range_min, s.range_max).legs)

    def baseline(s: ScanRecord) -> int:
        f, _ = numpy_features(s)
        return int((sk.decision_function(f) > 0).sum()) if len(f) else 0

    def per_scan(fn, rounds: int) -> float:
        best = float("inf")
        for _ in range(rounds):
            t0 = time.perf_counter()
            for s in scans:
                fn(s)
            best = min(best, (time.perf_counter() - t0) / len(scans))
        return best

    def cpp_opencv_predict(s: ScanRecord) -> int:  # the same, classified through StatModel::predict
        f, _, _ = scan_features(s.ranges, s.angle_min, s.angle_increment, s.range_min, s.range_max)
        return int((clf.opencv_margins(f) > clf.threshold).sum())

    for s in scans[:20]:  # warm up
        cpp(s), baseline(s)
    t_cpp = per_scan(cpp, 5)
    t_cv = per_scan(cpp_opencv_predict, 3)
    t_base = per_scan(baseline, 1)
    segs = np.mean(
        [
            len(scan_features(s.ranges, s.angle_min, s.angle_increment, s.range_min, s.range_max)[0])
            for s in scans
        ]
    )
    print(f"scans: {what}, {segs:.1f} segments per scan on average; one core")
    print(f"baseline features agree with the C++ ones to {worst:.1e} (relative, worst feature)")
    print(
        f"C++ core (segmentation + features + cv::ml::Boost {p['boost_type']} {p['weak_count']}x depth "
        f"{p['max_depth']} + persons): {t_cpp * 1e3:.4f} ms per scan ({1 / t_cpp:,.0f} scans/s)"
    )
    print(
        f"  the same with cv::ml::StatModel::predict per segment instead of the tree walk: "
        f"{t_cv * 1e3:.4f} ms"
    )
    print(
        f"baseline numpy + scikit-learn AdaBoost (same size):     {t_base * 1e3:.4f} ms per scan "
        f"({1 / t_base:,.0f} scans/s)"
    )
    print(
        f"ratio baseline / C++: {t_base / t_cpp:.1f}x; target < 0.2 ms per scan: "
        f"{'met' if t_cpp < 2e-4 else 'NOT met'}"
    )


if __name__ == "__main__":
    main()
