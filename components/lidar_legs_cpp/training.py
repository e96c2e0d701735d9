"""`mmr lidar train`: the leg classifier from leg_tracker's labelled real scans, with a held-out report.

Reproducible: the bags are read in order, the synthetic augmentation uses a seeded generator and
cv::ml::Boost training is deterministic, so the same data and parameters give the same model.
"""

from __future__ import annotations

import json
import platform
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from components.lidar_legs_cpp import _lidar_legs
from components.lidar_legs_cpp import dataset as ds
from components.lidar_legs_cpp.synthetic import add_leg_pair

PACKAGE = Path(__file__).resolve().parent
DEFAULT_MODEL = PACKAGE / "model" / "leg_boost.yml.gz"
DEFAULT_DATA = PACKAGE.parents[1].parent / "shared" / "data" / "laser" / "leg_tracker"


# The features added for furniture and wall pieces (features.hpp), for the report's ablation.
SHAPE_FEATURES = (
    "convexity",
    "inscribed_angle_mean",
    "inscribed_angle_std",
    "occlusion_min",
    "occlusion_max",
    "incidence",
    "points_per_expected",
)


@dataclass
class TrainParams:
    """Everything that decides the model; written into the report."""

    train_bags: list[str] = field(
        default_factory=lambda: [f"positive_{i}_extracted.bag" for i in (1, 2, 3, 4)]
    )
    holdout_bags: list[str] = field(
        default_factory=lambda: ["positive_6_extracted.bag", "positive_7_extracted.bag"]
    )
    negative_bag: str = "negative_2.bag"
    negative_holdout_fraction: float = 0.3  # the last 30 % of each negative topic's time span
    match_radius: float = 0.03  # metres: segment centroid to label, for positives
    jump_distance: float = 0.13  # metres (segmentation)
    min_points: int = 3
    boost_type: str = "gentle"
    weak_count: int = 150
    max_depth: int = 6
    weight_trim_rate: float = 0.95
    positive_weight: float = 1.0
    ignored_features: list[str] = field(default_factory=list)
    # Synthetic leg pairs drawn into each training negative scan (synthetic.py). They cost some recall
    # on the real held-out bags (whose legs stand in cut-out empty space) and are what makes the model
    # find legs among furniture, as in the simulator (see the report's variants). 0.1, not 0.3: with the
    # shape features below the simulator's people are still found (tests/test_lidar_sim.py) and fewer
    # synthetic legs cost less held-out precision.
    synthetic_per_scan: float = 0.1
    seed: int = 0
    # Hard-negative bootstrapping: after a first fit, the `hard_negatives` highest-scoring training
    # negatives are repeated `hard_negative_copies` more times (their weight multiplied) and the model is
    # fitted again; 0 copies = one plain fit. Done inside every cross-validation fold too. Off since the
    # scenes' background is among the negatives: at the calibrated precision below, 500 x 2 gave a
    # cross-validated recall of 0.772 against 0.780 without, in a first training (within the noise; the
    # report's variants show it held out).
    hard_negatives: int = 500
    hard_negative_copies: int = 0
    # The decision threshold is calibrated by cross-validation on the training data only (each fold
    # holds out one positive bag, its scenes' background and a time block of the people-free scans;
    # the class imbalance makes the boosted vote's own boundary, 0, far too strict). It is the
    # stricter of two: the one giving `target_false_per_scan` false legs per people-free scan, and,
    # when `target_scene_precision` is not 0, the loosest one at which the fold bags' legs against their
    # own scenes' background keep that precision (the issue's per-segment target, in rooms with people).
    # The scenes' one decides (the report gives both); the people-free one bounds the detector in an
    # empty room. The report's operating-point table gives other thresholds (`[detector]
    # margin_threshold`, `detect-bag --threshold`).
    target_false_per_scan: float = 1.0
    target_scene_precision: float = 0.9
    calibration_folds: int = 4
    eval_gate: float = 0.10  # metres: a label counts as found if a detected leg is this close
    # The rooms around the positive bags' labelled arcs (dataset.scene_background): with
    # `scene_background` their background segments are training negatives of the training bags, and the
    # held-out bags' ones give the report's precision in scenes with people. A beam's background is the
    # `background_percentile` of its readings over the bag; a segment lies on it when `background_share`
    # of its readings are within `background_tolerance`; a bag needs `background_min_share` of its
    # readings on its background (a scanner that stood still).
    scene_background: bool = True
    background_percentile: float = 90.0
    background_tolerance: float = 0.05  # metres
    background_share: float = 0.8
    background_min_share: float = 0.5
    background_min_returns: float = 0.5  # a beam has a background if it returns in this share of scans

    def __post_init__(self) -> None:
        checks = {
            "background_percentile": 0 < self.background_percentile <= 100,
            "background_tolerance": self.background_tolerance > 0,
            "background_share": 0 < self.background_share <= 1,
            "background_min_share": 0 <= self.background_min_share <= 1,
            "background_min_returns": 0 <= self.background_min_returns <= 1,
            "target_scene_precision": 0 <= self.target_scene_precision < 1,
            "target_false_per_scan": self.target_false_per_scan > 0,
        }
        bad = [f"{k} = {getattr(self, k)!r}" for k, ok in checks.items() if not ok]
        if bad:
            raise ValueError(f"training parameters out of range: {', '.join(bad)} (see TrainParams)")


