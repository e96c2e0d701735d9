"""`mmr vision`: the vision core on files.

mmr vision detect --color C.png --depth D.png --depth-scale S --intrinsics fx,fy,cx,cy [--json]
                  [--annotated OUT.png] [--config etc/vision.toml]
    objects with type, score, 3D centre and extents in the camera frame (REP-103: x forward, y left,
    z up; metres). --json prints {"frame": "camera", "objects": [{"type", "label", "score", "box",
    "center", "extent", "error", "median_depth", "points"}], "dropped": {reason: n}}.
mmr vision enroll PHOTOS_DIR [--gallery models/faces_gallery.npz]
    builds the face gallery from PHOTOS_DIR/<person>/<photos> (dlib's 128-D encodings).
mmr vision faces PHOTO [--gallery ...] [--threshold 0.6] [--json]
    recognises the faces in a photo against the gallery (unknown beyond the threshold).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from mmr.commands import positive_number

DEFAULT_CONFIG = "etc/vision.toml"
DEFAULT_FACES_CONFIG = "etc/faces.toml"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "vision",
        help="vision on files: detect objects in 3D, enrol and recognise faces",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="vision_command", metavar="SUBCOMMAND", required=True)

    d = sub.add_parser("detect", help="objects with 3D boxes in a colour + depth image pair")
    d.add_argument("--color", required=True, type=Path, help="colour image (any format OpenCV reads)")
    d.add_argument(
        "--depth", required=True, type=Path, help="16-bit depth PNG registered to the colour image"
    )
    d.add_argument(
        "--depth-scale", required=True, type=positive_number, help="depth units per metre (1000 mm, TUM 5000)"
    )
    d.add_argument("--intrinsics", required=True, help="fx,fy,cx,cy in pixels")
    d.add_argument(
        "--pitch",
        type=float,
        default=None,
        help="camera pitch in rad (positive looks down) for the floor's direction; default: "
        "level camera (the floor search tolerates [box] floor_max_tilt)",
    )
    d.add_argument("--config", type=Path, default=None, help=f"vision config (default {DEFAULT_CONFIG})")
    d.add_argument("--json", action="store_true", help="print JSON")
    d.add_argument("--annotated", type=Path, help="write the colour image with the boxes to this file")
    d.set_defaults(handler=_detect)

    e = sub.add_parser("enroll", help="build the face gallery from a folder of photos per person")
    e.add_argument("photos", type=Path, help="folder with one sub-folder of photos per person")
    e.add_argument("--gallery", type=Path, default=None, help="output (default [recogniser] gallery)")
    e.set_defaults(handler=_enroll)

    f = sub.add_parser("faces", help="recognise the faces in a photo against the gallery")
    f.add_argument("photo", type=Path)
    f.add_argument("--gallery", type=Path, default=None, help="gallery (default [recogniser] gallery)")
    f.add_argument("--threshold", type=float, default=None, help="distance threshold (default from config)")
    f.add_argument("--json", action="store_true")
    f.set_defaults(handler=_faces)


def _parse_intrinsics(text: str) -> tuple[float, float, float, float]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 4:
        raise ValueError(f"--intrinsics {text!r}: expected fx,fy,cx,cy (four numbers)")
    return values  # type: ignore[return-value]


def _load_config(config_type: type, default: str, name: str, path: Path | None = None) -> Any:
    """`path` loaded as `config_type`; without one, `default` if it is there, else the built-in defaults
    under component name `name` (a `path` given that is missing is an error)."""
    from components.vision.settings import resolve
    from mmr.config import ComponentSection, load

    file = path or resolve(default)
    if path is None and not file.is_file():
        return config_type(component=ComponentSection(name=name))
    return load(file, config_type)


def _detect(args: argparse.Namespace) -> int:
    from components.vision import _vision
    from components.vision.pipeline import ModelMissingError, ObjectPipeline, VisionInputError, camera_up
    from components.vision.settings import VisionConfig
    from mmr.config import ConfigError

    try:
        intrinsics = _parse_intrinsics(args.intrinsics)
        cfg = _load_config(VisionConfig, DEFAULT_CONFIG, "vision", args.config)
        if args.pitch is not None and not -math.pi / 2 <= args.pitch <= math.pi / 2:  # also NaN, inf
            raise ValueError(f"--pitch {args.pitch}: a camera's pitch lies in [-pi/2, pi/2] rad")
        up = camera_up(args.pitch, 0.0) if args.pitch is not None else (0.0, 0.0, 1.0)
        pipe = ObjectPipeline(cfg, up=up)
        rgb = _vision.read_image(str(args.color))
        depth = _vision.read_depth(str(args.depth))
        found = pipe.detect_and_locate(rgb, depth, args.depth_scale, intrinsics)
    except (ModelMissingError, ConfigError, VisionInputError, ValueError, RuntimeError) as err:
        print(f"mmr vision detect: {err}", file=sys.stderr)
        return 1
    objects = [
        {
            "type": o.type,
            "label": o.label,
            "score": round(o.score, 4),
            "box": [round(v, 1) for v in o.box],
            "center": [round(v, 4) for v in o.center],
            "extent": [round(v, 4) for v in o.extent],
            "error": [round(v, 4) for v in o.error],
            "median_depth": round(o.median_depth, 4),
            "points": o.points,
        }
        for o in found.objects
    ]
    if args.annotated:
        labels = [(o.box, f"{o.type} {o.score:.2f} {o.center[0]:.2f}m") for o in found.objects]
        try:
            _vision.write_annotated(str(args.annotated), rgb, labels)
        except RuntimeError as err:
            print(f"mmr vision detect: {err}", file=sys.stderr)
            return 1
    if args.json:
        print(
            json.dumps(
                {
                    "frame": "camera",
                    "axes": "x forward, y left, z up (REP-103), metres",
                    "objects": objects,
                    "dropped": dict(found.dropped),
                }
            )
        )
        return 0
    print(f"{len(objects)} objects (camera frame: x forward, y left, z up; metres)")
    for o in objects:
        c, e = o["center"], o["extent"]
        print(
            f"  {o['type']:<8} {o['label']:<10} {o['score']:.2f}"
            f"  centre ({c[0]:6.2f}, {c[1]:6.2f}, {c[2]:6.2f})"
            f"  extent ({e[0]:.2f}, {e[1]:.2f}, {e[2]:.2f})"
        )
    if found.dropped:
        print("  dropped: " + ", ".join(f"{k} {v}" for k, v in sorted(found.dropped.items())))
    return 0


def _enroll(args: argparse.Namespace) -> int:
    from components.vision.facerec import FaceError, enroll
    from components.vision.settings import FacesConfig, resolve

    faces_cfg = _load_config(FacesConfig, DEFAULT_FACES_CONFIG, "faces")
    gallery_path = args.gallery or resolve(faces_cfg.recogniser.gallery)
    notes: list[str] = []
    try:
        gallery = enroll(args.photos, log=notes)
    except FaceError as err:
        print(f"mmr vision enroll: {err}", file=sys.stderr)
        return 1
    for note in notes:
        print(f"  note: {note}", file=sys.stderr)
    gallery.save(gallery_path)
    people = sorted(set(gallery.names))
    print(
        f"enrolled {len(gallery.names)} photos of {len(people)} people ({', '.join(people)})"
        f" -> {gallery_path}"
    )
    return 0


def _faces(args: argparse.Namespace) -> int:
    import dlib

    from components.vision.facerec import FaceError, FaceRecogniser
    from components.vision.settings import FacesConfig, resolve

    rcfg = _load_config(FacesConfig, DEFAULT_FACES_CONFIG, "faces").recogniser
    try:
        rec = FaceRecogniser.from_gallery(
            args.gallery or resolve(rcfg.gallery),
            threshold=args.threshold if args.threshold is not None else rcfg.threshold,
            upsample=rcfg.upsample,
            jitters=rcfg.jitters,
        )
        image = dlib.load_rgb_image(str(args.photo))
        faces = rec.recognise(image)
    except (FaceError, RuntimeError) as err:
        print(f"mmr vision faces: {err}", file=sys.stderr)
        return 1
    rows = [
        {
            "identity": f.identity,
            "score": round(f.score, 4),
            "distance": round(f.distance, 4),
            "box": [round(v, 1) for v in f.box],
        }
        for f in faces
    ]
    if args.json:
        print(json.dumps({"faces": rows}))
    else:
        print(f"{len(rows)} faces")
        for r in rows:
            print(
                f"  {r['identity']:<12} score {r['score']:.2f}  distance {r['distance']:.2f}  box {r['box']}"
            )
    return 0
