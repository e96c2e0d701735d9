"""`mmr vision detect` as a user runs it (JSON contract of ../shared/checks/vision_check.py, the annotated
image, errors), and the model set-up's cache (scripts/vision_model.sh)."""

from __future__ import annotations

import hashlib
import json
import re
import subprocess
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "rgbd"
MODEL = ROOT / "models" / "ssd_mobilenetv2_oidv4.onnx"
MMR = ROOT / ".venv" / "bin" / "mmr"
TUM = DATA / "tum_rgbd_desk_chairs"

needs_model = pytest.mark.skipif(
    not MODEL.is_file(), reason=f"detector model {MODEL} missing: run `make setup`"
)
needs_tum = pytest.mark.skipif(not TUM.is_dir(), reason=f"TUM frame not found at {TUM}")
# the TUM frame's files, depth scale and intrinsics, as `mmr vision detect` takes them
TUM_FRAME = ["--color", str(TUM / "TUM_color.png"), "--depth", str(TUM / "TUM_depth.png"),
             "--depth-scale", "5000", "--intrinsics", "525,525,319.5,239.5"]


def detect(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(MMR), "vision", "detect", *args], capture_output=True, text=True, timeout=120, cwd=ROOT
    )


@needs_model
@needs_tum
def test_detect_json_and_annotated_image(tmp_path: Path) -> None:
    out = tmp_path / "annotated.png"
    p = detect(*TUM_FRAME, "--json", "--annotated", str(out))
    assert p.returncode == 0, p.stderr
    data = json.loads(p.stdout)
    assert data["frame"] == "camera"
    chairs = sorted(o["center"][0] for o in data["objects"] if o["type"] == "chair")
    assert len(chairs) == 2 and 1.3 <= chairs[0] <= 2.8 and 1.7 <= chairs[1] <= 3.0
    for o in data["objects"]:
        assert set(o) >= {"type", "label", "score", "box", "center", "extent", "error"}
        assert len(o["center"]) == 3 and len(o["extent"]) == 3
    assert out.is_file() and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the human-readable form names the frame and lists the same objects
    p = detect(*TUM_FRAME)
    assert p.returncode == 0 and "camera frame" in p.stdout and p.stdout.count("chair ") == 2


@needs_tum
def test_detect_errors_name_what_is_wrong(tmp_path: Path) -> None:
    base = TUM_FRAME[:6]  # without the intrinsics
    p = detect(*base, "--intrinsics", "525,525,319.5")
    assert p.returncode == 1 and "fx,fy,cx,cy" in p.stderr
    p = detect("--color", str(tmp_path / "none.png"), *base[2:], "--intrinsics", "525,525,319.5,239.5")
    assert p.returncode == 1 and "none.png" in p.stderr
    p = detect(*TUM_FRAME[:3], str(TUM / "TUM_color.png"), *TUM_FRAME[4:])  # a colour image as depth
    assert p.returncode == 1 and "16-bit" in p.stderr
    cfg = tmp_path / "vision.toml"
    cfg.write_text(
        (ROOT / "etc" / "vision.toml")
        .read_text()
        .replace('model = "models/ssd_mobilenetv2_oidv4.onnx"', f'model = "{tmp_path / "missing.onnx"}"')
    )
    p = detect(*base, "--intrinsics", "525,525,319.5,239.5", "--config", str(cfg))
    assert p.returncode == 1 and "make setup" in p.stderr and "missing.onnx" in p.stderr


@needs_model
def test_model_setup_is_cached_and_checksummed() -> None:
    script = (ROOT / "scripts" / "vision_model.sh").read_text()
    expected = re.search(r"^ONNX_SHA256=([0-9a-f]{64})$", script, re.M).group(1)
    assert hashlib.sha256(MODEL.read_bytes()).hexdigest() == expected
    t0 = time.monotonic()
    p = subprocess.run(
        [str(ROOT / "scripts" / "vision_model.sh")], capture_output=True, text=True, timeout=60
    )
    assert p.returncode == 0 and p.stdout == "" and time.monotonic() - t0 < 1.0, p
