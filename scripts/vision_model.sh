#!/usr/bin/env bash
# Obtains the vision detector model: the SSD-MobileNetV2 (Open Images v4: Person, Chair, Table, Desk, ...) of the
# npm package @mediapipe/objectron, converted to ONNX for OpenCV 4.6 dnn (see docs/vision.md and
# scripts/vision_model_convert.py). Run by scripts/setup.sh; the components never download anything.
#
#   models/ssd_mobilenetv2_oidv4.onnx   the detector (about 20 MB, gitignored)
#   models/oidv4_labelmap.txt           its 24 class names, index 0 = background
#
# Cached: returns at once when both files are there with the expected checksums. Otherwise it fetches the
# tarball with `npm pack` (checksummed), cuts the .tflite out of the packed assets, converts it with
# tflite2onnx in a throw-away virtual environment under build/ and checks the result's checksum.
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGE="@mediapipe/objectron@0.4.1675468480"
TGZ_SHA256=fc3e37b326b05e8f596099c90b3e0931b05a56cd3160b9ac450b621794bac94c
ONNX=models/ssd_mobilenetv2_oidv4.onnx
ONNX_SHA256=37b5cbe6d52563e0ff633b63742b6ab43908f9f1a0a5d2081b0b7406ba58f9e8
LABELS=models/oidv4_labelmap.txt
LABELS_SHA256=c148336a65f673013609a923fdcbdeec0f49df935045029c3746a3828a0e80e0
# The converter's own environment, pinned: these versions give the checksum above.
CONVERTER_PACKAGES=("tflite2onnx==0.4.1" "numpy>=1.26,<2" "onnx==1.23.2" "tflite==2.18.0")
work=build/vision_model

say() { printf '\033[1;34m[vision_model]\033[0m %s\n' "$*"; }
sha_ok() { [[ -f $1 ]] && [[ $(sha256sum "$1" | cut -d' ' -f1) == "$2" ]]; }

if sha_ok "$ONNX" "$ONNX_SHA256" && sha_ok "$LABELS" "$LABELS_SHA256"; then
  exit 0
fi

say "building $ONNX from npm $PACKAGE"
command -v npm >/dev/null || { echo "vision_model: npm is needed (apt-get install npm)" >&2; exit 1; }
mkdir -p "$work" models
tgz=$work/mediapipe-objectron-0.4.1675468480.tgz
if ! sha_ok "$tgz" "$TGZ_SHA256"; then
  rm -f "$tgz"
  (cd "$work" && npm pack --silent "$PACKAGE" >/dev/null)
  sha_ok "$tgz" "$TGZ_SHA256" || {
    echo "vision_model: $tgz does not have the expected sha256 $TGZ_SHA256" >&2; exit 1; }
fi
rm -rf "$work/package"
tar -xzf "$tgz" -C "$work"

if [[ ! -x $work/venv/bin/python ]] || ! "$work/venv/bin/python" -c 'import tflite2onnx, onnx' 2>/dev/null; then
  say "creating the converter's throw-away environment in $work/venv"
  rm -rf "$work/venv"
  python3 -m venv "$work/venv"
  "$work/venv/bin/python" -m pip install -q --disable-pip-version-check "${CONVERTER_PACKAGES[@]}"
fi
# tflite2onnx warns once per fp16 tensor ("float16 not supported/tested yet"); the converted float32 graph
# is checked by its checksum here and against the detector's known output by the tests.
"$work/venv/bin/python" scripts/vision_model_convert.py "$work/package" "$ONNX" "$LABELS" 2>"$work/convert.log" \
  || { tail -20 "$work/convert.log" >&2; exit 1; }
for f in "$ONNX:$ONNX_SHA256" "$LABELS:$LABELS_SHA256"; do
  if ! sha_ok "${f%%:*}" "${f#*:}"; then
    echo "vision_model: ${f%%:*} has sha256 $(sha256sum "${f%%:*}" | cut -d' ' -f1), expected ${f#*:}" >&2
    echo "  (a different converter version?  see $work/convert.log)" >&2
    exit 1
  fi
done
rm -rf "$work/package"
say "ready: $ONNX (sha256 ${ONNX_SHA256:0:12}...)"
