"""Texture room on an analytic person (ellipsoids) photographed with a known albedo.

The photo is an exact ray-cast of the ellipsoids at twice the working resolution, coloured
by a procedural albedo: striped shirt, trousers, skin arms, hair on the head with a face (skin
disc, dark eyes, red mouth) on the front of the head only. The surface room builds the mesh
from the same scene at the working resolution; the texture room textures it from the photo.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
from scipy import ndimage as ndi

from exporter.body.parts import PART_NAMES
from exporter.character import Skin
from exporter.errors import InputError, UsageError
from exporter.surface import PixelSkin, SideInput, build_surface
from exporter.surface.synthetic import look_camera, person_ellipsoids, render_ellipsoids
from exporter.texture import check_texture_size, texture_mesh
from exporter.texture.charts import pack_charts
from exporter.texture.metrics import overlapping_triangles, psnr, render_unlit, uv_coverage
from exporter.texture.synth import poisson_blend

#: Utilisation floor of the layout on this scene at 1024 px (0.6 is the target at 2048).
UTILISATION_1024 = 0.5
HEAD, TORSO = PART_NAMES.index("head"), PART_NAMES.index("torso")
HAIR = np.array([70, 40, 20], np.float64)
FACE = np.array([230, 180, 150], np.float64)
# ellipsoid labels of `person_ellipsoids` -> PART_NAMES indices
LABELS = {0: HEAD, 1: TORSO, 2: PART_NAMES.index("arm_r"), 3: PART_NAMES.index("arm_l")}
LABELS |= {4: PART_NAMES.index("leg_r"), 5: PART_NAMES.index("leg_l")}


def albedo(points: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Procedural RGB colour of world points by part."""
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    out = np.zeros((len(points), 3))
    torso = labels == TORSO
    stripe = (np.sin(y * 60.0) > 0)[:, None]
    out[torso] = np.where(stripe[torso], [200, 40, 40], [240, 220, 200])
    arms = np.isin(labels, [PART_NAMES.index("arm_l"), PART_NAMES.index("arm_r")])
    out[arms] = [210, 160, 130]
    legs = np.isin(labels, [PART_NAMES.index("leg_l"), PART_NAMES.index("leg_r")])
    out[legs] = np.where(
        ((np.sin(x * 90) * np.sin(y * 90)) > 0)[legs, None], [40, 50, 90], [60, 70, 120]
    )
    head = labels == HEAD
    out[head] = HAIR
    # The face: front of the head, within 0.065 m of the face centre.
    c = np.array([0.0, 1.60, 0.10])
    face = head & (z > 0.03) & (np.hypot(x - c[0], y - c[1]) < 0.065)
    out[face] = FACE
    eyes = face & (np.abs(y - 1.625) < 0.01) & (np.abs(np.abs(x) - 0.03) < 0.012)
    out[eyes] = [20, 20, 30]
    mouth = face & (np.abs(y - 1.565) < 0.006) & (np.abs(x) < 0.025)
    out[mouth] = [180, 30, 40]
    return out


@pytest.fixture(scope="module")
def scene():
    ells = [dataclasses.replace(e, label=LABELS[e.label]) for e in person_ellipsoids()]
    work = look_camera((0.0, 0.9, 4.2), (0.0, 0.9, 0.0), 280, 520, 1150.0)
    photo_cam = look_camera((0.0, 0.9, 4.2), (0.0, 0.9, 0.0), 560, 1040, 2300.0)
    fv = render_ellipsoids(ells, work, "front")
    bv = render_ellipsoids(ells, work, "back")
    h, w = work.height, work.width
    skin = PixelSkin(np.zeros((h, w, 1), np.int32), np.ones((h, w, 1), np.float32))
    front = SideInput(fv.mask, fv.normals, fv.depth, skin, fv.labels)
    back = SideInput(bv.mask, bv.normals, bv.depth, skin, bv.labels)
    surface = build_surface(front, back, work, triangles=12000)
    pv = render_ellipsoids(ells, photo_cam, "front")
    image = np.zeros((photo_cam.height, photo_cam.width, 3), np.uint8)
    image[:] = (90, 160, 90)  # a green background the texture must not pick up
    pts = pv.points[pv.mask]
    image[pv.mask] = np.clip(albedo(pts, pv.labels[pv.mask]), 0, 255).astype(np.uint8)
    return dict(surface=surface, image=image, mask=pv.mask, camera=photo_cam, work=work, ells=ells)


