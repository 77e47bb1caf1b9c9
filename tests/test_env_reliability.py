"""Track-v0 used wrongly or after a failure: clear errors, a warning, state restored whole, one model per env."""

from __future__ import annotations

import json
import shutil
import warnings

import numpy as np
import pytest

from hsn_sim.envs.library import MotionLibrary
from hsn_sim.envs.track import TrackingEnv
from hsn_sim.motion import Motion
from hsn_sim.skeleton import canonical

ZERO = np.zeros(35, np.float32)


@pytest.fixture(scope="module")
def library():
    standing = Motion(np.broadcast_to(canonical().rest_positions, (20, 21, 3)), provenance={"source": "standing"})
    return MotionLibrary.from_motions([standing, standing])


def test_a_bad_clip_option_is_refused_with_the_valid_range(library):
    env = TrackingEnv(library)
    for bad in (7, 2, -1, 1.5, "0", True):
        with pytest.raises(ValueError, match=r"give a clip index 0 to 1 \(the library has 2 clips\)"):
            env.reset(options={"clip": bad})
    env.reset(options={"clip": 1})
    assert env.clip_index == 1


def test_a_step_past_the_clips_end_says_so(library):
    env = TrackingEnv(library, termination_distance=np.inf)
    env.reset(options={"clip": 0, "frame": 17})
    *_, truncated, _ = env.step(ZERO)
    assert not truncated
    *_, truncated, _ = env.step(ZERO)
    assert truncated
    with pytest.raises(RuntimeError, match=r"truncated at the end of clip 'standing' \(frame 19\); call reset\(\)"):
        env.step(ZERO)


def test_a_step_after_termination_warns_once(library):
    env = TrackingEnv(library)
    env.reset(options={"clip": 0, "frame": 0})
    env.data.qvel[:] = 1e12
    assert env.step(ZERO)[2]
    with pytest.warns(UserWarning, match="after the episode terminated"):
        env.step(ZERO)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.step(ZERO)  # once
        env.reset(options={"clip": 0, "frame": 0})
        env.step(ZERO)


def test_envs_do_not_share_a_model(library):
    a, b = TrackingEnv(library), TrackingEnv(library)
    a.model.opt.timestep = 0.01
    assert b.model.opt.timestep != 0.01 and a.model is not b.model


def test_a_rewind_past_a_physics_error_forgets_it(library):
    """After restoring a state saved before a physics error, the steps that follow are healthy again: MuJoCo's
    own warning counters go back with the state."""
    env = TrackingEnv(library, termination_distance=np.inf)
    env.reset(options={"clip": 0, "frame": 0})
    saved = env.save_state()
    env.data.qvel[:] = 1e12
    _, _, terminated, _, info = env.step(ZERO)
    assert terminated and "physics_error" in info and env.data.warning.number.sum() > 0
    env.restore_state(saved)
    assert env.data.warning.number.sum() == 0
    for _ in range(10):
        _, _, terminated, _, info = env.step(ZERO)
        assert "physics_error" not in info and not terminated


def test_a_policy_trained_with_another_mujoco_warns_on_load(tmp_path):
    from hsn_sim.paths import policies_dir
    from hsn_sim.rl.policy import TrackerPolicy

    folder = tmp_path / "policy"
    shutil.copytree(policies_dir() / "tracker_controller", folder)
    meta = json.loads((folder / "policy.json").read_text())
    meta["packages"]["mujoco"] = "0.0.1"
    (folder / "policy.json").write_text(json.dumps(meta))
    with pytest.warns(UserWarning, match="trained with MuJoCo 0.0.1, running MuJoCo"):
        TrackerPolicy.load(folder)