@dataclass
class Split:
    positives: ds.SegmentSet
    negatives: ds.SegmentSet
    labels_matched: int = 0
    labels_total: int = 0
    # the background of the positive bags' own scenes (held out: the report's precision in scenes)
    scene_negatives: ds.SegmentSet = field(default_factory=ds.SegmentSet)
    scene_unknown: int = 0  # their segments neither legs nor background, not evaluated
    scene_scans: int = 0
    scene_labelled_on_background: int = 0  # legs that stood still long enough to look like background


def _data_dir(data: Path) -> Path:
    sub = Path(data) / "training_scans_res_0.33"
    return sub if sub.is_dir() else Path(data)


def synthetic_positives(scans: list, p: TrainParams) -> ds.SegmentSet:
    """Leg segments of synthetic leg pairs drawn into `scans` (p.synthetic_per_scan per scan, seeded)."""
    out = ds.SegmentSet()
    if p.synthetic_per_scan <= 0:
        return out
    rng = np.random.default_rng(p.seed)
    rows = []
    for scan in scans:
        for _ in range(rng.poisson(p.synthetic_per_scan)):
            s2, centres = add_leg_pair(scan, rng)
            feats, cents = ds.scan_features(s2, p.jump_distance, p.min_points)
            rows.extend(feats[i] for i in ds.match_segments(cents, centres, 0.10) if i >= 0)
    if rows:
        out.extend(np.stack(rows), np.ones(len(rows)), "synthetic")
    return out


# The TrainParams fields that decide the training data's segments (the rest decide the classifier and
# the synthetic legs): a TrainingData serves only params that agree with it on these.
DATA_FIELDS = (
    "train_bags",
    "negative_bag",
    "negative_holdout_fraction",
    "match_radius",
    "jump_distance",
    "min_points",
    "background_percentile",
    "background_tolerance",
    "background_share",
    "background_min_share",
    "background_min_returns",
)


@dataclass
class TrainingData:
    """The training bags read and their segments' features computed once, shared by the model, its
    threshold calibration and the report's variants (which differ in the classifier's parameters, the
    synthetic legs and whether the scenes' background is used)."""

    params: TrainParams  # what the data was built with (its DATA_FIELDS count)
    positives_by_bag: dict[str, ds.SegmentSet]  # each training bag's leg segments matched to labels
    labels_matched: int
    labels_total: int
    negative_scans: list  # the people-free bag's training scans, in bag order
    negative_features: list[np.ndarray]  # each of those scans' segment features
    negatives: ds.SegmentSet  # all of them, as the training split's background
    scenes_by_bag: dict[str, ds.SceneBackground]  # each training bag's scene background

    def check(self, p: TrainParams) -> None:
        diff = [n for n in DATA_FIELDS if getattr(p, n) != getattr(self.params, n)]
        if diff:
            raise ValueError(f"training data built with other {', '.join(diff)}")

    def split(self, p: TrainParams) -> Split:
        """The training split for `p`: every training bag's legs, p's synthetic legs, the background."""
        self.check(p)
        pos = ds.SegmentSet()
        for b in p.train_bags:
            pos = pos + self.positives_by_bag[b]
        pos = pos + synthetic_positives(self.negative_scans, p)
        return Split(pos, self.negatives + self.scene_negatives(p, p.train_bags), self.labels_matched,
                     self.labels_total)

    def scene_negatives(self, p: TrainParams, bags: list[str]) -> ds.SegmentSet:
        """The scene background of `bags` when p trains with it (else none)."""
        out = ds.SegmentSet()
        if p.scene_background:
            for b in bags:
                out = out + self.scenes_by_bag[b].segments
        return out


