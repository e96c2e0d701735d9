"""`mmr lidar`: train the leg classifier, and run the leg/person detector over a bag."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

# `lidar train`'s options that set a TrainParams field of the same name
_TRAIN_PARAMS = (
    "boost_type",
    "weak_count",
    "max_depth",
    "positive_weight",
    "synthetic_per_scan",
    "target_false_per_scan",
    "target_scene_precision",
)


class _TrainDefaults(argparse.HelpFormatter):
    """Appends "(default X)" to each TrainParams option's help, X read from TrainParams() (and the
    module's DEFAULT_DATA / DEFAULT_MODEL for --data / --out), so the help cannot drift from the
    training code. The import happens only when the help is shown: building the parser stays light."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if action.dest not in (*_TRAIN_PARAMS, "data", "out"):
            return text
        from components.lidar_legs_cpp.training import DEFAULT_DATA, DEFAULT_MODEL, TrainParams

        value = {"data": DEFAULT_DATA, "out": DEFAULT_MODEL}.get(action.dest)
        if value is None:
            value = getattr(TrainParams(), action.dest)
        return f"{text} (default {str(value).replace('%', '%%')})"  # argparse %-formats the help


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("lidar", help="LIDAR leg and person detector: train, detect-bag")
    sub = p.add_subparsers(dest="lidar_command", metavar="ACTION", required=True)

    # defaults are TrainParams' (components/lidar_legs_cpp/training.py), resolved in the handler (and in
    # the help, by _TrainDefaults) so that building the parser imports nothing heavy
    t = sub.add_parser(
        "train",
        formatter_class=_TrainDefaults,
        help="train the AdaBoost leg classifier on leg_tracker's labelled real scans",
        description="Builds the training set (segments matched to leg labels; background from "
        "the people-free bag and from the positive bags' own scenes), holds out whole bags, trains "
        "cv::ml::Boost, writes the model and a report (<model>_report.md/.json) beside it.",
    )
    t.add_argument(
        "--data",
        type=Path,
        default=None,
        help="leg_tracker data folder",
    )
    t.add_argument(
        "--out",
        type=Path,
        default=None,
        help="model file",
    )
    t.add_argument(
        "--boost-type", choices=["gentle", "real", "discrete"], default=None, help="boosting variant"
    )
    t.add_argument("--weak-count", type=int, default=None, help="boosting rounds")
    t.add_argument("--max-depth", type=int, default=None, help="depth of each weak tree")
    t.add_argument(
        "--positive-weight",
        type=float,
        default=None,
        help="weight of a leg sample relative to a background one",
    )
    t.add_argument(
        "--synthetic-per-scan",
        type=float,
        default=None,
        help="synthetic leg pairs drawn into each training background scan",
    )
    t.add_argument(
        "--target-false-per-scan",
        type=float,
        default=None,
        help="false legs per people-free scan, in cross-validation on the training data, that the "
        "calibrated threshold allows",
    )
    t.add_argument(
        "--target-scene-precision",
        type=float,
        default=None,
        help="precision of legs against their own scenes' background, in cross-validation on the training "
        "bags, that the calibrated threshold keeps (0: only --target-false-per-scan decides)",
    )
    t.add_argument(
        "--ignore-jumps", action="store_true", help="keep the classifier off the jump-distance features"
    )
    t.add_argument(
        "--no-scene-background",
        action="store_true",
        help="train on the people-free bag's background only, not also on the background of the "
        "positive bags' scenes (the report still evaluates the held-out scenes)",
    )
    t.add_argument("--no-ablations", action="store_true", help="skip the variants table of the report")
    t.set_defaults(handler=_train)

    b = sub.add_parser(
        "detect-bag",
        help="detect legs and persons in every scan of a ROS1/ROS2 bag (JSON lines)",
        description='One line per scan: {"t": stamp, "legs": [{"x","y","score"}], '
        '"persons": [{"x","y","score"}]}, laser frame, metres.',
    )
    b.add_argument("bag", type=Path, help="ROS1 .bag file or ROS2 bag folder")
    b.add_argument("--topic", default="/scan", help="sensor_msgs/LaserScan topic (default /scan)")
    b.add_argument("--out", type=Path, default=None, help="output file (default: standard output)")
    b.add_argument("--model", type=Path, default=None, help="model file (default: the committed model)")
    b.add_argument(
        "--threshold",
        type=float,
        default=None,
        help="margin threshold of a leg (default: the model's calibrated threshold)",
    )
    b.set_defaults(handler=_detect_bag)


