"""The background plate (`exporter.texture.background`): the person filled from the
background only, without the ghost of their silhouette."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from testdata import DATA

from exporter.photo.image import read_photo
from exporter.texture.background import background_plate, grown, plate_hole, plate_metrics
from exporter.texture.fill import within_source_chroma


def test_background_plate_removes_the_person():
    rng = np.random.default_rng(3)
    img = np.full((300, 200, 3), (40, 120, 200), np.uint8)
    img = np.clip(img + rng.normal(0, 2, img.shape), 0, 255).astype(np.uint8)
    mask = np.zeros((300, 200), bool)
    mask[60:260, 70:130] = True
    person = img.copy()
    person[mask] = (250, 20, 20)
    plate = background_plate(person, mask)
    assert plate.shape == img.shape and plate.dtype == np.uint8
    assert np.abs(plate[mask].astype(int) - (40, 120, 200)).max() < 20  # filled from around
    grown = cv2.dilate(mask.astype(np.uint8), np.ones((15, 15), np.uint8)) > 0
    np.testing.assert_array_equal(plate[~grown], person[~grown])  # untouched elsewhere


def _scene():
    """A textured wall (blotchy noise around beige) with a red figure whose soft edge
    reaches 3 px beyond its mask, as a segmentation a little inside the person leaves it."""
    rng = np.random.default_rng(7)
    noise = cv2.GaussianBlur(rng.normal(0, 1, (360, 240)).astype(np.float32), (0, 0), 1.5)
    wall = np.clip((200, 190, 170) + 60 * noise[..., None], 0, 255).astype(np.uint8)
    mask = np.zeros((360, 240), np.uint8)
    cv2.ellipse(mask, (120, 100), (30, 35), 0, 0, 360, 1, -1)  # head
    cv2.rectangle(mask, (80, 135), (160, 330), 1, -1)  # body
    person = cv2.dilate(mask, np.ones((7, 7), np.uint8)) > 0
    photo = wall.copy()
    photo[person] = (200, 30, 30)
    return wall, photo, mask > 0


def _telea(photo: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The plate as it was made before: the mask grown by 1.5 % of the height, Telea."""
    hole = plate_hole(mask, 0.015).astype(np.uint8)
    return cv2.inpaint(photo, hole, 5, cv2.INPAINT_TELEA)


def test_no_ghost_on_a_textured_wall():
    wall, photo, mask = _scene()
    plate = background_plate(photo, mask)
    ours = plate_metrics(plate, mask)
    old = plate_metrics(_telea(photo, mask), mask, 0.015)  # over its own hole
    truth = plate_metrics(wall, mask)  # about 0.3, 1.0, 1.0
    # no tint of the person's colour, the wall's blotches continue (FSR extrapolates about
    # half of the fine noise's gradient energy; diffusion a fifth), no seam on the outline
    assert ours["colour_offset"] <= 3.0, ours
    assert ours["detail_ratio"] >= 0.35, ours
    assert ours["edge_ratio"] <= 1.2 * truth["edge_ratio"], ours
    assert old["colour_offset"] > 3.0 and old["detail_ratio"] < 0.35, old  # Telea's ghost
    hole = plate_hole(mask)
    assert not (plate[hole, 1] < 100).any()  # no red pixel of the person's edge left
    np.testing.assert_array_equal(plate[~hole], photo[~hole])


def test_no_ghost_on_the_samples_plain_wall():
    sample = DATA.parent.parent / "samples" / "person"
    photo = read_photo(sample / "image.png").image
    mask = cv2.imread(str(sample / "mask.png"), 0) > 127
    ours = plate_metrics(background_plate(photo, mask), mask)
    old = plate_metrics(_telea(photo, mask), mask, 0.015)  # over its own hole
    # the wall is flat: any gradient inside the filled silhouette or on its outline is a ghost
    assert ours["detail_ratio"] <= 1.0 and ours["edge_ratio"] <= 1.0, ours
    assert ours["colour_offset"] <= 1.5, ours
    assert old["detail_ratio"] > 2.0 and old["edge_ratio"] > 2.0, old  # Telea's light outline


def test_background_plate_on_a_large_photo_is_clean():
    d = DATA / "photos" / "pifu_ryota"
    photo = read_photo(d / "image.png").image
    big = cv2.resize(photo, (2048, 2048), interpolation=cv2.INTER_CUBIC)
    mask = cv2.resize(cv2.imread(str(d / "mask.png"), 0), (2048, 2048)) > 127
    plate = background_plate(big, mask)
    assert plate[mask].mean() < 20  # black studio background continues where he stood


@pytest.mark.parametrize("r", [2, 5, 13, 49])
def test_grown_is_the_ellipse_dilation(r):
    """The rectangle-union dilation gives OpenCV's ellipse dilation bit for bit, also for
    mask pixels at the image border."""
    rng = np.random.default_rng(r)
    mask = rng.random((240, 180)) > 0.997
    mask[0, 7] = mask[-1, -1] = True
    mask[100:140, 60:90] = True
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    np.testing.assert_array_equal(grown(mask, r), cv2.dilate(mask.astype(np.uint8), kernel))
    assert not grown(np.zeros((8, 8), bool), r).any()


def test_fills_keep_the_chroma_of_their_source():
    """A fill from grey pixels stays grey; colours within the source's chroma are untouched."""
    grey = np.array([[40, 40, 40], [200, 202, 199], [120, 118, 121]], np.uint8)
    filled = np.array([[248, 187, 195], [90, 91, 90], [30, 60, 200]], np.uint8)
    out = within_source_chroma(filled, grey)
    assert np.ptp(out.astype(int), axis=1).max() <= 4  # grey again
    np.testing.assert_array_equal(out[1], filled[1])  # already grey: the same bytes
    colourful = np.array([[255, 0, 0], [0, 0, 255], [0, 255, 0], [255, 255, 255]], np.uint8)
    np.testing.assert_array_equal(within_source_chroma(filled, colourful), filled)
