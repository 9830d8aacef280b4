"""The photo camera as a UsdGeom.Camera whose view reproduces the photo.

USD cameras are "film back" cameras: focal length and apertures share a unit (conventionally
millimetres) and only their ratios matter for the image. We use a 36 mm-wide film back, so
focalLength = focal_px * 36 / width, and express the principal point as aperture offsets
(the film window's centre relative to the optical axis, +y up). Camera space is the same in
USD and `PhotoCamera` (looking down -Z, +Y up), so world_from_camera is the prim transform.
"""

from __future__ import annotations

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom

from exporter.character import PhotoCamera
from exporter.usd.options import WorldConversion

FILM_WIDTH_MM = 36.0
NEAR_M, FAR_M = 0.01, 1000.0


def define_camera(
    stage: Usd.Stage, path: Sdf.Path, camera: PhotoCamera, conv: WorldConversion
) -> UsdGeom.Camera:
    """Author `camera` at `path`, converted into the exported world by `conv`."""
    w, h = int(camera.width), int(camera.height)
    mm_per_px = FILM_WIDTH_MM / w
    cx, cy = camera.principal
    cam = UsdGeom.Camera.Define(stage, path)
    cam.CreateProjectionAttr(UsdGeom.Tokens.perspective)
    cam.CreateFocalLengthAttr(float(camera.focal_px * mm_per_px))
    cam.CreateHorizontalApertureAttr(float(w * mm_per_px))
    cam.CreateVerticalApertureAttr(float(h * mm_per_px))
    cam.CreateHorizontalApertureOffsetAttr(float((w / 2.0 - cx) * mm_per_px))
    cam.CreateVerticalApertureOffsetAttr(float((cy - h / 2.0) * mm_per_px))
    cam.CreateClippingRangeAttr(Gf.Vec2f(NEAR_M * conv.scale, FAR_M * conv.scale))
    m = conv.frames(camera.world_from_camera)
    cam.AddTransformOp().Set(Gf.Matrix4d(m.T.tolist()))
    prim = cam.GetPrim()
    prim.SetCustomDataByKey("wakeup:imageWidth", w)
    prim.SetCustomDataByKey("wakeup:imageHeight", h)
    return cam


def read_camera(prim: Usd.Prim, conv_back: WorldConversion) -> PhotoCamera | None:
    """The `PhotoCamera` of a camera prim, back in the project world (`conv_back` is the
    inverse of the conversion used when writing); None when the prim does not record the
    photo's pixel size (a camera not written by us: pixels cannot be recovered)."""
    cam = UsdGeom.Camera(prim)
    w = int(prim.GetCustomDataByKey("wakeup:imageWidth") or 0)
    h = int(prim.GetCustomDataByKey("wakeup:imageHeight") or 0)
    if w <= 0 or h <= 0:
        return None
    h_ap = float(cam.GetHorizontalApertureAttr().Get())
    v_ap = float(cam.GetVerticalApertureAttr().Get())
    mm_per_px = h_ap / w
    focal_px = float(cam.GetFocalLengthAttr().Get()) / mm_per_px
    cx = w / 2.0 - float(cam.GetHorizontalApertureOffsetAttr().Get()) / mm_per_px
    cy = h / 2.0 + float(cam.GetVerticalApertureOffsetAttr().Get()) / (v_ap / h)
    local = UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(Usd.TimeCode.Default())
    m = np.array(local, dtype=np.float64).T
    return PhotoCamera(
        width=w,
        height=h,
        focal_px=focal_px,
        principal=(cx, cy),
        world_from_camera=conv_back.frames(m),
    )
