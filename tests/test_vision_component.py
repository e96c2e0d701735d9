"""The vision components as their own processes over real Zenoh: upstream detections + depth (the simulator's
path), colour + depth frames through the detector (real TUM frame), face-ID results + depth; bad input
rejected by reason and counted while good input still flows; clean stop on SIGINT."""

from __future__ import annotations

import math
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from support import PortPool, Watcher, wait_for

from components.vision.settings import VisionConfig
from components.vision.synthetic import pixel_box, render
from mmr import messages
from mmr.config import load
from mmr.messages import (
    Array,
    CameraIntrinsics,
    Detection2D,
    Detections2D,
    FaceId,
    FaceIdResult,
    Header,
    Odometry,
    RGBDFrame,
)
from mmr.transport import Transport, TransportConfig

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "rgbd"
MODEL = ROOT / "models" / "ssd_mobilenetv2_oidv4.onnx"
K = CameraIntrinsics(fx=525.0, fy=525.0, cx=319.5, cy=239.5)
CHAIR = ((1.8, -0.15, -0.5), (2.2, 0.35, 0.1))
_PORTS = PortPool(17400, 17499)  # the vision tests' Zenoh ports


@pytest.fixture
def port() -> int:
    return _PORTS.take()


def write_config(tmp_path: Path, name: str, port: int, robot: str, **replace: str) -> Path:
    text = (ROOT / "etc" / name).read_text()
    text = text.replace(
        'robot = "robot"', f'robot = "{robot}"\nheartbeat_period = 0.2\n\n[transport]\nport = {port}'
    )
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / name
    path.write_text(text)
    return path


@contextmanager
def component(
    spawn, module: str, config: Path, port: int, robot: str, generator: str, *inputs: str, start: float = 30
) -> Iterator[tuple[Watcher, list]]:
    """The component `module` running on `config`, a Watcher of its objects and status, and a publisher of
    each `<robot>/<input>` key, matched; it must stop cleanly on SIGINT at the end."""
    with Transport(TransportConfig(port=port)) as tr:
        seen = Watcher(tr, f"{robot}/objects/{generator}", f"{robot}/status/{generator}")
        proc = spawn(module, config)
        wait_for(
            lambda: seen.status is not None and seen.status.state == "running",
            start,
            f"the component to run:\n{proc.output()}",
        )
        pubs = [tr.publisher(f"{robot}/{key}") for key in inputs]
        wait_for(lambda: all(p.matching_status.matching for p in pubs), 5, "matching")
        yield seen, pubs
        proc.proc.send_signal(signal.SIGINT)
        assert proc.proc.wait(15) == 0, proc.output()