def _scene_background(scans: list[ds.LabelledScan], source: str, p: TrainParams) -> ds.SceneBackground:
    return ds.scene_background(
        scans,
        source,
        match_radius=p.match_radius,
        jump_distance=p.jump_distance,
        min_points=p.min_points,
        percentile=p.background_percentile,
        tolerance=p.background_tolerance,
        share=p.background_share,
        min_on_background=p.background_min_share,
        min_returns=p.background_min_returns,
    )


def build_sets(data: Path, p: TrainParams) -> tuple[TrainingData, Split, list, list]:
    """(training data, held-out split, held-out labelled scans, held-out negative scans)."""
    d = _data_dir(data)
    missing = [n for n in [*p.train_bags, *p.holdout_bags, p.negative_bag] if not (d / n).exists()]
    if missing:
        raise FileNotFoundError(f"training data: {missing} not found in {d}")
    scans_by_bag = {b: ds.labelled_scans(d / b) for b in [*p.train_bags, *p.holdout_bags]}  # read once

    def legs(b: str) -> tuple[ds.SegmentSet, int, int]:
        return ds.positive_segments(scans_by_bag[b], b, p.match_radius, p.jump_distance, p.min_points)

    pos_by_bag, matched, total = {}, 0, 0
    scenes = {}
    for b in p.train_bags:
        pos_by_bag[b], m, t = legs(b)
        matched, total = matched + m, total + t
        scenes[b] = _scene_background(scans_by_bag[b], b, p)
    ho_pos, ho_m, ho_t = ds.SegmentSet(), 0, 0
    for b in p.holdout_bags:
        pos, m, t = legs(b)
        ho_pos, ho_m, ho_t = ho_pos + pos, ho_m + m, ho_t + t
    neg_train, neg_held = ds.negative_scans(d / p.negative_bag, p.negative_holdout_fraction)
    neg_feats = [ds.scan_features(s, p.jump_distance, p.min_points)[0] for s in neg_train]
    tr_neg = ds.background(neg_feats, p.negative_bag)
    ho_neg = ds.negative_segments(neg_held, p.jump_distance, p.min_points, p.negative_bag)
    held_scans = [ls for b in p.holdout_bags for ls in scans_by_bag[b]]
    ho_scenes = [_scene_background(scans_by_bag[b], b, p) for b in p.holdout_bags]
    ho_scene_neg = ds.SegmentSet()
    for sc in ho_scenes:
        ho_scene_neg = ho_scene_neg + sc.segments
    training = TrainingData(
        TrainParams(**asdict(p)), pos_by_bag, matched, total, neg_train, neg_feats, tr_neg, scenes
    )
    held = Split(ho_pos, ho_neg, ho_m, ho_t, ho_scene_neg, sum(sc.unknown for sc in ho_scenes),
                 len(held_scans), sum(sc.labelled_on_background for sc in ho_scenes))
    return training, held, held_scans, neg_held


