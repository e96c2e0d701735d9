"""Face recognition in colour images with dlib: HOG face detector, 5-point landmarks, the 128-D ResNet encoder
(PyPI `dlib-bin` for the code, `face_recognition_models` for the weights), matched against an enrolment
gallery by Euclidean distance.

    rec = FaceRecogniser.from_gallery("models/faces_gallery.npz", threshold=0.6)
    for face in rec.recognise(image):      # (h, w, 3) uint8 RGB
        face.identity, face.score, face.distance, face.box

    gallery = enroll("photos/")            # photos/<person>/*.jpg, one face a photo
    gallery.save("models/faces_gallery.npz")

Distances below `threshold` (dlib's 0.6: 99.38 % on LFW) are the same person. The score handed on as C_id
falls linearly from 1 at distance 0 to 0.5 at the threshold (and to 0 at twice the threshold); a face whose
nearest person is farther than the threshold is `unknown` with score 0.
"""

from __future__ import annotations

import warnings
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

UNKNOWN = "unknown"
IMAGE_SUFFIXES = {".jpg", ".jpeg", ".png", ".bmp"}


class FaceError(ValueError):
    """An enrolment or recognition input that cannot be used."""


def _models() -> tuple[str, str]:
    with warnings.catch_warnings():  # face_recognition_models imports the deprecated pkg_resources
        warnings.simplefilter("ignore")
        import face_recognition_models as frm
    return frm.pose_predictor_five_point_model_location(), frm.face_recognition_model_location()


@dataclass(frozen=True)
class Face:
    box: tuple[float, float, float, float]  # x_min, y_min, x_max, y_max, pixels
    encoding: np.ndarray  # (128,) float64
    identity: str = UNKNOWN
    score: float = 0.0  # C_id, [0, 1]
    distance: float = float("inf")  # to the nearest enrolled face


class FaceEncoder:
    """dlib's face detector and 128-D encoder; loads its two model files once."""

    def __init__(self, *, upsample: int = 1, jitters: int = 1, max_side: int = 1000) -> None:
        """upsample: the HOG detector's upsampling (1 finds faces down to about 40 px); jitters: re-samples
        per encoding; max_side: larger images are scaled down to this many pixels on their longer side
        first (a 2200 px portrait gains nothing but seconds from full resolution)."""
        import dlib

        landmarks, encoder = _models()
        self._dlib = dlib
        self._detector = dlib.get_frontal_face_detector()
        self._shape = dlib.shape_predictor(landmarks)
        self._encoder = dlib.face_recognition_model_v1(encoder)
        self.upsample, self.jitters, self.max_side = upsample, jitters, max_side

    def encode(self, rgb: np.ndarray) -> list[tuple[tuple[float, float, float, float], np.ndarray]]:
        """(box, encoding) of every face found in an (h, w, 3) uint8 RGB image."""
        if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.size == 0:
            raise FaceError(f"image {rgb.dtype} {rgb.shape}: need (h, w, 3) uint8 RGB")
        img = np.ascontiguousarray(rgb)
        f = 1.0
        if self.max_side > 0 and max(img.shape[:2]) > self.max_side:
            f = self.max_side / max(img.shape[:2])
            img = np.ascontiguousarray(self._dlib.resize_image(img, f))
        h, w = rgb.shape[:2]
        out = []
        for r in self._detector(img, self.upsample):
            shape = self._shape(img, r)
            enc = np.asarray(
                self._encoder.compute_face_descriptor(img, shape, self.jitters), dtype=np.float64
            )
            box = (
                max(r.left() / f, 0.0),
                max(r.top() / f, 0.0),
                min((r.right() + 1) / f, float(w)),
                min((r.bottom() + 1) / f, float(h)),
            )
            out.append((box, enc))
        return out


