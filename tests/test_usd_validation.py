"""The written assets are valid USD and follow the project's UsdSkel layout: every
registered `pxr.UsdValidation` validator passes, the usdz is stored and 64-byte aligned,
and the stage has the prims, schemas and metadata engines rely on."""

from __future__ import annotations

import dataclasses
import zipfile
from pathlib import Path

import numpy as np
import pytest
from pxr import Gf, Kind, Sdf, Usd, UsdGeom, UsdShade, UsdSkel
from test_usd_support import arm_swing, synthetic_character, validation_errors

from exporter.usd import ExportOptions, write_character


@pytest.fixture(scope="module")
def stick():
    ch = synthetic_character()
    return dataclasses.replace(
        ch,
        clips=(
            arm_swing(ch.skeleton, name="swing"),
            arm_swing(ch.skeleton, name="fast swing", seconds=1.0, fps=24.0),
        ),
    )


@pytest.fixture(scope="module")
def assets(stick, tmp_path_factory) -> dict[str, Path]:
    out = {}
    for key, opts in {
        "y": ExportOptions(split_clips=True),
        "z": ExportOptions(up_axis="Z", meters_per_unit=0.01, max_influences=8, split_clips=True),
    }.items():
        for ext in (".usda", ".usdc", ".usdz"):
            d = tmp_path_factory.mktemp(key + ext[1:])
            out[key + ext] = write_character(stick, d / f"stick{ext}", opts)
    return out


@pytest.mark.parametrize("key", ["y.usda", "y.usdc", "y.usdz", "z.usda", "z.usdz"])
def test_all_registered_validators_pass(assets, key):
    assert validation_errors(assets[key]) == []


def test_split_clip_layers_validate_and_bind_their_clip(assets):
    for key in ("y.usda", "z.usdz"):
        main = assets[key]
        for variant, anim in (("swing", "swing"), ("fast_swing", "fast_swing")):
            layer = main.with_name(f"stick_{variant}.usda")
            assert layer.is_file()
            assert validation_errors(layer) == []
            stage = Usd.Stage.Open(str(layer))
            body = UsdSkel.BindingAPI(stage.GetPrimAtPath("/Character/Body"))
            assert body.GetAnimationSourceRel().GetTargets() == [
                Sdf.Path(f"/Character/Animations/{anim}")
            ]
            text = layer.read_text()
            assert f"@./{main.name}@" in text  # relative reference to the character


@pytest.mark.parametrize("key", ["y.usdz", "z.usdz"])
def test_usdz_entries_stored_aligned_usd_first(assets, key):
    with zipfile.ZipFile(assets[key]) as z, open(assets[key], "rb") as raw:
        infos = z.infolist()
        assert infos[0].filename.endswith((".usdc", ".usda"))
        names = [i.filename for i in infos]
        assert "textures/stick_base_color.png" in names
        assert "textures/stick_normal.png" in names
        for info in infos:
            assert info.compress_type == zipfile.ZIP_STORED, info.filename
            raw.seek(info.header_offset + 26)
            n, m = np.frombuffer(raw.read(4), "<u2")
            data_offset = info.header_offset + 30 + int(n) + int(m)
            assert data_offset % 64 == 0, info.filename