def calibrate_threshold(training: TrainingData, p: TrainParams) -> dict:
    """The margin threshold, from cross-validated training data: the stricter of the one giving
    `target_false_per_scan` false legs per people-free scan and the loosest one keeping
    `target_scene_precision` in the fold bags' scenes (TrainParams)."""
    training.check(p)
    pos_by_bag = training.positives_by_bag
    order = sorted(range(len(training.negative_scans)), key=lambda i: training.negative_scans[i].t)
    neg_train = [training.negative_scans[i] for i in order]
    neg_feats = [training.negative_features[i] for i in order]
    k = max(2, min(p.calibration_folds, len(p.train_bags)))
    blocks = np.array_split(np.arange(len(neg_train)), k)
    val_pos, val_neg, val_scene = [], [], []
    for fold in range(k):
        held_bags = p.train_bags[fold::k]
        held_block = set(blocks[fold].tolist())
        pos = ds.SegmentSet()
        for b in p.train_bags:
            if b not in held_bags:
                pos = pos + pos_by_bag[b]
        pos = pos + synthetic_positives([s for i, s in enumerate(neg_train) if i not in held_block], p)
        neg = ds.background((neg_feats[i] for i in range(len(neg_train)) if i not in held_block),
                            p.negative_bag)
        neg = neg + training.scene_negatives(p, [b for b in p.train_bags if b not in held_bags])
        clf = train(Split(pos, neg), p)
        for b in held_bags:
            val_pos.append(clf.margins(pos_by_bag[b].features))
            val_scene.append(clf.margins(training.scenes_by_bag[b].segments.features))
        held_rows = [neg_feats[i] for i in sorted(held_block) if len(neg_feats[i])]
        if held_rows:
            val_neg.append(clf.margins(np.concatenate(held_rows)))
    mp, mn, ms = np.concatenate(val_pos), np.concatenate(val_neg), np.concatenate(val_scene)
    ranked = np.sort(mn)[::-1]

    def threshold_for(false_per_scan: float) -> float:
        allowed = int(false_per_scan * len(neg_train))
        return float(ranked[allowed]) if allowed < len(ranked) else float(ranked[-1]) - 1e-6

    def threshold_for_scene_precision(precision: float) -> float:
        """The loosest threshold at which the fold bags' legs against their scenes' background keep
        `precision`; ValueError if none does."""
        sorted_margins, tp = _ranked(mp, ms)
        keeps = tp / np.arange(1, len(tp) + 1) >= precision
        # a threshold keeps a whole run of equal margins or none of it: cut only where the margin drops
        keeps[:-1] &= sorted_margins[:-1] > sorted_margins[1:]
        if not keeps.any():
            raise ValueError(
                f"no threshold keeps precision {precision} in the fold bags' scenes in cross-validation "
                "(lower --target-scene-precision, or 0 to calibrate on false legs per scan alone)"
            )
        last = int(np.nonzero(keeps)[0][-1])
        return float(sorted_margins[last + 1]) if last + 1 < len(tp) else float(sorted_margins[-1]) - 1e-6

    by_false = threshold_for(p.target_false_per_scan)
    by_scene = -np.inf
    if p.target_scene_precision:
        by_scene = threshold_for_scene_precision(p.target_scene_precision)
    threshold = max(by_false, by_scene)
    return {
        "threshold": threshold,
        "threshold_for_false_per_scan": by_false,
        "threshold_for_scene_precision": by_scene if p.target_scene_precision else None,
        # the thresholds the same cross-validation gives for other targets (the report's operating points)
        "operating_points": {
            f"{t}": threshold_for(t) for t in sorted({0.25, 0.5, 0.75, 1.0, p.target_false_per_scan})
        },
        "validation_recall": float((mp > threshold).mean()),
        "validation_false_per_scan": float((mn > threshold).sum() / len(neg_train)),
        # the held-out fold bags' legs against their own scenes' background, at the threshold
        "validation_scene_precision": _precision(int((mp > threshold).sum()), int((ms > threshold).sum())),
        "validation_positives": len(mp),
        "validation_negatives": len(mn),
        "folds": k,
    }


def train(split: Split, p: TrainParams) -> _lidar_legs.LegClassifier:
    x = np.concatenate([split.positives.features, split.negatives.features])
    y = np.concatenate([split.positives.labels, split.negatives.labels]).astype(np.int32)
    clf = _fit(x, y, p)
    if p.hard_negative_copies <= 0 or p.hard_negatives <= 0:
        return clf
    # the negatives the first fit finds most leg-like are the furniture the boost must learn; repeating
    # them weights them up in the second fit's first round, where they would otherwise be a few among
    # thousands of easy wall segments
    neg = split.negatives.features
    hard = neg[np.argsort(clf.margins(neg))[::-1][: p.hard_negatives]]
    x2 = np.concatenate([x, *([hard] * p.hard_negative_copies)])
    y2 = np.concatenate([y, np.zeros(len(hard) * p.hard_negative_copies, np.int32)])
    return _fit(x2, y2, p)


def _fit(x: np.ndarray, y: np.ndarray, p: TrainParams) -> _lidar_legs.LegClassifier:
    return _lidar_legs.LegClassifier.train(
        x,
        y,
        p.boost_type,
        p.weak_count,
        p.max_depth,
        p.weight_trim_rate,
        p.positive_weight,
        p.ignored_features,
    )