def test_detections_and_depth_give_objects_in_the_world(tmp_path: Path, port: int, spawn) -> None:
    config = write_config(tmp_path, "vision.toml", port, "r5", **{"frames = true": "frames = false"})
    with component(
        spawn, "components.vision", config, port, "r5", "vision", "odom", "sensors/rgbd/front/detections"
    ) as (seen, (odom, dets)):
        for i in range(21):  # the robot stands at (1, 2) facing +y
            odom.put(
                messages.encode(
                    Odometry(header=Header(stamp=i * 0.05, frame_id="world"), x=1.0, y=2.0, yaw=math.pi / 2)
                )
            )
        depth = Array.from_numpy(render([CHAIR], wall=3.5, holes=0.1))
        box = tuple(pixel_box(*CHAIR, margin=0.1))

        def frame(stamp: float, **kw) -> bytes:
            fields = {
                "header": Header(stamp=stamp, frame_id="camera"),
                "intrinsics": K,
                "depth": depth,
                "detections": [
                    Detection2D(label="Chair", score=0.9, box=box),
                    Detection2D(label="Dog", score=0.8, box=box),
                ],
                **kw,
            }
            return messages.encode(Detections2D(**fields))

        dets.put(b"\x93\x01\x02")  # malformed
        dets.put(frame(0.1, depth=None))  # no depth
        dets.put(frame(0.2, intrinsics=CameraIntrinsics(fx=math.nan, fy=525.0, cx=319.5, cy=239.5)))
        dets.put(frame(0.3, depth=Array(dtype="uint16", shape=(480, 640), data=b"\x00" * 100)))  # truncated
        dets.put(frame(50.0))  # no odometry near t = 50
        dets.put(frame(0.5))  # the good one
        wait_for(lambda: seen.received, 10, "objects")
        wait_for(lambda: sum(seen.status.rejected.values()) >= 5, 5, "the rejections counted")
        st = seen.status
        assert st.rejected == {
            "malformed": 1,
            "no_depth": 1,
            "bad_intrinsics": 1,
            "bad_depth": 1,
            "no_odometry": 1,
        }, st.rejected
        assert st.counters["dropped_unmapped_class"] >= 1 and st.counters["objects"] == 1
        (msg,) = seen.received
        (obj,) = msg.objects
        assert (msg.header.stamp, msg.header.frame_id) == (0.5, "world")
        assert (obj.id, obj.c_id, obj.type, obj.source) == ("unknown", 0.0, "chair", "vision")
        assert obj.c_type == pytest.approx(0.9) and obj.t == 0.5
        # a frame ahead of the odometry by more than odom_max_age (two keys keep no order) waits for its pose
        dets.put(frame(1.6))
        wait_for(lambda: seen.status.counters.get("waited_for_odometry") == 1, 5, "the frame waiting")
        assert len(seen.received) == 1
        for i in range(21, 35):
            odom.put(messages.encode(Odometry(header=Header(stamp=i * 0.05, frame_id="world"), x=1.0, y=2.0,
                                              yaw=math.pi / 2)))
        wait_for(lambda: len(seen.received) == 2, 5, "the waiting frame's objects")
        assert seen.received[1].header.stamp == 1.6 and seen.status.rejected["no_odometry"] == 1
        # the odometry stops: a waiting frame is refused once a frame more than 1 s newer comes
        dets.put(frame(2.6))
        wait_for(lambda: seen.status.counters.get("waited_for_odometry") == 2, 5, "the next frame waiting")
        dets.put(frame(3.8))
        wait_for(lambda: seen.status.rejected.get("no_odometry") == 3, 5, "both refused, the waiting one too")
        assert seen.status.counters["detection_sets"] == 2  # 0.5 and 1.6: the waiting one counted once
        # camera frame: front face at x = 1.8, centre y = 0.1, z = -0.2; mount (0.1, 0, 1.0); robot (1, 2, +y)
        # the shipped chair prior (etc/vision.toml [box.types.chair] depth) puts the centre depth/2 behind
        # the face, the only surface the camera sees
        box_cfg = load(ROOT / "etc" / "vision.toml", VisionConfig).box
        prior = box_cfg.types["chair"].depth or 0.0
        assert obj.pose[0] == pytest.approx(1.0 - 0.1, abs=0.03)
        assert obj.pose[1] == pytest.approx(2.0 + 0.1 + 1.8 + prior / 2, abs=0.05)
        assert obj.pose[2] == pytest.approx(1.0 - 0.2, abs=0.03)
        # half the 0.5 m width, widened by the completion's sweep along the ray (0.1 / 1.8 to the side),
        # plus the depth noise at the completed centre's range
        x = 1.8 + prior / 2
        sweep = 0.5 * prior * 0.1 / math.hypot(1.8, 0.1)
        noise = box_cfg.depth_noise_a + box_cfg.depth_noise_b * x**2
        assert obj.pose_err[0] == pytest.approx(0.25 + sweep + noise, abs=0.01)
        assert obj.pose_err[3:] == (-1.0, -1.0, -1.0)


@pytest.mark.skipif(not (DATA.is_dir() and MODEL.is_file()), reason="needs ../shared/data/rgbd and the model")
def test_colour_and_depth_frames_run_the_detector(tmp_path: Path, port: int, spawn) -> None:
    from components.vision import _vision

    config = write_config(
        tmp_path,
        "vision.toml",
        port,
        "r5f",
        **{"detections = true": "detections = false", "require_odometry = true": "require_odometry = false"},
    )
    with component(
        spawn, "components.vision", config, port, "r5f", "vision", "sensors/rgbd/front"
    ) as (seen, (pub,)):
        rgb = _vision.read_image(str(DATA / "tum_rgbd_desk_chairs" / "TUM_color.png"))
        depth = _vision.read_depth(str(DATA / "tum_rgbd_desk_chairs" / "TUM_depth.png"))
        header = Header(stamp=3.0, frame_id="camera")
        small = np.ascontiguousarray(rgb[:240, :320])
        for color in (small, rgb):  # the first one's size does not match the depth image
            pub.put(messages.encode(RGBDFrame(header=header, intrinsics=K, depth=Array.from_numpy(depth),
                                              depth_scale=5000.0, color=Array.from_numpy(color))))
        wait_for(lambda: seen.received, 15, "objects")
        types = sorted(o.type for o in seen.received[0].objects)
        assert types == ["chair", "chair", "table"]
        wait_for(lambda: seen.status.rejected.get("size_mismatch") == 1, 5, "the size mismatch counted")


