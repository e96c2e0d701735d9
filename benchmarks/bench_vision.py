"""Benchmark of the vision core (issue 5), on one core (OpenCV's threads set to 1 for the measurement):

- detector: ms per 640x480 frame (the SSD forward pass, anchor decoding and NMS), target < 40 ms; the ratio
  is against that target, and against the same network with OpenCV's default threads;
- 3D box extraction: ms per box (C++/PCL) beside the same steps in numpy (components/vision/baseline.py) on
  the same boxes, target < 5 ms; the two boxes' centres must agree;
- face encoding: ms per face (dlib's HOG detector, landmarks and 128-D encoder), reported.

Real frames from ../shared/data/rgbd when present, synthetic depth otherwise.

    .venv/bin/python -m benchmarks vision
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "rgbd"
K = (525.0, 525.0, 319.5, 239.5)


def timed(fn: Callable[[], object], repeat: int, *, best: bool = False) -> float:
    """Median (or, with `best`, the least) seconds of `repeat` calls, after one warm-up call. The least is
    the cost without the other processes of a shared machine; the median is what a busy robot sees."""
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times) if best else statistics.median(times)


def boxes_and_depth() -> list[tuple[np.ndarray, float, tuple[float, float, float, float], str]]:
    from components.vision import _vision
    from components.vision.synthetic import pixel_box, render

    if not DATA.is_dir():
        chair = ((1.8, -0.15, -0.5), (2.2, 0.35, 0.1))
        d = render([chair], wall=3.5, floor=-0.5, holes=0.1)
        return [(d, 1000.0, tuple(pixel_box(*chair, margin=0.15)), "synthetic chair")]
    cases = [
        (
            "tum_rgbd_desk_chairs/TUM_depth.png",
            5000.0,
            "TUM",
            [(12, 247, 252, 479), (20, 148, 625, 442), (377, 209, 524, 432)],
        ),
        ("redwood_livingroom_chair/depth_00000.png", 1000.0, "living room", [(315, 95, 610, 391)]),
        (
            "pcl_five_people/five_people_depth_mm.png",
            1000.0,
            "five people",
            [
                (278, 89, 378, 451),
                (368, 98, 468, 457),
                (9, 69, 152, 477),
                (128, 87, 252, 471),
                (462, 49, 607, 480),
            ],
        ),
    ]
    out = []
    for path, scale, name, boxes in cases:
        d = _vision.read_depth(str(DATA / path))
        out += [(d, scale, b, f"{name} box {i}") for i, b in enumerate(boxes)]
    return out


def bench_detector() -> None:
    from components.vision import _vision
    from components.vision.pipeline import ModelMissingError, ObjectPipeline
    from components.vision.settings import VisionConfig
    from mmr.config import load

    try:
        pipe = ObjectPipeline(load(ROOT / "etc" / "vision.toml", VisionConfig))
    except ModelMissingError as err:
        print(f"detector: skipped ({err})")
        return
    if DATA.is_dir():
        rgb = _vision.read_image(str(DATA / "tum_rgbd_desk_chairs" / "TUM_color.png"))
    else:
        rgb = np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    _vision.set_num_threads(-1)
    multi = timed(lambda: pipe.detect(rgb), 10)
    _vision.set_num_threads(1)
    one = timed(lambda: pipe.detect(rgb), 20)
    least = timed(lambda: pipe.detect(rgb), 20, best=True)
    print(
        f"detector, 640x480 frame, one core: median {one * 1e3:.1f} ms, best {least * 1e3:.1f} ms "
        f"(target 40 ms: median {one / 0.040:.2f} x, best {least / 0.040:.2f} x the target); "
        f"{multi * 1e3:.1f} ms with OpenCV's default threads (one core / default = {one / multi:.2f})"
    )


def bench_boxes() -> None:
    from components.vision import _vision
    from components.vision.baseline import extract_box_numpy
    from components.vision.pipeline import box_params
    from components.vision.settings import BoxSection

    _vision.set_num_threads(1)
    p = box_params(BoxSection())
    # the completion with a depth prior (step 8): its cost against the same boxes without one
    q = box_params(BoxSection())
    q.prior_depth = 0.3
    cpp_t, np_t, prior_t, worst = [], [], [], 0.0
    for depth, scale, box, name in boxes_and_depth():
        c = _vision.extract_box(depth, scale, K, box, p)
        ref = extract_box_numpy(depth, scale, K, box, p)
        if c is None or ref is None:
            print(f"  {name}: no box (C++ {c is not None}, numpy {ref is not None})")
            continue
        worst = max(worst, float(np.abs(np.asarray(c.center) - ref[0]).max()))
        cpp_t.append(timed(lambda d=depth, s=scale, b=box: _vision.extract_box(d, s, K, b, p), 30))
        np_t.append(timed(lambda d=depth, s=scale, b=box: extract_box_numpy(d, s, K, b, p), 5))
        prior_t.append(timed(lambda d=depth, s=scale, b=box: _vision.extract_box(d, s, K, b, q), 30))
        print(f"  {name}: C++ {cpp_t[-1] * 1e3:.2f} ms, numpy {np_t[-1] * 1e3:.1f} ms")
    if cpp_t:
        c, n = statistics.mean(cpp_t), statistics.mean(np_t)
        print(
            f"3D box extraction: {c * 1e3:.2f} ms per box in C++ (target 5 ms: {c / 0.005:.2f} x the target),"
            " "
            f"numpy {n * 1e3:.1f} ms; numpy / C++ = {n / c:.1f}; centres agree to {worst * 100:.1f} cm"
        )
        w = statistics.mean(prior_t)
        print(f"  with a 0.3 m depth prior: {w * 1e3:.2f} ms per box; with / without = {w / c:.2f}")


def bench_faces() -> None:
    photos = DATA / "faces_obama_biden"
    if not photos.is_dir():
        print("face encoding: skipped (no photos)")
        return
    import dlib

    from components.vision.facerec import FaceEncoder

    enc = FaceEncoder()
    for name in ("obama_small.jpg", "two_people.jpg"):
        img = dlib.load_rgb_image(str(photos / name))
        small = np.ascontiguousarray(img)
        if max(small.shape[:2]) > enc.max_side:
            small = np.ascontiguousarray(dlib.resize_image(small, enc.max_side / max(small.shape[:2])))
        rects = enc._detector(small, enc.upsample)
        detect = timed(lambda i=small: enc._detector(i, enc.upsample), 3)

        def encode_all(i: np.ndarray = small, rs: object = rects) -> None:
            for r in rs:  # type: ignore[attr-defined]
                enc._encoder.compute_face_descriptor(i, enc._shape(i, r), enc.jitters)

        per_face = timed(encode_all, 5) / max(len(rects), 1)
        print(
            f"face encoding, {name} ({img.shape[1]}x{img.shape[0]}, {len(rects)} faces): HOG face detection "
            f"{detect * 1e3:.0f} ms per image, landmarks + 128-D encoding {per_face * 1e3:.1f} ms per face "
            f"(detection / encoding = {detect / per_face:.1f})"
        )


def main() -> None:
    bench_detector()
    bench_boxes()
    bench_faces()


if __name__ == "__main__":
    main()