def _precision(tp: int, fp: int) -> float:
    return tp / (tp + fp) if tp + fp else 0.0


def scene_metrics(clf: _lidar_legs.LegClassifier, split: Split) -> dict:
    """Per segment in the held-out positive bags' own scenes: their legs against their background."""
    mp = clf.margins(split.positives.features)
    ms = clf.margins(split.scene_negatives.features)
    thr = clf.threshold
    tp, fp = int((mp > thr).sum()), int((ms > thr).sum())
    # the strictest threshold that finds 85 % of the legs
    k = int(np.ceil(0.85 * len(mp)))
    at_recall = float(np.sort(mp)[::-1][k]) if k < len(mp) else -np.inf
    tp85, fp85 = int((mp > at_recall).sum()), int((ms > at_recall).sum())
    return {
        "tp": tp,
        "fn": len(mp) - tp,
        "fp": fp,
        "tn": len(ms) - fp,
        "precision": _precision(tp, fp),
        "recall": tp / len(mp) if len(mp) else 0.0,
        "false_per_scan": fp / split.scene_scans if split.scene_scans else 0.0,
        "precision_at_recall_0.85": _precision(tp85, fp85),
        "unknown": split.scene_unknown,
        "labelled_on_background": split.scene_labelled_on_background,
        "scans": split.scene_scans,
    }


def segment_metrics(clf: _lidar_legs.LegClassifier, split: Split, negative_scans: int) -> dict:
    mp = clf.margins(split.positives.features)
    mn = clf.margins(split.negatives.features)
    thr = clf.threshold
    tp, fn = int((mp > thr).sum()), int((mp <= thr).sum())
    fp, tn = int((mn > thr).sum()), int((mn <= thr).sum())
    precision = tp / (tp + fp) if tp + fp else 0.0
    recall = tp / (tp + fn) if tp + fn else 0.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    at = {}
    for fps in (0.1, 0.25, 0.5):
        k = int(fps * negative_scans)
        t_at = np.sort(mn)[::-1][k] if k < len(mn) else -np.inf
        at[f"{fps}"] = {"threshold": float(t_at), "recall": float((mp > t_at).mean())}
    return {
        "threshold": thr,
        "tp": tp,
        "fn": fn,
        "fp": fp,
        "tn": tn,
        "precision": precision,
        "recall": recall,
        "f1": f1,
        "false_per_negative_scan": fp / negative_scans if negative_scans else 0.0,
        "recall_at_false_per_scan": at,
    }


def detection_metrics(
    clf: _lidar_legs.LegClassifier, p: TrainParams, labelled: list, negatives: list
) -> dict:
    """What the outside check measures: labels with a detected leg within eval_gate; false legs/scan."""
    det = _lidar_legs.Detector(clf, p.jump_distance, p.min_points)
    hit = total = 0
    for ls in labelled:
        s = ls.scan
        legs, _persons, _n = det.detect(s.ranges, s.angle_min, s.angle_increment, s.range_min, s.range_max)
        for x, y in ls.labels:
            total += 1
            hit += bool(len(legs)) and bool((np.hypot(legs[:, 0] - x, legs[:, 1] - y) <= p.eval_gate).any())
    false = sum(
        len(det.detect(s.ranges, s.angle_min, s.angle_increment, s.range_min, s.range_max)[0])
        for s in negatives
    )
    return {
        "label_recall": hit / total if total else 0.0,
        "labels": total,
        "false_legs_per_negative_scan": false / len(negatives) if negatives else 0.0,
        "negative_scans": len(negatives),
    }