def test_face_id_results_give_identified_persons(tmp_path: Path, port: int, spawn) -> None:
    config = write_config(
        tmp_path, "faces.toml", port, "r5p", **{"require_odometry = true": "require_odometry = false"}
    )
    face = ((1.2, 0.02, -0.08), (1.3, 0.18, 0.08))  # camera frame: 1.2 m ahead, 0.1 m left, level
    u0, v0, u1, v1 = pixel_box(*face)
    depth = Array.from_numpy(render([face], wall=3.0))
    with component(
        spawn, "components.vision.faces", config, port, "r5p", "faces", "sensors/faceid/front"
    ) as (seen, (pub,)):
        header = Header(stamp=7.0, frame_id="face_camera")
        ale_face = FaceId(box=(u0, v0, u1, v1), identity="Ale", score=0.89)
        pub.put(messages.encode(FaceIdResult(header=header, faces=[ale_face])))  # no intrinsics
        pub.put(
            messages.encode(FaceIdResult(header=header, intrinsics=K, faces=[ale_face]))
        )  # no depth: by size
        pub.put(
            messages.encode(
                FaceIdResult(
                    header=header,
                    intrinsics=K,
                    depth=depth,
                    faces=[
                        FaceId(box=(u0, v0, u1, v1), identity="Ale", score=0.89),
                        FaceId(box=(u0, v0, u1, v1), identity="unknown", score=0.7),
                    ],
                )
            )
        )
        wait_for(lambda: len(seen.received) >= 2, 10, "persons")
        (by_size,) = seen.received[0].objects
        ale, stranger = seen.received[1].objects
        assert (ale.id, ale.type, ale.source) == ("Ale", "person", "faces")
        assert ale.c_id == pytest.approx(0.89) and ale.c_type == pytest.approx(0.89)
        assert (stranger.id, stranger.c_id) == ("unknown", 0.0) and stranger.c_type == pytest.approx(0.7)
        # the face camera: (0.1, 0, 1.1) on the robot, pitched up by 0.35 rad; robot frame = fixed frame
        p = -0.35
        assert ale.pose[0] == pytest.approx(0.1 + math.cos(p) * 1.2, abs=0.03)
        assert ale.pose[1] == pytest.approx(0.1, abs=0.03)
        assert ale.pose[2] == pytest.approx(1.1 - math.sin(p) * 1.2, abs=0.03)
        # without depth, from the face's size (0.16 m wide, as face_width): the same place, a larger error
        assert by_size.id == "Ale" and by_size.pose[:3] == pytest.approx(ale.pose[:3], abs=0.05)
        assert by_size.pose_err[0] > 0.2 > ale.pose_err[0]
        wait_for(lambda: seen.status.counters.get("located_by_size") == 1, 5, "the size fallback counted")
        assert seen.status.rejected == {"no_intrinsics": 1}


FACES = DATA / "faces_obama_biden"


@pytest.mark.skipif(not FACES.is_dir(), reason=f"face photos not found at {FACES}")
def test_recogniser_identifies_faces_in_colour_frames(tmp_path: Path, port: int, spawn) -> None:
    import shutil

    import dlib

    from components.vision.facerec import enroll

    (tmp_path / "photos" / "obama").mkdir(parents=True)
    shutil.copy(FACES / "obama.jpg", tmp_path / "photos" / "obama")
    gallery = tmp_path / "gallery.npz"
    enroll(tmp_path / "photos").save(gallery)
    config = write_config(
        tmp_path,
        "faces.toml",
        port,
        "r5d",
        **{
            "require_odometry = true": "require_odometry = false",
            "enabled = false": "enabled = true",
            'gallery = "models/faces_gallery.npz"': f'gallery = "{gallery}"',
        },
    )
    rgb = np.ascontiguousarray(dlib.load_rgb_image(str(FACES / "obama_small.jpg")))
    depth = np.full(rgb.shape[:2], 1500, np.uint16)  # a flat scene 1.5 m away
    k = CameraIntrinsics(fx=300.0, fy=300.0, cx=rgb.shape[1] / 2, cy=rgb.shape[0] / 2)
    with component(
        spawn, "components.vision.faces", config, port, "r5d", "faces", "sensors/rgbd/front", start=40
    ) as (seen, (pub,)):
        pub.put(
            messages.encode(
                RGBDFrame(
                    header=Header(stamp=2.0, frame_id="camera"),
                    intrinsics=k,
                    depth=Array.from_numpy(depth),
                    color=Array.from_numpy(rgb),
                )
            )
        )
        wait_for(lambda: seen.received, 15, "the recognised face")
        (obama,) = seen.received[0].objects
        assert (obama.id, obama.type) == ("obama", "person") and obama.c_id > 0.8
        assert obama.pose[0] == pytest.approx(0.1 + 1.5, abs=0.03)  # the recogniser camera's mount: x = 0.1
