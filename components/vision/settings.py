"""The vision configuration (`etc/vision.toml`, `etc/faces.toml`), declared once with units and defaults.

Tables of the object component (`python -m components.vision etc/vision.toml`), beside the runtime's
`[component]` and `[transport]` (see `mmr.config`):

    [detector]      the SSD model: files, input, scaling, class names' thresholds, NMS, anchors
    [box]           3D box extraction from depth (components/vision/include/vision/box3d.hpp)
    [box.types.X]   per-type overrides of [box] (X: an output type such as "chair")
    [types]         detector class name -> output type; classes not listed are not reported
    [limits.X]      per-type plausible sizes: a 3D box outside them is not an X and is dropped
    [camera]        input streams, the camera's mounting on the robot
    [output]        generator name, fixed frame, confidences, odometry use

The face component (`etc/faces.toml`) has `[camera]`, `[box]`, `[output]` and `[recogniser]`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import msgspec

from mmr.config import ComponentConfig, Finite, Fraction, KeySegment, NonNegative, Positive, invalid_key

PROJECT_ROOT = Path(__file__).resolve().parents[2]


class AnchorSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """SSD anchor generation (MediaPipe's SsdAnchorsCalculator); defaults: the OIDv4 SSD-MobileNetV2."""

    min_scale: Positive = 0.2  # anchor scale of the first layer, fraction of the input
    max_scale: Positive = 0.95  # ... and of the last layer
    strides: list[int] = msgspec.field(
        default_factory=lambda: [16, 32, 64, 128, 256, 512]
    )  # input px per cell
    aspect_ratios: list[float] = msgspec.field(default_factory=lambda: [1.0, 2.0, 0.5, 3.0, 0.3333])
    interpolated_scale_aspect_ratio: float = 1.0  # one more anchor per cell between scales; <= 0: none
    reduce_boxes_in_lowest_layer: bool = (
        True  # the lowest layer: 3 anchors per cell (0.1 @ 1, then 2 and 0.5)
    )
    anchor_offset_x: Fraction = 0.5  # anchor centre within its cell
    anchor_offset_y: Fraction = 0.5
    fixed_anchor_size: bool = False


class CoderSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """How raw box encodings decode against anchors (the TF Object Detection API's box coder)."""

    y_scale: Positive = 10.0
    x_scale: Positive = 10.0
    h_scale: Positive = 5.0
    w_scale: Positive = 5.0
    yx_order: bool = True  # encodings are (yc, xc, h, w); false: (xc, yc, w, h)


class DetectorSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """The 2D detector: any SSD that OpenCV's dnn reads (components/vision/include/vision/detector.hpp)."""

    model: str = "models/ssd_mobilenetv2_oidv4.onnx"  # relative paths: to the project root; made by setup
    model_config: str = ""  # a text graph for formats that need one (Caffe .prototxt), else empty
    labels: str = "models/oidv4_labelmap.txt"  # class names, one a line, index 0 the background
    output_format: Literal["raw_anchors", "detection_output"] = "raw_anchors"
    input_width: Annotated[int, msgspec.Meta(ge=1)] = 300  # pixels; the image is stretched (no letterbox)
    input_height: Annotated[int, msgspec.Meta(ge=1)] = 300
    scale: float = 0.00784313725490196  # input = (pixel - mean) * scale: 1/127.5 maps [0, 255] to [-1, 1]
    mean: float = 127.5
    model_wants_bgr: bool = False  # the OIDv4 SSD takes RGB
    default_threshold: Fraction = 0.5  # score threshold of classes not in `thresholds` (MediaPipe: 0.5)
    # Per-class thresholds by class name. People score only 0.25-0.31 with this model where chairs score
    # 0.5-0.7 (../shared/design/VISION_MODEL.md): Person at 0.2 finds all five of the PCL people frame.
    thresholds: dict[str, float] = msgspec.field(default_factory=lambda: {"Person": 0.2})
    nms_iou: Annotated[float, msgspec.Meta(gt=0.0, le=1.0)] = 0.5  # per-class NMS overlap (IoU)
    nms_across_classes: bool = False
    # Classes that [types] maps to one output type share one NMS: the OIDv4 model boxes a desk as both
    # "Desk" and "Table" (both `table`), which would otherwise be two tables in one place.
    nms_by_type: bool = True
    max_detections: Annotated[int, msgspec.Meta(ge=1)] = 100
    score_activation: Literal["sigmoid", "softmax", "none"] = "sigmoid"
    box_output: str = ""  # output layer names; empty: the model's two outputs, told apart by shape
    score_output: str = ""
    num_threads: int = -1  # OpenCV threads for inference (-1: OpenCV's default; 1: one core)
    anchors: AnchorSection = msgspec.field(default_factory=AnchorSection)
    coder: CoderSection = msgspec.field(default_factory=CoderSection)


Shrink = Annotated[float, msgspec.Meta(ge=0.0, lt=0.5)]
ClusterPoints = Annotated[int, msgspec.Meta(ge=1)]


class BoxOverride(msgspec.Struct, kw_only=True, forbid_unknown_fields=True, omit_defaults=True):
    """Per-type changes to `[box]` (unset keys keep the `[box]` value)."""

    # the same bounds as in `[box]`: a bad override is named at load, not an error on every detection
    shrink: Shrink | None = None
    merge_distance: NonNegative | None = None
    cluster_tolerance: Positive | None = None
    min_cluster_points: ClusterPoints | None = None
    centre_weight: Fraction | None = None
    floor_min_fraction: Fraction | None = None
    # Metres: the type's typical extent along the viewing ray (a person's torso 0.3, a chair 0.5, a table
    # 0.8). A depth camera sees the near surface only; when the visible extent along the ray is smaller,
    # the centre moves back along the ray by half the missing depth and the box is completed to this depth
    # (box3d.hpp, step 8). Unset or 0: no completion, the visible box as it is.
    depth: Annotated[float, msgspec.Meta(ge=0.0)] | None = None
    # Metres: how much the type's depth varies (full width; a torso 0.2-0.4 m deep: 0.2). The completed
    # box's error along the ray counts only this part of the prior as unknown. Unset: the whole prior
    # (error = half the completed extent + depth noise).
    depth_error: Annotated[float, msgspec.Meta(ge=0.0)] | None = None


class BoxSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """3D box extraction (the steps and the reasons for each default: vision/box3d.hpp)."""

    min_depth: NonNegative = 0.3  # metres; nearer depth is invalid
    max_depth: Positive = 8.0  # metres; farther depth is invalid
    shrink: Shrink = 0.05  # fraction of the 2D box cut off each side
    max_samples: Annotated[int, msgspec.Meta(ge=0)] = 4000  # depth pixels read per box at most (0: all)
    floor_min_fraction: Fraction = 0.05  # floor removal: share of the points on the floor plane (0: off)
    floor_max_tilt: NonNegative = 0.5  # radians between the floor's normal and `up`
    floor_distance: Positive = 0.03  # metres (plus depth noise) from the plane that count as floor
    floor_max_below: NonNegative = 0.05  # share of the other points allowed under the floor
    floor_iterations: Annotated[int, msgspec.Meta(ge=1)] = 200  # RANSAC iterations
    floor_min_depth_span: NonNegative = 0.3  # metres the floor's points must recede ...
    floor_max_gap: Positive = 0.25  # ... without a gap in range wider than this
    floor_search_fraction: Annotated[float, msgspec.Meta(gt=0.0, le=1.0)] = 0.4  # lowest share searched
    outlier_min_neighbours: Annotated[int, msgspec.Meta(ge=0)] = 2  # flying-pixel removal
    cluster_tolerance: Positive = 0.06  # metres between points of one surface ...
    noise_factor: NonNegative = 0.0  # ... widened by this many times the depth noise at their range
    clustering: Literal["organized", "kdtree"] = "organized"
    min_cluster_points: ClusterPoints = 10  # smaller clusters are noise
    centre_weight: Fraction = 0.5  # preference for the cluster in the box's centre columns
    merge_distance: NonNegative = 0.0  # metres: clusters this close to the object join it (0: off)
    depth_noise_a: NonNegative = 0.005  # depth noise (1 sigma) at range z: a + b z^2 metres (Kinect v1)
    depth_noise_b: NonNegative = 0.0015
    # Completion with a type's `depth` prior: the visible extent along the ray is the span of the points'
    # ranges between this quantile and 1 - this (with the depth noise taken out)
    visible_quantile: Annotated[float, msgspec.Meta(gt=0.0, lt=0.5)] = 0.05
    types: dict[str, BoxOverride] = msgspec.field(default_factory=dict)  # per output type


class SizeLimits(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """Plausible sizes of a type: the largest extent of its 3D box must lie in [min_extent, max_extent]."""

    min_extent: NonNegative = 0.0  # metres
    max_extent: Positive = 100.0  # metres


class Mount(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """A sensor's pose on the robot (base frame, REP-103): metres and radians, R = Rz(yaw) Ry(pitch) Rx(roll);
    positive pitch looks down."""

    x: Finite = 0.0
    y: Finite = 0.0
    z: Finite = 0.0
    yaw: Finite = 0.0
    pitch: Finite = 0.0
    roll: Finite = 0.0


class CameraSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """Input streams and the camera's mounting."""

    name: str = "front"  # inputs: <robot>/sensors/rgbd/<name> (RGBDFrame) and .../<name>/detections
    frames: bool = True  # subscribe to colour + depth frames (runs the detector)
    detections: bool = True  # subscribe to upstream 2D detections + depth (the NCS2 path; the simulator)
    mount: Mount = msgspec.field(default_factory=lambda: Mount(x=0.1, z=1.0))


class OutputSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """The objects published on `<robot>/objects/<generator>`."""

    generator: KeySegment = "vision"
    frame: str = "world"  # the fixed frame; odometry must be in it
    confidence: dict[str, float] = msgspec.field(default_factory=dict)  # per type: C_type = score x this
    default_confidence: Fraction = 1.0  # types not in `confidence`
    require_odometry: bool = True  # false: a fixed camera whose robot frame is the fixed frame
    odom_max_age: NonNegative = 0.5  # seconds between a frame and the odometry used for it


class VisionConfig(ComponentConfig):
    """`etc/vision.toml`: the object component's config."""

    detector: DetectorSection = msgspec.field(default_factory=DetectorSection)
    box: BoxSection = msgspec.field(default_factory=BoxSection)
    types: dict[str, str] = msgspec.field(
        default_factory=lambda: {"Person": "person", "Chair": "chair", "Table": "table", "Desk": "table"}
    )
    limits: dict[str, SizeLimits] = msgspec.field(default_factory=dict)
    camera: CameraSection = msgspec.field(default_factory=CameraSection)
    output: OutputSection = msgspec.field(default_factory=OutputSection)

    def __post_init__(self) -> None:
        # the per-type tables are keyed by output type: a key that [types] never reports is a typo
        reported = set(self.types.values())
        for table, keys in (("box.types", self.box.types), ("limits", self.limits),
                            ("output.confidence", self.output.confidence)):
            for name in keys:
                if name not in reported:
                    raise invalid_key(f"{table}.{name}", f"{name!r} is no type that [types] reports "
                                      f"({', '.join(sorted(reported))}); a typo?")


# --- faces -------------------------------------------------------------------------------------------

class FaceCameraSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """The face-ID device's stream and its camera's mounting."""

    name: str = "front"  # input: <robot>/sensors/faceid/<name> (FaceIdResult)
    mount: Mount = msgspec.field(default_factory=lambda: Mount(x=0.1, z=1.1, pitch=-0.35))


class FaceOutputSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """The identified persons published on `<robot>/objects/<generator>`."""

    generator: KeySegment = "faces"
    frame: str = "world"
    type: str = "person"
    id_confidence: Fraction = 1.0  # C_id = faceprint score x this
    type_confidence: Fraction = 1.0  # C_type = faceprint score x this (a face is a person's)
    min_score: Fraction = 0.0  # faces scored below are not published (counted)
    # A face with no depth (a face-ID device without a depth image, or holes in it) is located from its
    # box's size: range = fx x face_width / box width ("size"), or rejected ("reject").
    without_depth: Literal["size", "reject"] = "size"
    face_width: Positive = 0.16  # metres: an adult face's width as face detectors box it
    size_range_error: Fraction = 0.25  # relative error of the range from size (faces differ, boxes jitter)
    require_odometry: bool = True
    odom_max_age: NonNegative = 0.5


class RecogniserSection(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """dlib's face recogniser for colour images (`mmr vision enroll`, `mmr vision faces`); in the component
    only when `enabled`, on the RGB-D frames of `camera` (a camera with no face-ID device)."""

    enabled: bool = False  # subscribe to <robot>/sensors/rgbd/<camera> and recognise faces in its frames
    camera: str = "front"
    mount: Mount = msgspec.field(default_factory=lambda: Mount(x=0.1, z=1.0))  # that camera on the robot
    gallery: str = "models/faces_gallery.npz"  # enrolment gallery (`mmr vision enroll`)
    threshold: Positive = 0.6  # Euclidean distance of 128-D encodings: dlib's same-person threshold
    upsample: Annotated[int, msgspec.Meta(ge=0, le=3)] = 1  # HOG face detector's upsampling (small faces)
    jitters: Annotated[int, msgspec.Meta(ge=1, le=100)] = 1  # re-samples per encoding (slower, steadier)


class FacesConfig(ComponentConfig):
    """`etc/faces.toml`: the face component's config."""

    camera: FaceCameraSection = msgspec.field(default_factory=FaceCameraSection)
    box: BoxSection = msgspec.field(
        default_factory=lambda: BoxSection(
            shrink=0.25, min_cluster_points=5, floor_min_fraction=0.0, max_samples=1500
        )
    )
    output: FaceOutputSection = msgspec.field(default_factory=FaceOutputSection)
    recogniser: RecogniserSection = msgspec.field(default_factory=RecogniserSection)


def resolve(path: str) -> Path:
    """A config path: absolute as given, relative to the project root otherwise."""
    p = Path(path).expanduser()
    return p if p.is_absolute() else PROJECT_ROOT / p