def run(data: Path, out: Path, p: TrainParams, ablations: bool = True) -> dict:
    """Builds the sets, trains, evaluates on the held-out data, writes the model and its report."""
    t0 = time.time()
    training, held_split, labelled, neg_held = build_sets(data, p)
    train_split = training.split(p)
    t_sets = time.time() - t0
    clf = train(train_split, p)
    calibration = calibrate_threshold(training, p)
    clf.threshold = calibration["threshold"]
    t_train = time.time() - t0 - t_sets
    out.parent.mkdir(parents=True, exist_ok=True)
    clf.save(str(out))
    reloaded = _lidar_legs.LegClassifier.load(str(out))
    report = {
        "model": out.name,
        "model_bytes": out.stat().st_size,
        "params": asdict(p),
        "features": _lidar_legs.feature_names(),
        "training": {
            "positives": len(train_split.positives.labels),
            "synthetic_positives": int(sum(s == "synthetic" for s in train_split.positives.source)),
            "negatives": len(train_split.negatives.labels),
            "scene_negatives": len(training.scene_negatives(p, p.train_bags).labels),
            "labels_matched": train_split.labels_matched,
            "labels_total": train_split.labels_total,
        },
        "held_out": {
            "positives": len(held_split.positives.labels),
            "negatives": len(held_split.negatives.labels),
            "labels_matched": held_split.labels_matched,
            "labels_total": held_split.labels_total,
            "segments": segment_metrics(reloaded, held_split, len(neg_held)),
            "scenes": scene_metrics(reloaded, held_split),
            "detections": detection_metrics(reloaded, p, labelled, neg_held),
        },
        "calibration": calibration,
        "seconds": {"sets": round(t_sets, 1), "train": round(t_train, 1)},
        "platform": f"{platform.python_version()} {platform.machine()}",
    }
    points = []
    c = _lidar_legs.LegClassifier.load(str(out))
    for target, thr in calibration["operating_points"].items():
        c.threshold = thr
        points.append(
            {
                "target_false_per_scan": float(target),
                **segment_metrics(c, held_split, len(neg_held)),
                "scenes": scene_metrics(c, held_split),
                "detections": detection_metrics(c, p, labelled, neg_held),
            }
        )
    report["operating_points"] = points
    if ablations:
        rows = []
        variants = {
            "jump features ignored": {"ignored_features": ["jump_before", "jump_after"]},
            "shape-against-view features ignored (the 18 of the previous model)": {
                "ignored_features": [*SHAPE_FEATURES]
            },
            **(
                {"hard-negative bootstrapping, 500 x 2": {"hard_negatives": 500, "hard_negative_copies": 2}}
                if p.hard_negative_copies == 0
                else {"no hard-negative bootstrapping": {"hard_negative_copies": 0}}
            ),
            "no scene background (people-free negatives only)": {"scene_background": False},
            "no synthetic legs": {"synthetic_per_scan": 0.0},
            "synthetic legs, 0.3 pairs per scan": {"synthetic_per_scan": 0.3},
            "real AdaBoost": {"boost_type": "real"},
            "discrete AdaBoost": {"boost_type": "discrete"},
        }
        for name, change in variants.items():
            q = TrainParams(**{**asdict(p), **change})
            new_data = {"synthetic_per_scan", "scene_background"} & change.keys()
            tr = training.split(q) if new_data else train_split
            c = train(tr, q)
            c.threshold = calibrate_threshold(training, q)["threshold"]
            rows.append({"variant": name, **segment_metrics(c, held_split, len(neg_held)),
                         "scenes": scene_metrics(c, held_split)})
        report["ablations"] = rows
    report_path = out.with_name(out.name.split(".")[0] + "_report")
    report_path.with_suffix(".json").write_text(json.dumps(report, indent=2) + "\n")
    report_path.with_suffix(".md").write_text(markdown(report))
    precision_recall_plot(reloaded, held_split, points, out.with_name(out.name.split(".")[0] + "_pr.png"))
    return report