@pytest.fixture(scope="module")
def mirror(scene):
    s = scene
    return texture_mesh(s["surface"], s["image"], s["mask"], s["camera"], s["work"], size=1024)


@pytest.fixture(scope="module")
def inpaint(scene):
    s = scene
    return texture_mesh(
        s["surface"], s["image"], s["mask"], s["camera"], s["work"], size=1024, back="inpaint"
    )


def test_psnr_through_photo_camera(scene, mirror):
    render, seen = render_unlit(
        mirror.mesh.points,
        mirror.mesh.faces,
        mirror.mesh.uvs,
        mirror.material.base_color_texture,
        scene["camera"],
    )
    where = seen & scene["mask"]
    assert where.sum() > 0.9 * scene["mask"].sum()
    assert psnr(render, scene["image"], where) >= 28.0
    assert mirror.metrics["psnr_db"] >= 28.0
    # A wrong texture (another photo) fails the same check.
    assert psnr(render[:, ::-1], scene["image"], where & where[:, ::-1]) < 28.0


def test_uv_layout_no_overlap_positive_area_density(mirror):
    m = mirror.mesh
    size = mirror.material.base_color_texture.shape[0]
    covered, overlap, area = uv_coverage(m.uvs, m.faces, size)
    assert overlap == 0
    assert area.min() > 0, "every UV triangle has positive (counter-clockwise) area"
    assert m.uvs.min() >= 0 and m.uvs.max() <= 1
    ratio = mirror.metrics["texel_density_ratio"]
    assert 1.0 <= ratio <= 2.0
    assert mirror.metrics["utilisation"] == pytest.approx(covered / size**2, abs=1e-3)
    assert mirror.metrics["utilisation"] > UTILISATION_1024


def _chart_gaps(packed) -> float:
    """Smallest distance (texels) between texels of two different charts of the layout:
    nearest-chart regions of the empty texels, summed distances across their borders."""
    t = packed.texels
    s = t.size
    label = np.full(s * s, -1, np.int64)
    label[t.pix[t.strict]] = packed.face_chart[t.face[t.strict]]
    label = label.reshape(s, s)
    dist, (iy, ix) = ndi.distance_transform_edt(label < 0, return_indices=True)
    near = label[iy, ix]
    gaps = []
    for axis in (0, 1):
        a = [slice(None)] * 2
        b = [slice(None)] * 2
        a[axis], b[axis] = slice(None, -1), slice(1, None)
        border = near[tuple(a)] != near[tuple(b)]
        gaps.append((dist[tuple(a)] + dist[tuple(b)])[border].min() + 1)
    return float(min(gaps))


@pytest.fixture(scope="module")
def packed_2048(scene, mirror):
    cam = mirror.sides.camera
    s = scene["surface"]
    return pack_charts(
        cam.project(s.points),
        s.faces,
        s.face_side,
        s.part_labels,
        cam.width,
        2048,
        points=s.points,
    )


def test_atlas_2048_utilisation_padding_and_one_pass(packed_2048):
    """At the default size the charts cover >= 0.6 of the atlas, >= 4 texels apart."""
    p = packed_2048
    assert p.overlap_texels == 0
    assert p.covered_texels / p.check_size**2 >= 0.6
    assert _chart_gaps(p) >= 4.0
    assert len(p.vmap) < 1.35 * (p.vmap.max() + 1)  # splitting adds ~26 % vertices here


def test_overlapping_triangles_exact():
    tri = np.array(
        [
            [[0, 0], [2, 0], [0, 2]],
            [[0.2, 0.2], [1.2, 0.2], [0.2, 1.2]],  # inside 0
            [[2, 0], [2, 2], [0, 2]],  # shares the edge (2,0)-(0,2) with 0: touching only
            [[2, 0], [4, 0], [3, -1]],  # touches 0 at a corner
            [[0.2, 0.2], [1, 0.2], [0.2, 1]],  # inside 0, but another key
        ],
        np.float64,
    )
    key = np.array([0, 0, 0, 0, 1])
    np.testing.assert_array_equal(overlapping_triangles(tri, key), [0, 1])
    assert len(overlapping_triangles(tri[[0, 2, 3]], key[[0, 2, 3]])) == 0


