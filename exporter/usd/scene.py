"""An AR scene of the character stepping out of its photo (the paper's augmented reality).

`write_ar_scene` writes one `.usdz`: the character as `write_character` writes it and, behind
it, the photo with the person removed (the background plate) on an upright quad: the photo
camera's image plane at the depth just behind the character's farthest point. Seen from the
photo camera's position, the character covers its own picture exactly; its clips make it
step out. The quad is cut at the floor (y = 0), and the root asks AR viewers to anchor the
scene on a horizontal plane (Apple's `Preliminary_AnchoringAPI`: type `plane`, alignment
`horizontal`; the prim's origin on the plane, +Y along its normal), so the character stands
on the real floor in front of its picture.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, UsdGeom, UsdShade, Vt

from exporter.character import Character, Material, PhotoCamera
from exporter.errors import UsageError
from exporter.fileio import atomic_path, check_output
from exporter.usd.material import TEXTURE_DIR, TextureFile, define_material, png_bytes
from exporter.usd.material import texture_files as material_textures
from exporter.usd.options import ExportOptions
from exporter.usd.stage import MATERIALS, ROOT, author_root_extent, build_stage
from exporter.usd.writer import write_usdz

BACKDROP = ROOT.AppendChild("Backdrop")
#: The picture hangs this far (metres) behind the character's farthest point.
BACKDROP_GAP = 0.02


def backdrop_quad(
    camera: PhotoCamera, depth: float, floor: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """(4, 3) world corners (top left, top right, bottom right, bottom left) of the photo's
    image plane at camera `depth`, cut where it goes below `floor` (world y), and their
    (4, 2) UVs (v up) into the photo."""
    w, h = float(camera.width), float(camera.height)
    corners = np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]])
    pts = camera.unproject(corners, np.full(4, float(depth)))
    uvs = np.array([[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]])
    for bottom, top in ((2, 1), (3, 0)):  # each side edge, bottom end towards its top end
        yb, yt = pts[bottom, 1], pts[top, 1]
        if yb < floor < yt:
            t = (floor - yb) / (yt - yb)
            pts[bottom] = pts[bottom] + t * (pts[top] - pts[bottom])
            uvs[bottom] = uvs[bottom] + t * (uvs[top] - uvs[bottom])
    return pts, uvs


def write_ar_scene(character: Character, path: str | Path, overwrite: bool = False) -> Path:
    """Write the AR scene of `character` (see the module docstring) to `path` (.usdz).

    Needs the photo camera and the background plate (`wakeup build` gives both). Raises
    `UsageError` otherwise or for another extension, `OutputError` when `path` exists
    (without `overwrite`) or cannot be written.
    """
    path = Path(path)
    if path.suffix.lower() != ".usdz":
        raise UsageError(f"an AR scene is a .usdz package, not {path.name}")
    if character.camera is None or character.background is None:
        raise UsageError(
            "an AR scene needs the photo camera and the background plate of a photo build "
            "(`wakeup build PHOTO --ar-scene`)"
        )
    check_output(path, overwrite)
    options = ExportOptions()  # metres, +Y up: AR Quick Look's own units
    textures = material_textures(character.material, path.stem)
    plate = TextureFile(
        "base_color",
        f"{TEXTURE_DIR}/{path.stem}_backdrop.png",
        png_bytes(np.asarray(character.background)[..., :3]),
    )
    stage = build_stage(character, options, path.name, textures)
    cam = character.camera
    depth = float(cam.depth(np.asarray(character.mesh.points, np.float64)).max()) + BACKDROP_GAP
    pts, uvs = backdrop_quad(cam, depth)
    _define_backdrop(stage, pts, uvs, plate)
    root = stage.GetPrimAtPath(ROOT)
    root.AddAppliedSchema("Preliminary_AnchoringAPI")
    for name, value in (
        ("preliminary:anchoring:type", "plane"),
        ("preliminary:planeAnchoring:alignment", "horizontal"),
    ):
        token = Sdf.ValueTypeNames.Token
        root.CreateAttribute(name, token, variability=Sdf.VariabilityUniform).Set(value)
    author_root_extent(stage)  # again, now with the picture
    with atomic_path(path, overwrite) as tmp:
        write_usdz(stage, [*textures, plate], tmp)
    return path


def _define_backdrop(stage, pts: np.ndarray, uvs: np.ndarray, plate: TextureFile) -> None:
    """The picture quad with its own unlit-looking material (rough, no metal)."""
    mesh = UsdGeom.Mesh.Define(stage, BACKDROP)
    mesh.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(*p) for p in pts.tolist()]))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4]))
    # Counter-clockwise seen from the camera's side: the picture faces the viewer.
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([0, 3, 2, 1]))
    # the quad's normal, towards the camera (the winding's own normal), on every corner
    normal = np.cross(pts[3] - pts[0], pts[1] - pts[0])
    normal = normal / np.linalg.norm(normal)
    mesh.CreateNormalsAttr(Vt.Vec3fArray([Gf.Vec3f(*normal.tolist())] * 4))
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateDoubleSidedAttr(False)
    mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*pts.min(0)), Gf.Vec3f(*pts.max(0))]))
    st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex
    )
    st.Set(Vt.Vec2fArray([Gf.Vec2f(*uv) for uv in uvs.tolist()]))
    material = Material(name="Backdrop", base_color=(1.0, 1.0, 1.0), roughness=1.0)
    mat = define_material(stage, MATERIALS, material, [plate])
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)