def test_stage_layout_and_metadata(assets, stick):
    stage = Usd.Stage.Open(str(assets["z.usda"]))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.01)
    assert stage.GetTimeCodesPerSecond() == 30
    assert stage.GetStartTimeCode() == 0 and stage.GetEndTimeCode() == 60
    root = stage.GetDefaultPrim()
    assert root.GetPath() == Sdf.Path("/Character") and root.IsA(UsdSkel.Root)
    model = Usd.ModelAPI(root)
    assert model.GetKind() == Kind.Tokens.component
    assert model.GetAssetName() == "stick"
    assert model.GetAssetIdentifier().path == "stick.usda"
    assert model.GetAssetVersion()
    assert root.HasAPI(UsdSkel.BindingAPI)
    assert [c.GetName() for c in root.GetChildren()] == [
        "Skeleton", "Body", "Materials", "Animations", "PhotoCamera",
    ]  # fmt: skip

    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/Character/Skeleton"))
    joints = skel.GetJointsAttr().Get()
    assert list(joints) == list(stick.skeleton.paths)
    assert UsdSkel.Topology(joints).Validate()[0]
    assert len(skel.GetBindTransformsAttr().Get()) == len(joints)
    assert len(skel.GetRestTransformsAttr().Get()) == len(joints)
    for m in skel.GetBindTransformsAttr().Get():  # orthonormal, no mirror, in any units
        r = np.array(m)[:3, :3]
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-9)
        assert np.linalg.det(r) > 0

    mesh_prim = stage.GetPrimAtPath("/Character/Body")
    mesh = UsdGeom.Mesh(mesh_prim)
    binding = UsdSkel.BindingAPI(mesh_prim)
    assert mesh_prim.HasAPI(UsdSkel.BindingAPI)
    assert binding.GetSkeletonRel().GetTargets() == [skel.GetPath()]
    assert binding.GetAnimationSourceRel().GetTargets() == [Sdf.Path("/Character/Animations/swing")]
    assert binding.GetGeomBindTransformAttr().Get() == Gf.Matrix4d(1.0)
    idx, w = binding.GetJointIndicesPrimvar(), binding.GetJointWeightsPrimvar()
    assert idx.GetInterpolation() == w.GetInterpolation() == UsdGeom.Tokens.vertex
    k = idx.GetElementSize()
    assert k == w.GetElementSize() == 4  # the skin has 4 even though 8 were allowed
    weights = np.array(w.Get()).reshape(-1, k)
    assert np.all(np.diff(weights, axis=1) <= 0)
    np.testing.assert_allclose(weights.sum(1), 1.0, atol=1e-6)
    assert UsdSkel.BindingAPI.ValidateJointIndices(idx.Get(), len(joints))[0]
    assert mesh.GetSubdivisionSchemeAttr().Get() == UsdGeom.Tokens.none
    assert mesh.GetNormalsInterpolation() == UsdGeom.Tokens.vertex
    assert len(mesh.GetNormalsAttr().Get()) == len(stick.mesh.points)
    ext = np.array(mesh.GetExtentAttr().Get())
    pts = np.array(mesh.GetPointsAttr().Get())
    np.testing.assert_allclose(ext, [pts.min(0), pts.max(0)])
    st = UsdGeom.PrimvarsAPI(mesh_prim).GetPrimvar("st")
    assert st.GetTypeName() == Sdf.ValueTypeNames.TexCoord2fArray
    assert st.GetInterpolation() == UsdGeom.Tokens.vertex


def test_variant_set_selects_the_bound_clip(assets):
    stage = Usd.Stage.Open(str(assets["y.usdc"]))
    root = stage.GetDefaultPrim()
    vset = root.GetVariantSet("clip")
    assert vset.GetVariantNames() == ["fast_swing", "swing"]
    assert vset.GetVariantSelection() == "swing"  # the first clip
    body = UsdSkel.BindingAPI(stage.GetPrimAtPath("/Character/Body"))
    for name in ("fast_swing", "swing"):
        vset.SetVariantSelection(name)
        target = Sdf.Path(f"/Character/Animations/{name}")
        assert body.GetAnimationSourceRel().GetTargets() == [target]
        assert UsdSkel.BindingAPI(root).GetAnimationSourceRel().GetTargets() == [target]
        cache = UsdSkel.Cache()
        cache.Populate(UsdSkel.Root(root), Usd.TraverseInstanceProxies())
        query = cache.GetSkelQuery(UsdSkel.Skeleton(stage.GetPrimAtPath("/Character/Skeleton")))
        assert query.GetAnimQuery().GetPrim().GetPath() == target
    # the 24 fps clip sits on fractional time codes of the 30 fps stage: 25 frames over 1 s
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/Character/Animations/fast_swing"))
    times = anim.GetRotationsAttr().GetTimeSamples()
    assert len(times) == 25 and times[-1] == pytest.approx(30.0)