def _winding_fan(turns: float = 1.4, n: int = 10):
    """A counter-clockwise fan around one vertex winding `turns` times: its last faces lie
    over its first ones, every face positively oriented (a layer over a layer)."""
    ang = np.linspace(0, 2 * np.pi * turns, n + 1)
    ring = np.stack([np.cos(ang), np.sin(ang)], 1) * [60, -60] + 100
    grid_xy = np.vstack([[[100.0, 100.0]], ring])
    faces = np.stack([np.zeros(n, int), np.arange(1, n + 1), np.arange(2, n + 2)], 1)
    return grid_xy, faces


def test_layers_are_separated_before_packing(monkeypatch):
    """Overlapping faces of a chart get own charts before xatlas runs: one layout pass;
    with the geometric pre-check disabled the texel check still repairs the layout. One
    band: the whole fan is one edge-connected piece (cut into bands, its turns would fall
    into pieces touching only at the centre, which are separate charts anyway)."""
    import exporter.texture.charts as charts

    grid_xy, faces = _winding_fan()
    n = len(faces)
    args = (grid_xy, faces, np.zeros(n, np.int8), np.zeros(len(grid_xy), np.int16), 200, 256)
    calls = []
    real = charts.uv_texels
    monkeypatch.setattr(charts, "uv_texels", lambda *a: calls.append(1) or real(*a))
    p = charts.pack_charts(*args, bands=1)
    assert p.overlap_texels == 0 and len(calls) == 1
    assert len(np.unique(p.face_chart)) > 1
    calls.clear()
    monkeypatch.setattr(charts, "overlapping_triangles", lambda *a: np.zeros(0, np.int64))
    p = charts.pack_charts(*args, bands=1)
    assert p.overlap_texels == 0 and len(calls) == 2  # the safety net re-packed once


def test_split_mesh_carries_skin_and_labels(scene, mirror):
    s = scene["surface"]
    m, v = mirror.mesh, mirror.charts.vmap
    assert len(m.points) >= len(s.points)
    np.testing.assert_array_equal(m.points, s.points[v])
    np.testing.assert_array_equal(m.part_labels, s.part_labels[v])
    assert isinstance(mirror.skin, Skin)
    np.testing.assert_array_equal(mirror.skin.indices, s.skin.indices[v])
    # Same triangles, same orientation (vertices only split).
    np.testing.assert_array_equal(v[m.faces], s.faces)
    t = mirror.material.base_color_texture
    assert t.shape == (1024, 1024, 3) and t.dtype == np.uint8
    n = mirror.material.normal_texture.astype(np.float64) / 127.5 - 1.0
    assert n.shape == (1024, 1024, 3)
    assert np.median(n[..., 2]) > 0.9  # mostly the mesh's own normal
    assert np.abs(np.linalg.norm(n, axis=2) - 1).max() < 0.05


def _back_head_colour(scene, textured) -> np.ndarray:
    cam = look_camera((0.0, 1.6, -4.2), (0.0, 1.6, 0.0), 300, 300, 2300.0)
    render, seen = render_unlit(
        textured.mesh.points,
        textured.mesh.faces,
        textured.mesh.uvs,
        textured.material.base_color_texture,
        cam,
    )
    c = cam.project(np.array([[0.0, 1.60, -0.09]]))[0]
    yy, xx = np.mgrid[: cam.height, : cam.width]
    disc = seen & (np.hypot(xx + 0.5 - c[0], yy + 0.5 - c[1]) < 0.05 * 2300 / 4.2)
    assert disc.sum() > 100
    return render[disc].astype(np.float64).mean(0)


@pytest.mark.parametrize("mode", ["mirror", "inpaint"])
def test_back_of_head_is_hair_not_face(scene, mirror, inpaint, mode):
    col = _back_head_colour(scene, mirror if mode == "mirror" else inpaint)
    assert np.linalg.norm(col - HAIR) < 0.3 * np.linalg.norm(col - FACE)


def test_seam_blending_reduces_seam_difference(inpaint, mirror):
    for t in (inpaint, mirror):
        m = t.metrics
        # On this scene the synthesised back already nearly matches at the rim (~1 level);
        # blending must not add a seam and must cut what there is.
        assert m["seam_difference"] <= max(m["seam_difference_unblended"] / 3, 0.5)
        assert m["seam_difference_atlas"] < 2.0


