"""Face recognition on the photos of ../shared/data/rgbd/faces_obama_biden (dlib's 128-D encoder), the
enrolment gallery and `mmr vision enroll` / `mmr vision faces`, and the face-ID path: face box + depth ->
the face's 3D position."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from components.vision.facerec import (
    UNKNOWN,
    FaceEncoder,
    FaceError,
    FaceRecogniser,
    Gallery,
    enroll,
    id_score,
)
from components.vision.faces import FaceLocator
from components.vision.pipeline import VisionInputError
from components.vision.settings import FacesConfig, Mount
from components.vision.synthetic import pixel_box, render
from mmr.cli import main as mmr_main
from mmr.config import ComponentSection
from mmr.messages import CameraIntrinsics

ROOT = Path(__file__).resolve().parents[1]
FACES = ROOT.parent / "shared" / "data" / "rgbd" / "faces_obama_biden"
ASTRONAUT = ROOT.parent / "shared" / "data" / "rgbd" / "people_rgb" / "skimage_astronaut.png"
needs_faces = pytest.mark.skipif(not FACES.is_dir(), reason=f"face photos not found at {FACES}")


def image(path: Path) -> np.ndarray:
    import dlib

    return dlib.load_rgb_image(str(path))


@pytest.fixture(scope="module")
def encoder() -> FaceEncoder:
    return FaceEncoder()


@pytest.fixture(scope="module")
def photos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An enrolment folder: one photo each of Obama and Biden."""
    if not FACES.is_dir():
        pytest.skip(f"face photos not found at {FACES}")
    folder = tmp_path_factory.mktemp("enrol")
    for person in ("obama", "biden"):
        (folder / person).mkdir()
        shutil.copy(FACES / f"{person}.jpg", folder / person / f"{person}.jpg")
    return folder


@pytest.fixture(scope="module")
def recogniser(photos: Path, encoder: FaceEncoder) -> FaceRecogniser:
    return FaceRecogniser(enroll(photos, encoder), threshold=0.6, encoder=encoder)


@needs_faces
def test_other_photos_match_the_enrolled_people(recogniser: FaceRecogniser) -> None:
    for name in ("obama2.jpg", "obama_small.jpg"):
        (face,) = recogniser.recognise(image(FACES / name))
        assert face.identity == "obama", (name, face.distance)
        assert face.distance < 0.45 and face.score == pytest.approx(id_score(face.distance, 0.6))
    faces = sorted(recogniser.recognise(image(FACES / "two_people.jpg")), key=lambda f: f.box[0])
    assert [f.identity for f in faces] == ["obama", "biden"]  # Obama on the left, Biden on the right
    assert faces[1].distance < 0.3


@needs_faces
def test_a_face_not_enrolled_is_unknown(recogniser: FaceRecogniser, encoder: FaceEncoder) -> None:
    only_obama = recogniser.gallery
    keep = [i for i, n in enumerate(only_obama.names) if n == "obama"]
    gallery = Gallery(
        [only_obama.names[i] for i in keep], only_obama.encodings[keep], [only_obama.sources[i] for i in keep]
    )
    rec = FaceRecogniser(gallery, threshold=0.6, encoder=encoder)
    (biden,) = rec.recognise(image(FACES / "biden.jpg"))
    assert (biden.identity, biden.score) == (UNKNOWN, 0.0) and biden.distance >= 0.6
    if ASTRONAUT.is_file():
        assert all(f.identity == UNKNOWN for f in rec.recognise(image(ASTRONAUT)))


