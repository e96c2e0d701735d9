"""Cuts the SSD-MobileNetV2 (Open Images v4) detector out of the unpacked npm package @mediapipe/objectron and
converts it to an ONNX file that Debian's OpenCV 4.6 `dnn` reads.

Run by scripts/vision_model.sh inside a throw-away virtual environment that has tflite2onnx 0.4.1 (which
wants numpy < 2); it is not part of the project's runtime and needs nothing from it.

    python vision_model_convert.py PACKAGE_DIR OUT_ONNX OUT_LABELMAP

Steps (see ../shared/design/VISION_MODEL.md):
  1. read each packed file's byte range from objectron_solution_packed_assets_loader.js and cut the labelmap
     and the .tflite out of objectron_solution_packed_assets.data;
  2. tflite2onnx converts the .tflite (opset 11);
  3. OpenCV 4.6 rejects the opset-11 form of `Clip` (min and max as inputs): each such node is rewritten to
     the opset-10 form (min and max as attributes), read from the constant initialisers it points at.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

LABELMAP = "object_detection_oidv4_labelmap.txt"
TFLITE = "object_detection_ssd_mobilenetv2_oidv4_fp16.tflite"


class ConvertError(RuntimeError):
    pass


def packed_files(package: Path) -> dict[str, tuple[int, int]]:
    """Byte ranges {basename: (start, end)} of the files packed in the .data file, from the loader script."""
    loader = package / "objectron_solution_packed_assets_loader.js"
    text = loader.read_text()
    match = re.search(r"loadPackage\((\{.*?\})\);", text, re.S)
    if not match:
        raise ConvertError(f"{loader}: no loadPackage({{...}}) call with the file list")
    files = json.loads(match.group(1))["files"]
    return {Path(f["filename"]).name: (int(f["start"]), int(f["end"])) for f in files}


def cut(package: Path, name: str, ranges: dict[str, tuple[int, int]]) -> bytes:
    if name not in ranges:
        raise ConvertError(f"{name} is not among the packed files {sorted(ranges)}")
    start, end = ranges[name]
    data = (package / "objectron_solution_packed_assets.data").read_bytes()
    if end > len(data) or start >= end:
        raise ConvertError(f"{name}: range {start}..{end} outside the .data file ({len(data)} bytes)")
    return data[start:end]


def clip_to_opset10(model) -> int:
    """Rewrites Clip(x, min, max) into Clip(x) with min/max attributes, drops unused initialisers and orders
    the rest by name. Returns the number of Clip nodes changed."""
    import numpy as np
    from onnx import helper, numpy_helper

    graph = model.graph
    consts = {init.name: numpy_helper.to_array(init) for init in graph.initializer}
    for node in graph.node:
        if node.op_type == "Constant":
            for attr in node.attribute:
                if attr.name == "value":
                    consts[node.output[0]] = numpy_helper.to_array(attr.t)
    changed = 0
    for node in graph.node:
        if node.op_type != "Clip" or len(node.input) == 1:
            continue
        bounds = {}
        for key, index in (("min", 1), ("max", 2)):
            if len(node.input) > index and node.input[index]:
                name = node.input[index]
                if name not in consts:
                    raise ConvertError(f"Clip node {node.name!r}: its {key} {name!r} is not a constant")
                bounds[key] = float(np.asarray(consts[name]).reshape(-1)[0])
        x = node.input[0]
        del node.input[:]
        node.input.append(x)
        for key, value in bounds.items():
            node.attribute.append(helper.make_attribute(key, value))
        changed += 1
    # drop initialisers nothing reads any more
    used = {name for node in graph.node for name in node.input}
    keep = sorted((init for init in graph.initializer if init.name in used), key=lambda t: t.name)
    del graph.initializer[:]
    graph.initializer.extend(keep)
    # tflite2onnx emits initialisers and value infos in set order: sort them so the file, and its checksum,
    # are the same on every run
    infos = sorted(graph.value_info, key=lambda v: v.name)
    del graph.value_info[:]
    graph.value_info.extend(infos)
    return changed


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    package, out_onnx, out_labels = Path(argv[0]), Path(argv[1]), Path(argv[2])
    import onnx
    import tflite2onnx

    ranges = packed_files(package)
    labels = cut(package, LABELMAP, ranges).decode("utf-8")
    tflite_path = out_onnx.with_suffix(".tflite.tmp")
    tflite_path.write_bytes(cut(package, TFLITE, ranges))
    raw_onnx = out_onnx.with_suffix(".raw.tmp")
    tflite2onnx.convert(str(tflite_path), str(raw_onnx))
    model = onnx.load(str(raw_onnx))
    changed = clip_to_opset10(model)
    tmp = out_onnx.with_suffix(".onnx.tmp")
    onnx.save(model, str(tmp))
    tmp.replace(out_onnx)
    out_labels.write_text(labels)
    tflite_path.unlink()
    raw_onnx.unlink()
    n_labels = len([line for line in labels.splitlines() if line.strip()])
    print(
        f"converted {TFLITE} -> {out_onnx} ({changed} Clip nodes rewritten),"
        f" {n_labels} labels -> {out_labels}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