def test_poisson_blend_removes_a_real_seam():
    """A back 40 levels brighter with its own texture: the band across the seam loses >= 2/3
    of its colour jump; where back and front already agree nothing changes."""
    rng = np.random.default_rng(1)
    front = cv2.GaussianBlur(rng.integers(60, 160, (240, 160, 3), np.uint8), (0, 0), 2)
    back = np.clip(
        cv2.GaussianBlur(rng.integers(60, 160, (240, 160, 3), np.uint8), (0, 0), 2) + 40, 0, 255
    ).astype(np.uint8)
    yy, xx = np.mgrid[:240, :160]
    person = (xx - 80) ** 2 / 60**2 + (yy - 120) ** 2 / 100**2 < 1
    interior = cv2.erode(person.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    depth = ndi.distance_transform_edt(person)
    band = person & (depth >= 1) & (depth <= 4)
    out = poisson_blend(back, front, interior)
    before = np.abs(front[band].astype(float) - back[band]).mean()
    after = np.abs(front[band].astype(float) - out[band]).mean()
    assert before > 20
    assert after <= before / 3
    # Deep inside, the back keeps its own content; outside the interior it is the front.
    deep = depth > 40
    np.testing.assert_array_equal(out[deep], back[deep])
    np.testing.assert_array_equal(out[~interior], front[~interior])
    np.testing.assert_array_equal(poisson_blend(front, front, interior), front)


def test_background_plate_removes_person(scene, mirror):
    plate = mirror.background
    assert plate.shape == scene["image"].shape
    person = scene["mask"]
    diff = np.abs(plate[person].astype(int) - [90, 160, 90]).mean()
    assert diff < 20


@pytest.mark.parametrize("bad", [1000, 0, 16384, 3.5, "big"])
def test_bad_texture_size_is_a_usage_error(bad):
    with pytest.raises(UsageError):
        check_texture_size(bad)


def test_bad_photo_is_an_input_error(scene):
    s = scene
    with pytest.raises(InputError):
        texture_mesh(s["surface"], s["image"][..., 0], s["mask"], s["camera"], s["work"])
    with pytest.raises(InputError):
        texture_mesh(s["surface"], s["image"], s["mask"][:10], s["camera"], s["work"])
    with pytest.raises(UsageError):
        texture_mesh(s["surface"], s["image"], s["mask"], s["camera"], s["work"], size=3000)
    with pytest.raises(UsageError):
        texture_mesh(s["surface"], s["image"], s["mask"], s["camera"], s["work"], back="tile")


def test_debug_pictures(scene, mirror):
    from exporter.texture import debug_pictures

    pics = debug_pictures(mirror, scene["image"], scene["camera"])
    assert set(pics) == {"texture_render", "atlas", "normal_map", "turntable"}
    h, w = scene["image"].shape[:2]
    assert pics["texture_render"].shape == (h, 2 * w, 3)
    strip = pics["turntable"]
    assert strip.shape == (512, 1536, 3)
    # Every view shows the person (not blank).
    for k in range(3):
        assert (strip[:, k * 512 : (k + 1) * 512] < 250).any(axis=2).mean() > 0.05


def test_normal_map_follows_the_depth_not_the_mesh(scene):
    """Tilt the integrated front depth (surface rises towards the camera to the right, +X):
    the baked front normals lean to -X, i.e. red below 128 in tangent space (+u = +X)."""
    s = scene
    surf = s["surface"]
    w = surf.front_depth.shape[1]
    ramp = surf.front_depth - 0.004 * np.arange(w, dtype=np.float32)[None, :]
    tilted = dataclasses.replace(surf, front_depth=ramp)
    tx = texture_mesh(tilted, s["image"], s["mask"], s["camera"], s["work"], size=512)
    n = tx.material.normal_texture.astype(np.float64) / 127.5 - 1.0
    from exporter.texture.bake import rasterize_uvs

    r = rasterize_uvs(tx.mesh.uvs, tx.mesh.faces, 512)
    front = r.mask.copy()
    front[r.mask] = tx.charts.face_side[r.tri[r.mask]] == 0
    back = r.mask & ~front
    # Slope 0.004 m per working pixel ~ 1.1 m/m: the normal leans ~48 degrees.
    assert np.median(n[front][:, 0]) < -0.4
    assert abs(np.median(n[back][:, 0])) < 0.15  # the back depth was not touched
