"""Texture room on real photos through the whole build (slow: analysis, fit, surface)."""

from __future__ import annotations

import pytest
from testdata import PHOTOS


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "shipped"),
    [
        ("pixabay_businessman_suit/image.jpg", False),
        ("pifu_ryota/image.png", False),
        ("coco_000000000785_skier/image.jpg", False),
        # with its shipped keypoints and mask: a small person whose edge is mostly grazing band
        # (27.24 dB when that band was filled at 256 px, `FILL_SIDE`)
        ("coco_000000000785_skier/image.jpg", True),
        ("pixabay_yoga_tree_pose/image.jpg", False),
    ],
)
def test_texture_metrics_on_a_photo(name, shipped):
    from exporter.pipeline import BuildOptions, build

    photo = PHOTOS / name
    given = {"annotations": photo.with_name("keypoints.json"), "mask": photo.with_name("mask.png")}
    options = BuildOptions(clip_names=("idle",), texture_size=2048, **(given if shipped else {}))
    r = build(photo, options)
    m = r.metrics["texture"]
    assert m["utilisation"] >= 0.6  # issue 6's target, at the default 2048 px
    assert m["psnr_db"] >= 28.0
    assert m["uv_overlap_texels"] == 0
    assert m["uv_min_area_texels"] > 0
    assert m["texel_density_ratio"] <= 2.0
    # In the default mirror mode front and back already agree except on the head, so the
    # unblended seam is often under 2 levels; below one level (of 255) a seam is invisible.
    assert m["seam_difference"] <= max(m["seam_difference_unblended"] / 3, 1.0)
    mat = r.character.material
    assert mat.base_color_texture.shape == (2048, 2048, 3)
    assert mat.normal_texture.shape == (1024, 1024, 3)  # half size above 1024 px
    assert r.character.mesh.uvs.shape == (len(r.character.mesh.points), 2)