def test_material_network(assets):
    stage = Usd.Stage.Open(str(assets["y.usda"]))
    mesh_prim = stage.GetPrimAtPath("/Character/Body")
    mat, _ = UsdShade.MaterialBindingAPI(mesh_prim).ComputeBoundMaterial()
    assert mat.GetPath().HasPrefix(Sdf.Path("/Character/Materials"))
    surf = mat.ComputeSurfaceSource()[0]
    assert surf.GetIdAttr().Get() == "UsdPreviewSurface"
    diffuse = surf.GetInput("diffuseColor").GetConnectedSources()[0][0].source
    tex = UsdShade.Shader(diffuse.GetPrim())
    assert tex.GetIdAttr().Get() == "UsdUVTexture"
    assert tex.GetInput("sourceColorSpace").Get() == "sRGB"
    assert tex.GetInput("wrapS").Get() and tex.GetInput("wrapT").Get()
    file = tex.GetInput("file").Get()
    assert file.path == "./textures/stick_base_color.png" and Path(file.resolvedPath).is_file()
    reader = UsdShade.Shader(tex.GetInput("st").GetConnectedSources()[0][0].source.GetPrim())
    assert reader.GetIdAttr().Get() == "UsdPrimvarReader_float2"
    assert reader.GetInput("varname").Get() == "st"
    normal = surf.GetInput("normal").GetConnectedSources()[0][0].source
    ntex = UsdShade.Shader(normal.GetPrim())
    assert ntex.GetInput("sourceColorSpace").Get() == "raw"
    assert ntex.GetInput("scale").Get() == Gf.Vec4f(2, 2, 2, 1)
    assert ntex.GetInput("bias").Get() == Gf.Vec4f(-1, -1, -1, 0)


def test_textureless_character_is_valid(tmp_path):
    ch = synthetic_character(uvs=False, textures=False, camera=False)
    path = write_character(ch, tmp_path / "plain.usda")
    assert validation_errors(path) == []
    assert not (tmp_path / "textures").exists()
    stage = Usd.Stage.Open(str(path))
    assert not stage.GetPrimAtPath("/Character/PhotoCamera")
    assert not stage.GetDefaultPrim().GetVariantSets().HasVariantSet("clip")


@pytest.mark.parametrize(
    ("key", "profiles"),
    [
        ("y.usdz", ["core", "arkit", "unity", "blender", "unreal"]),
        ("z.usdz", ["core", "unity", "blender", "unreal"]),  # Z-up is not for ARKit
        ("z.usda", ["core", "unity", "blender", "unreal"]),
    ],
)
def test_project_validator_profiles_pass(assets, key, profiles):
    """The project's own engine-rule validator (validate room) finds no errors."""
    validate = pytest.importorskip("exporter.validate").validate
    report = validate([assets[key]], profiles, isolate=False)
    (asset,) = report.assets
    errors = [f"{i.rule}: {i.message}" for i in asset.issues if i.severity.label == "error"]
    assert asset.io_error is None and errors == []
    assert set(asset.profiles.values()) == {"pass"}