def _ranked(legs: np.ndarray, background: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Legs' and background's margins together from the highest down: (margins, legs among the first
    i + 1), so that precision at cut i is tp[i] / (i + 1)."""
    margins = np.concatenate([legs, background])
    is_leg = np.concatenate([np.ones(len(legs), bool), np.zeros(len(background), bool)])
    order = np.argsort(-margins, kind="stable")
    return margins[order], np.cumsum(is_leg[order])


def precision_recall_curve(
    clf: _lidar_legs.LegClassifier, split: Split, negatives: ds.SegmentSet | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(precision, recall) of every threshold on the held-out margins, from the strictest down; the
    negatives are the split's people-free ones unless given (e.g. its scene background)."""
    mp = clf.margins(split.positives.features)
    mn = clf.margins((split.negatives if negatives is None else negatives).features)
    _margins, tp = _ranked(mp, mn)
    return tp / np.arange(1, len(tp) + 1), tp / max(len(mp), 1)


def precision_recall_plot(clf: _lidar_legs.LegClassifier, split: Split, points: list[dict], path: Path,
                          target: tuple[float, float] = (0.85, 0.90)) -> Path:
    """The held-out precision-recall curve with the report's operating points and the issue's target
    region (recall >= 0.85 with precision >= 0.90), as a PNG beside the report."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    precision, recall = precision_recall_curve(clf, split)
    fig, ax = plt.subplots(figsize=(6.0, 4.5))
    ax.plot(recall, precision, color="tab:blue", lw=1.5,
            label="legs against the people-free held-out scans")
    if len(split.scene_negatives.labels):
        sp, sr = precision_recall_curve(clf, split, split.scene_negatives)
        ax.plot(sr, sp, color="tab:orange", lw=1.5, label="legs against their own scenes' background")
        for pt in points:
            ax.plot(pt["scenes"]["recall"], pt["scenes"]["precision"], "s", color="tab:orange", ms=4)
    ax.fill_between([target[0], 1.0], target[1], 1.0, color="tab:green", alpha=0.15,
                    label=f"target: recall >= {target[0]}, precision >= {target[1]}")
    own = clf.threshold  # the model's own operating point, on both curves
    mp = clf.margins(split.positives.features)
    tp = int((mp > own).sum())
    for negatives in (split.negatives, split.scene_negatives):
        if len(negatives.labels):
            fp = int((clf.margins(negatives.features) > own).sum())
            ax.plot(tp / max(len(mp), 1), _precision(tp, fp), "*", color="black", ms=11, zorder=5)
    ax.plot([], [], "*", color="black", ms=11, label=f"the model's threshold ({own:.2f})")
    for pt in points:
        ax.plot(pt["recall"], pt["precision"], "o", color="tab:red")
        ax.annotate(f"{pt['target_false_per_scan']:g} false/scan", (pt["recall"], pt["precision"]),
                    textcoords="offset points", xytext=(-8, -14), ha="right", fontsize=8)
    ax.set_xlabel("recall (leg segments found)")
    ax.set_ylabel("precision")
    ax.set_xlim(0.4, 1.0)
    ax.set_ylim(0.3, 1.0)
    ax.grid(alpha=0.3)
    ax.set_title("Leg classifier, per segment, on bags it never saw (dots: operating points)", fontsize=10)
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def markdown(r: dict) -> str:
    s = r["held_out"]["segments"]
    sc = r["held_out"]["scenes"]
    cal = r["calibration"]
    d = r["held_out"]["detections"]
    p = r["params"]
    tr = r["training"]
    lines = [
        f"# Leg classifier training report ({r['model']})",
        "",
        "Written by `mmr lidar train`; the numbers are on data the model never saw: the whole bags "
        f"{', '.join(p['holdout_bags'])} and the last {p['negative_holdout_fraction']:.0%} (by time) of each "
        f"topic of {p['negative_bag']}.",
        "",
        "## Per segment, held out (a leg: margin > the calibrated threshold)",
        "",
        "| | predicted leg | predicted not leg |",
        "|---|---|---|",
        f"| leg (segment matched to a label within {p['match_radius']} m) | {s['tp']} | {s['fn']} |",
        f"| not a leg (people-free bag) | {s['fp']} | {s['tn']} |",
        "",
        f"precision **{s['precision']:.3f}**, recall **{s['recall']:.3f}**, F1 **{s['f1']:.3f}**; "
        f"{s['false_per_negative_scan']:.3f} false legs per people-free scan.",
        "",
        "Recall when the threshold is moved to allow a given number of false legs per people-free scan: "
        + ", ".join(
            f"{k}/scan: {v['recall']:.3f} (margin > {v['threshold']:.3f})"
            for k, v in s["recall_at_false_per_scan"].items()
        )
        + ".",
        "",
        f"Threshold {s['threshold']:.3f}, calibrated on the training data alone "
        f"({cal['folds']}-fold, one positive bag with its scenes and a time block of people-free scans out "
        "per fold): the stricter of the one for "
        f"{p['target_false_per_scan']} false legs per people-free scan "
        f"({cal['threshold_for_false_per_scan']:.3f})"
        + (
            f" and the loosest one keeping precision {p['target_scene_precision']} in the fold bags' scenes "
            f"({cal['threshold_for_scene_precision']:.3f})"
            if cal.get("threshold_for_scene_precision") is not None
            else ""
        )
        + f". There it gave recall {cal['validation_recall']:.3f}, precision in the scenes "
        f"{cal['validation_scene_precision']:.3f} and {cal['validation_false_per_scan']:.3f} false legs per "
        "people-free scan.",
        "",
        "## Per segment in the held-out bags' own scenes",
        "",
        "The held-out positive bags' legs against the other segments of the same scans that lie on the "
        "bags' background (walls and furniture of the room around the labelled arc, found by background "
        f"subtraction: the scanner stood still): {sc['tp'] + sc['fn']} legs, {sc['fp'] + sc['tn']} "
        f"background segments in {sc['scans']} scans; {sc['unknown']} segments neither (people outside "
        "the labelled arc, the extraction's cut-out, half-hidden pieces) are not evaluated; "
        f"{sc.get('labelled_on_background', 0)} of the legs stood where the test would call them background "
        "(they stay legs).",
        "",
        f"precision **{sc['precision']:.3f}**, recall **{sc['recall']:.3f}** at the calibrated threshold "
        f"({sc['fp']} false legs, {sc['false_per_scan']:.3f} per scan); precision at recall 0.85: "
        f"**{sc['precision_at_recall_0.85']:.3f}**.",
        "",
        "## Operating points (thresholds from the same cross-validation on training data, for other "
        "targets)",
        "",
        "| target false legs / scan (validation) | margin threshold | precision | recall | "
        "false legs / held-out scan | labels found within the gate | precision in the scenes |",
        "|---|---|---|---|---|---|---|",
        *(
            f"| {o['target_false_per_scan']} | {o['threshold']:.3f} | {o['precision']:.3f} | "
            f"{o['recall']:.3f} | {o['false_per_negative_scan']:.3f} | "
            f"{o['detections']['label_recall']:.3f} | {o['scenes']['precision']:.3f} |"
            for o in r.get("operating_points", [])
        ),
        "",
        "## Detections, held out (as `../shared/checks/lidar_legs_check.py` measures them)",
        "",
        f"leg labels with a detected leg within {p['eval_gate']} m: **{d['label_recall']:.3f}** "
        f"of {d['labels']}; "
        f"false legs per people-free scan: **{d['false_legs_per_negative_scan']:.3f}** "
        f"({d['negative_scans']} scans).",
        "",
        "## Data and parameters",
        "",
        f"- training: {tr['positives']} leg segments ({tr['synthetic_positives']} synthetic), "
        f"{tr['negatives']} background segments ({tr['scene_negatives']} of them from the training bags' "
        f"scenes); labels matched {tr['labels_matched']} of "
        f"{tr['labels_total']}; held out: {r['held_out']['positives']} legs "
        f"({r['held_out']['labels_matched']} of {r['held_out']['labels_total']} labels matched), "
        f"{r['held_out']['negatives']} background segments",
        f"- features ({len(r['features'])}): {', '.join(r['features'])}; ignored by the classifier: "
        f"{', '.join(p['ignored_features']) or 'none'}",
        "- " + ", ".join(f"{k} = {v}" for k, v in p.items() if k not in ("train_bags", "holdout_bags")),
        f"- training bags: {', '.join(p['train_bags'])}",
        f"- model file {r['model_bytes']} bytes; set-up {r['seconds']['sets']} s, "
        f"training {r['seconds']['train']} s",
    ]
    if r.get("ablations"):
        lines += [
            "",
            "## Variants (same held-out data, each with its own calibrated threshold)",
            "",
            "| variant | precision | recall | F1 | false legs / scan | recall at 0.5 false / scan | "
            "precision in the scenes | ... at recall 0.85 |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for a in r["ablations"]:
            lines.append(
                f"| {a['variant']} | {a['precision']:.3f} | {a['recall']:.3f} | {a['f1']:.3f} | "
                f"{a['false_per_negative_scan']:.3f} | "
                f"{a['recall_at_false_per_scan']['0.5']['recall']:.3f} | {a['scenes']['precision']:.3f} | "
                f"{a['scenes']['precision_at_recall_0.85']:.3f} |"
            )
    return "\n".join(lines) + "\n"