@needs_faces
def test_enroll_and_faces_commands(photos: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    gallery = tmp_path / "gallery.npz"
    (photos.parent / "empty").mkdir(exist_ok=True)
    assert mmr_main(["vision", "enroll", str(photos), "--gallery", str(gallery)]) == 0
    assert "2 photos of 2 people (biden, obama)" in capsys.readouterr().out
    loaded = Gallery.load(gallery)
    assert sorted(loaded.names) == ["biden", "obama"] and loaded.encodings.shape == (2, 128)
    assert (
        mmr_main(["vision", "faces", str(FACES / "obama_small.jpg"), "--gallery", str(gallery), "--json"])
        == 0
    )
    (face,) = json.loads(capsys.readouterr().out)["faces"]
    assert face["identity"] == "obama" and face["score"] > 0.8
    # errors name what is wrong, with a non-zero exit
    assert mmr_main(["vision", "faces", str(FACES / "obama.jpg"), "--gallery", str(tmp_path / "no.npz")]) == 1
    assert "mmr vision enroll" in capsys.readouterr().err
    assert mmr_main(["vision", "enroll", str(photos.parent / "empty")]) == 1
    assert "no photo with a face" in capsys.readouterr().err


def test_gallery_errors(tmp_path: Path) -> None:
    with pytest.raises(FaceError, match="does not exist"):
        Gallery.load(tmp_path / "none.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"PK\x03\x04 not really")
    with pytest.raises(FaceError, match="not a gallery"):
        Gallery.load(bad)
    with pytest.raises(FaceError, match="not a folder"):
        enroll(tmp_path / "nowhere")
    assert id_score(0.0, 0.6) == 1.0 and id_score(0.6, 0.6) == 0.5 and id_score(2.0, 0.6) == 0.0


def test_face_box_and_depth_give_the_face_position() -> None:
    import msgspec

    cfg = FacesConfig(component=ComponentSection(name="faces"))
    # without_depth = "reject": a face with no depth object is dropped, not located from its size
    cfg = msgspec.structs.replace(cfg, output=msgspec.structs.replace(cfg.output, without_depth="reject"))
    locator = FaceLocator(cfg, Mount())
    # a 0.16 m face, 1.2 m in front of the camera and 0.1 m to its left, before a wall at 3 m
    face = ((1.2, 0.02, -0.08), (1.3, 0.18, 0.08))
    depth = render([face], wall=3.0, holes=0.1)
    k = CameraIntrinsics(fx=525.0, fy=525.0, cx=319.5, cy=239.5)
    u0, v0, u1, v1 = pixel_box(*face)
    found, dropped = locator.locate(
        [
            ((u0, v0, u1, v1), "Ale", 0.89),
            ((u0, v0, u1, v1), "", 0.9),
            ((u0, v0, u1, v1), "Ale", np.nan),
            ((700, 0, 800, 50), "Bo", 0.9),
        ],
        depth,
        1000.0,
        k,
    )
    ((obj, identity),) = found
    assert identity == "Ale" and obj.type == "person" and obj.score == pytest.approx(0.89)
    assert obj.center[0] == pytest.approx(1.2, abs=0.02)
    assert obj.center[1] == pytest.approx(0.1, abs=0.02) and obj.center[2] == pytest.approx(0.0, abs=0.02)
    assert dropped == {"no_identity": 1, "bad_score": 1, "no_depth_object": 1}
    assert locator.located_by_size == 0


def test_a_face_without_depth_is_located_from_its_size() -> None:
    import msgspec

    cfg = FacesConfig(component=ComponentSection(name="faces"))
    locator = FaceLocator(cfg, Mount())
    k = CameraIntrinsics(fx=600.0, fy=600.0, cx=320.0, cy=240.0)
    # a 0.16 m face 2 m ahead is 48 px wide; centred 60 px left of the principal point: 0.2 m to the left
    found, _ = locator.locate([((236.0, 216.0, 284.0, 264.0), "Ale", 0.9)], None, 1000.0, k)
    ((obj, _),) = found
    assert obj.center == pytest.approx((2.0, 0.2, 0.0))
    assert obj.error[0] == pytest.approx(0.25 * 2.0) and locator.located_by_size == 1
    reject = FaceLocator(
        msgspec.structs.replace(cfg, output=msgspec.structs.replace(cfg.output, without_depth="reject")),
        Mount(),
    )
    with pytest.raises(VisionInputError, match="no depth"):
        reject.locate([((236.0, 216.0, 284.0, 264.0), "Ale", 0.9)], None, 1000.0, k)


def test_with_a_depth_image_its_size_bounds_a_face_located_from_its_size() -> None:
    import numpy as np

    cfg = FacesConfig(component=ComponentSection(name="faces"))
    locator = FaceLocator(cfg, Mount())
    k = CameraIntrinsics(fx=600.0, fy=600.0, cx=100.0, cy=240.0)  # a principal point far off the middle
    holes = np.zeros((480, 640), np.uint16)  # a depth image without a return at the faces
    inside, beyond = (476.0, 216.0, 524.0, 264.0), (676.0, 216.0, 724.0, 264.0)
    # the first is centred beyond 2 cx (once taken for outside the image), the second is beyond its width
    found, dropped = locator.locate([(inside, "Ale", 0.9), (beyond, "Bob", 0.9)], holes, 1000.0, k)
    assert [identity for _, identity in found] == ["Ale"] and dropped == {"bad_box": 1}
