"""A phone-sized photo (12 MP, 3024 x 4032) builds the same character as its 1024 px version.

The build works on a copy at most `WORK_SIZE` px on a side and reads the full resolution
only for the texture's colours (`exporter.texture.source`). The sample is upscaled to 12 MP
(and widened to the 3:4 phone aspect by mirroring its side columns); its build must hold the
quality figures against the full-resolution mask (silhouette IoU >= 0.97, texture PSNR >=
28 dB) and put the skeleton's joints where the 1024 px build of the same picture puts them.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from exporter.maps.silhouette import silhouette_iou
from exporter.photo.image import WORK_SIZE
from exporter.pipeline import BuildOptions, build

pytestmark = pytest.mark.slow
SAMPLE = Path(__file__).resolve().parents[1] / "samples" / "person"
PHONE = (3024, 4032)  # width, height: a 12 MP portrait phone photo
#: Joints of the two builds may differ by this share of the person's height (the fits see
#: the mask at different pixel sizes): 16 px on the 12 MP photo, 4 px at 1024; measured 10 px.
JOINT_TOLERANCE = 0.005


def _phone_sample(folder: Path, width: int, height: int) -> tuple[Path, Path, Path]:
    """The sample scaled to `height` and mirrored out at the sides to `width`."""
    img = cv2.imread(str(SAMPLE / "image.png"))
    mask = cv2.imread(str(SAMPLE / "mask.png"), cv2.IMREAD_GRAYSCALE)
    s = height / img.shape[0]
    size = (round(img.shape[1] * s), height)
    img = cv2.resize(img, size, interpolation=cv2.INTER_CUBIC)
    mask = cv2.resize(mask, size, interpolation=cv2.INTER_NEAREST)
    left = (width - size[0]) // 2
    right = width - size[0] - left
    img = cv2.copyMakeBorder(img, 0, 0, left, right, cv2.BORDER_REFLECT_101)
    mask = cv2.copyMakeBorder(mask, 0, 0, left, right, cv2.BORDER_CONSTANT, value=0)
    doc = json.loads((SAMPLE / "keypoints.json").read_text())
    for v in doc["joints"].values():
        v[0], v[1] = v[0] * s + left, v[1] * s
    paths = folder / "image.png", folder / "mask.png", folder / "keypoints.json"
    cv2.imwrite(str(paths[0]), img)
    cv2.imwrite(str(paths[1]), mask)
    paths[2].write_text(json.dumps(doc))
    return paths


def _joints_px(result, to_full: float) -> np.ndarray:
    """The skeleton's bind-pose joints projected into the photo, in full-resolution pixels."""
    world = result.character.skeleton.bind_world[:, :3, 3]
    return result.fit.camera.project(world) / to_full


@pytest.fixture(scope="module")
def builds(tmp_path_factory):
    big = _phone_sample(tmp_path_factory.mktemp("phone"), *PHONE)
    small_size = (round(PHONE[0] * 1024 / PHONE[1]), 1024)
    small = _phone_sample(tmp_path_factory.mktemp("small"), *small_size)
    results = []
    for photo, mask, kp in (big, small):
        results.append(build(photo, BuildOptions(annotations=kp, mask=mask)))
    full_mask = cv2.imread(str(big[1]), cv2.IMREAD_GRAYSCALE) >= 128
    return results[0], results[1], small_size[1] / PHONE[1], full_mask


def test_the_build_works_on_a_copy(builds):
    big, _small, _s, _mask = builds
    assert big.subject.full_image.shape[:2] == (PHONE[1], PHONE[0])
    assert max(big.subject.image.shape[:2]) == WORK_SIZE
    assert big.character.background.shape == big.subject.image.shape


def test_quality_against_the_full_resolution_mask(builds):
    big, _small, _s, full_mask = builds
    f = big.subject.full_scale
    camera = big.fit.camera.cropped(0.0, 0.0, 1.0 / f, PHONE[0], PHONE[1])
    mesh = big.character.mesh
    iou = silhouette_iou(mesh.points, mesh.faces, camera, full_mask)
    print(f"12 MP: IoU {iou:.4f} at full resolution, PSNR {big.metrics['texture']['psnr_db']}")
    assert iou >= 0.97
    assert big.metrics["silhouette_iou"] >= 0.97
    assert big.metrics["texture"]["psnr_db"] >= 28.0


def test_joints_match_the_1024_px_build(builds):
    big, small, s, full_mask = builds
    a = _joints_px(big, big.subject.full_scale)
    b = _joints_px(small, s)
    rows = np.flatnonzero(full_mask.any(axis=1))
    height = rows[-1] - rows[0] + 1
    err = np.linalg.norm(a - b, axis=1)
    print(f"joints: max {err.max():.1f} px, mean {err.mean():.1f} px of a {height} px person")
    assert err.max() <= JOINT_TOLERANCE * height