@dataclass
class Gallery:
    """Enrolled encodings: names[i] is the person of encodings[i]; sources[i] the photo it came from."""

    names: list[str]
    encodings: np.ndarray  # (n, 128)
    sources: list[str]

    def save(self, path: str | Path) -> None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("wb") as f:
            np.savez(
                f,
                names=np.array(self.names, dtype=str),
                encodings=self.encodings,
                sources=np.array(self.sources, dtype=str),
            )

    @classmethod
    def load(cls, path: str | Path) -> Gallery:
        path = Path(path)
        if not path.is_file():
            raise FaceError(
                f"face gallery {path} does not exist: build it with `mmr vision enroll PHOTOS_DIR "
                f"--gallery {path}`"
            )
        try:
            with np.load(path, allow_pickle=False) as z:
                names, enc, src = (
                    [str(n) for n in z["names"]],
                    np.asarray(z["encodings"], float),
                    list(z["sources"]),
                )
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as err:
            raise FaceError(f"face gallery {path} is not a gallery file: {err}") from err
        if enc.ndim != 2 or enc.shape[1] != 128 or enc.shape[0] != len(names):
            raise FaceError(f"face gallery {path}: encodings of shape {enc.shape} for {len(names)} names")
        return cls(names, enc, [str(s) for s in src])


def enroll(folder: str | Path, encoder: FaceEncoder | None = None, log: list[str] | None = None) -> Gallery:
    """A gallery from `folder/<person>/<photo>`: the largest face of each photo. Photos with no face are
    skipped (noted in `log`). Raises FaceError when the folder has no person with a usable photo."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FaceError(f"{folder} is not a folder (expected {folder}/<person>/<photos>)")
    encoder = encoder or FaceEncoder()
    log = log if log is not None else []
    names, encodings, sources = [], [], []
    import dlib

    for person_dir in sorted(p for p in folder.iterdir() if p.is_dir()):
        for photo in sorted(p for p in person_dir.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES):
            try:
                img = dlib.load_rgb_image(str(photo))
            except RuntimeError as err:
                log.append(f"{photo}: cannot read ({err}); skipped")
                continue
            faces = encoder.encode(img)
            if not faces:
                log.append(f"{photo}: no face found; skipped")
                continue
            if len(faces) > 1:
                log.append(f"{photo}: {len(faces)} faces, the largest enrolled")
            _, enc = max(faces, key=lambda f: (f[0][2] - f[0][0]) * (f[0][3] - f[0][1]))
            names.append(person_dir.name)
            encodings.append(enc)
            sources.append(str(photo))
    if not names:
        raise FaceError(f"{folder}: no photo with a face in any {folder}/<person>/ folder")
    return Gallery(names, np.vstack(encodings), sources)


def id_score(distance: float, threshold: float) -> float:
    """C_id from an encoding distance: 1 at 0, 0.5 at the threshold, 0 at twice the threshold."""
    return float(np.clip(1.0 - distance / (2.0 * threshold), 0.0, 1.0))


class FaceRecogniser:
    """Encoder + gallery + threshold."""

    def __init__(
        self, gallery: Gallery, *, threshold: float = 0.6, encoder: FaceEncoder | None = None
    ) -> None:
        if not threshold > 0:
            raise FaceError(f"threshold {threshold}: must be positive")
        self.gallery, self.threshold = gallery, threshold
        self.encoder = encoder or FaceEncoder()

    @classmethod
    def from_gallery(
        cls, path: str | Path, *, threshold: float = 0.6, upsample: int = 1, jitters: int = 1
    ) -> FaceRecogniser:
        return cls(
            Gallery.load(path), threshold=threshold, encoder=FaceEncoder(upsample=upsample, jitters=jitters)
        )

    def match(self, encoding: np.ndarray) -> tuple[str, float, float]:
        """(identity, score, distance) of one encoding: the nearest enrolled person, or unknown."""
        d = np.linalg.norm(self.gallery.encodings - encoding[None, :], axis=1)
        i = int(np.argmin(d))
        dist = float(d[i])
        if dist >= self.threshold:
            return UNKNOWN, 0.0, dist
        return self.gallery.names[i], id_score(dist, self.threshold), dist

    def recognise(self, rgb: np.ndarray) -> list[Face]:
        out = []
        for box, enc in self.encoder.encode(rgb):
            identity, score, dist = self.match(enc)
            out.append(Face(box=box, encoding=enc, identity=identity, score=score, distance=dist))
        return out
