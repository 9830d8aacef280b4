"""Every mocap clip, retargeted and written to USD, evaluates (UsdSkel) to our own FK."""

from __future__ import annotations

import numpy as np
import pytest
from test_motion_support import MOCAP_FILES, photo_pose_skeleton, template_skeleton

from exporter.body.template import load_template
from exporter.character import Character, Material
from exporter.motion import MotionOptions, builtin_clip, bvh_clip
from exporter.motion.bake import clip_world

usd = pytest.importorskip("exporter.usd")


@pytest.mark.parametrize("rig", ["template", "photo_pose"])
def test_usd_joint_positions_equal_our_fk(rig, tmp_path):
    from pxr import Usd, UsdSkel

    skeleton = template_skeleton() if rig == "template" else photo_pose_skeleton()
    body = load_template().shape()
    clips = [bvh_clip(p, skeleton, MotionOptions(root="root-motion")) for p in MOCAP_FILES]
    clips.append(builtin_clip("run", skeleton))
    ch = Character("motion", body.mesh(), body.skin, skeleton, Material(), tuple(clips))
    path = usd.write_character(ch, tmp_path / "motion.usdc")
    stage = Usd.Stage.Open(str(path))
    tcps = stage.GetTimeCodesPerSecond()
    vset = stage.GetDefaultPrim().GetVariantSet("clip")
    assert set(vset.GetVariantNames()) >= {c.name for c in clips}
    for clip in clips:
        vset.SetVariantSelection(clip.name)
        cache = UsdSkel.Cache()
        cache.Populate(UsdSkel.Root(stage.GetDefaultPrim()), Usd.TraverseInstanceProxies())
        query = cache.GetSkelQuery(UsdSkel.Skeleton(stage.GetPrimAtPath("/Character/Skeleton")))
        ours = clip_world(clip, skeleton)[:, :, :3, 3]
        frames = np.unique(np.linspace(0, clip.frame_count - 1, 7).round().astype(int))
        for f in frames:
            xf = query.ComputeJointSkelTransforms(Usd.TimeCode(f * tcps / clip.fps))
            theirs = np.array(xf)[:, 3, :3]  # USD matrices act on row vectors
            gap = np.abs(theirs - ours[f]).max()
            assert gap < 1e-4, (clip.name, f, gap)
