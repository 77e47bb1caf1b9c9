"""scripts/generated_library.py --packaged: references planned as the controller plans them with nothing imported."""

from __future__ import annotations

import sys

import numpy as np

from hsn_sim.controller.planner import standing_pose
from hsn_sim.envs.library import MotionLibrary
from hsn_sim.sim.model import load_humanoid
from tests.scripts import load_script


def test_packaged_controller_references_stop_into_the_keyframe(tmp_path, monkeypatch):
    script = load_script("generated_library")
    walks = MotionLibrary.packaged()
    walks = MotionLibrary([c for c in walks.clips if "walk" in c.name], np.ones(5))
    walks.save(tmp_path / "walks.npz")
    out = tmp_path / "out.npz"
    argv = ["generated_library.py", "-o", str(out), "--packaged", "--controller", "--sequences", "1", "--hold", "1"]
    argv += ["--real", str(tmp_path / "walks.npz"), "--jump-margin", "3", "--seed", "2"]  # the limit: the packaged walks'
    monkeypatch.setattr(sys, "argv", argv)
    script.main()
    (clip,) = MotionLibrary.load(out).clips
    assert clip.name == "generated/packaged/controller-packaged/seed2/all/0"
    held = clip.body_pos[-30:]  # the last second: the stop's pose, held
    np.testing.assert_allclose(held, np.repeat(held[:1], 30, axis=0), atol=1e-9)
    assert np.abs(clip.qvel[-30:]).max() < 1e-6
    # standing in the model's keyframe (the demo's standing pose with nothing imported): its body heights
    keyframe = standing_pose(load_humanoid())
    np.testing.assert_allclose(held[0, :, 2], keyframe[:, 2], atol=0.02)
    first = clip.body_pos[0]  # the scenario starts standing in it too, at the origin
    np.testing.assert_allclose(first[:, 2], keyframe[:, 2], atol=0.02)
    assert np.linalg.norm(first[0, :2]) < 0.05 and np.linalg.norm(held[0, 0, :2]) > 1.0