def test_skel_root_extent_bounds_every_clip(assets):
    """Each clip variant samples the SkelRoot's extent at every frame as UsdSkel computes it
    (what NVIDIA's ExtentsChecker compares), and the static extentsHint holds every sample
    of every clip and the skinned body at every frame (which UsdSkel's padded joint box
    misses on this stick figure)."""
    from test_usd_support import usd_skinned_points

    stage = Usd.Stage.Open(str(assets["z.usda"]))
    root = stage.GetDefaultPrim()
    attr = UsdGeom.Boundable(root).GetExtentAttr()
    hint = np.array(UsdGeom.ModelAPI(root).GetExtentsHint())
    for name, frames in (("swing", 61), ("fast_swing", 25)):
        root.GetVariantSet("clip").SetVariantSelection(name)
        assert len(attr.GetTimeSamples()) == frames
        for t in attr.GetTimeSamples():
            lo, hi = np.array(attr.Get(t))
            want = UsdGeom.Boundable.ComputeExtentFromPlugins(UsdGeom.Boundable(root), t)
            assert np.array_equal([lo, hi], np.array(want)), (name, t)
            assert np.all(hint[0] <= lo) and np.all(hint[1] >= hi)
        for t in attr.GetTimeSamples()[::5]:
            p = usd_skinned_points(stage, t)
            assert np.all(p >= hint[0] - 1e-3) and np.all(p <= hint[1] + 1e-3), (name, t)


def test_split_layer_runs_at_its_clip_rate(assets, stick):
    """The 24 fps clip's layer has 24 time codes per second and integer frames, and USD
    skins frame f of it as frame f of the clip."""
    from test_usd_support import our_skinned_points, usd_skinned_points

    layer = assets["z.usda"].with_name("stick_fast_swing.usda")
    stage = Usd.Stage.Open(str(layer))
    assert stage.GetTimeCodesPerSecond() == 24 and stage.GetEndTimeCode() == 24
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/Character/Animations/fast_swing"))
    assert anim.GetRotationsAttr().GetTimeSamples() == [float(f) for f in range(25)]
    opts = ExportOptions(up_axis="Z", meters_per_unit=0.01)
    for f in (0, 5, 13, 24):
        usd = usd_skinned_points(stage, f) * 0.01
        ours = our_skinned_points(stick, stick.clips[1], f, opts) * 0.01
        assert np.abs(usd - ours).max() < 1e-4


def test_usda_is_an_interface_over_binary_payloads(assets, stick):
    """The .usda holds the asset's interface only (and the materials); unloaded it still
    names the asset, its kind, clips and bounds; loaded it composes the same prims as the
    .usdz."""
    path = assets["y.usda"]
    layer = Sdf.Layer.FindOrOpen(str(path))
    root = layer.GetPrimAtPath("/Character")
    assert [p.assetPath for p in root.payloadList.prependedItems] == [
        "./stick.geometry.usdc",
        "./stick.animation.usdc",
    ]
    assert [c.name for c in root.nameChildren] == ["Materials"]
    for name in ("stick.geometry.usdc", "stick.animation.usdc"):
        assert (path.parent / name).read_bytes()[:8] == b"PXR-USDC"
    interface = Usd.Stage.Open(str(path), Usd.Stage.LoadNone)
    prim = interface.GetDefaultPrim()
    assert prim.GetName() == "Character" and not prim.IsLoaded()
    assert Usd.ModelAPI(prim).GetKind() == Kind.Tokens.component
    assert Usd.ModelAPI(prim).GetAssetName() == stick.name
    assert prim.GetVariantSet("clip").GetVariantNames() == ["fast_swing", "swing"]
    assert len(UsdGeom.ModelAPI(prim).GetExtentsHint()) == 2
    full, packed = Usd.Stage.Open(str(path)), Usd.Stage.Open(str(assets["y.usdz"]))
    loaded = {str(p.GetPath()) for p in full.Traverse()}
    assert loaded == {str(p.GetPath()) for p in packed.Traverse()}
    assert "/Character/Body" in loaded


def test_validating_the_folder_checks_the_interface_not_its_payloads(assets):
    from exporter.validate import expand_paths

    found = {Path(p).name for p in expand_paths([assets["y.usda"].parent])}
    assert found == {"stick.usda", "stick_swing.usda", "stick_fast_swing.usda"}