def _train(args: argparse.Namespace) -> int:
    from components.lidar_legs_cpp.training import DEFAULT_DATA, DEFAULT_MODEL, TrainParams, run

    given = {name: getattr(args, name) for name in _TRAIN_PARAMS if getattr(args, name) is not None}
    if args.ignore_jumps:
        given["ignored_features"] = ["jump_before", "jump_after"]
    if args.no_scene_background:
        given["scene_background"] = False
    args.out = args.out or DEFAULT_MODEL
    args.data = args.data or DEFAULT_DATA
    try:
        p = TrainParams(**given)  # checks the values' ranges
        report = run(args.data, args.out, p, ablations=not args.no_ablations)
    except (FileNotFoundError, ValueError, RuntimeError) as err:
        print(f"mmr lidar train: {err}", file=sys.stderr)
        return 1
    s = report["held_out"]["segments"]
    d = report["held_out"]["detections"]
    print(f"model {args.out} ({report['model_bytes']} bytes)")
    print(
        f"held out, per segment: precision {s['precision']:.3f} recall {s['recall']:.3f} F1 {s['f1']:.3f} "
        f"(TP {s['tp']} FP {s['fp']} FN {s['fn']} TN {s['tn']})"
    )
    sc = report["held_out"]["scenes"]
    print(
        f"held out, per segment in the positive bags' own scenes: precision {sc['precision']:.3f} "
        f"recall {sc['recall']:.3f} (TP {sc['tp']} FP {sc['fp']} against {sc['fp'] + sc['tn']} background "
        f"segments; {sc['unknown']} unknown ones not evaluated); precision at recall 0.85 "
        f"{sc['precision_at_recall_0.85']:.3f}"
    )
    print(
        f"held out, detections: label recall {d['label_recall']:.3f} at 0.10 m, "
        f"{d['false_legs_per_negative_scan']:.3f} false legs per people-free scan"
    )
    return 0


def _detect_bag(args: argparse.Namespace) -> int:
    from components.lidar_legs_cpp.bags import BagError, iter_scans
    from components.lidar_legs_cpp.detector import DEFAULT_MODEL, LegDetector, ModelError

    try:
        det = LegDetector(args.model or DEFAULT_MODEL, margin_threshold=args.threshold)
    except (ModelError, ValueError) as err:  # ValueError: a threshold that is no finite number
        print(f"mmr lidar detect-bag: {err}", file=sys.stderr)
        return 1
    # written beside the output and moved over it at the end, so that a failed run leaves the old one
    partial = Path(f"{args.out}.partial") if args.out else None
    try:
        out = partial.open("w") if partial else sys.stdout
    except OSError as err:
        print(f"mmr lidar detect-bag: cannot write {args.out}: {err.strerror or err}", file=sys.stderr)
        return 1
    n = bad = 0
    done = False
    try:
        for scan in iter_scans(args.bag, args.topic):
            try:
                d = det.detect(
                    scan.ranges, scan.angle_min, scan.angle_increment, scan.range_min, scan.range_max
                )
                line = d.to_json(scan.t)
            except ValueError as err:  # a scan with unusable geometry: an empty line of detections
                bad += 1
                print(f"mmr lidar detect-bag: scan at t={scan.t}: {err}", file=sys.stderr)
                line = {"t": scan.t, "legs": [], "persons": [], "error": str(err)}
            out.write(json.dumps(line) + "\n")
            n += 1
        if partial:
            out.close()  # flushes the last lines: a full disk shows here, inside the try
        done = True
    except BagError as err:
        print(f"mmr lidar detect-bag: {err}", file=sys.stderr)
        return 1
    except OSError as err:  # the output: a full disk, a vanished folder
        print(f"mmr lidar detect-bag: cannot write {args.out or 'stdout'}: {err.strerror or err}",
              file=sys.stderr)
        return 1
    finally:
        if partial:
            out.close()
            if done:
                partial.replace(args.out)
            else:
                partial.unlink(missing_ok=True)
    print(f"{n} scans ({bad} unusable) from {args.bag} {args.topic}", file=sys.stderr)
    return 0
