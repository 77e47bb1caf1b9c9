"""Stopping and standing, recordings of what was simulated, pushes: with PD-on-reference control and an
untrained interpolator (the checks are about the plan and the loop, not about the models)."""

from __future__ import annotations

import numpy as np
import pytest

from hsn_sim.controller import Controller, ControllerConfig, ZeroPolicy
from hsn_sim.controller.planner import Planner, standing_pose
from hsn_sim.controller.pushes import Pushes
from hsn_sim.controller.recording import RunRecorder
from hsn_sim.generator.hierarchical import HierarchicalGenerator
from hsn_sim.generator.interp import InterpConfig, InterpModel, Interpolator
from hsn_sim.generator.search import MemoryBank
from hsn_sim.sim.model import load_humanoid
from hsn_sim.sim.recording import Recording

# the plan as planned: not carried after the character, nor planned again towards a goal it misses
STILL = dict(recentre_rate=0.0, rewind_seconds=0.0, missed_goal_seconds=float("inf"))


@pytest.fixture(scope="module")
def generator(dataset):
    bank = MemoryBank.from_dataset(dataset, "train", contents=["walk"])
    return HierarchicalGenerator(bank, InterpModel(Interpolator(InterpConfig())))


@pytest.fixture(scope="module")
def stand_height(generator) -> float:
    """The pelvis height of the pose the controller stands in (the imported data's)."""
    return float(Planner(generator, None, 0, load_humanoid()).standing[0, 2])


def test_the_controller_stands_as_the_people_of_its_data_stand():
    from hsn_sim.controller.planner import data_standing_pose
    from hsn_sim.data.dataset import Dataset
    from hsn_sim.motion import Motion, rotation_z

    base = standing_pose(load_humanoid())

    def held(pose, heading, xy, frames=20):
        pose = pose @ rotation_z(heading).T
        pose[:, :2] += xy
        return Motion(np.repeat(pose[None], frames, axis=0), 30.0)

    crouched = base.copy()
    crouched[:, 2] -= 0.3  # farthest from the mean of the three
    lower = base.copy()
    lower[:, 2] -= 0.05  # nearest the mean of the three
    steps = np.repeat(base[None], 20, axis=0)
    steps[:, :, 0] += np.arange(20)[:, None] * 0.05  # 1.5 m/s: neither end stands still
    walking = Motion(steps, 30.0)
    dataset = Dataset.from_motions(
        [held(base, 1.0, (3.0, 4.0)), held(crouched, -2.0, (1.0, 0.0)), held(lower, 0.5, (0, 0)), walking]
    )
    pose = data_standing_pose(dataset)  # each still clip gives its first and last frame: the mean is 0.117 m down
    np.testing.assert_allclose(pose, lower, atol=1e-5)  # at the origin, facing +X
    assert data_standing_pose(Dataset.from_motions([walking])) is None


def pelvis_speed(positions: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.diff(positions[:, 0], axis=0), axis=1) * 30.0


def test_the_standing_pose_is_the_models_keyframe_on_the_floor():
    import mujoco

    h = load_humanoid()
    pose = standing_pose(h)
    assert np.allclose(pose[0, :2], 0.0) and 0.85 < pose[0, 2] < 1.05
    data = mujoco.MjData(h.model)
    data.qpos[:] = h.model.key("stand").qpos
    mujoco.mj_kinematics(h.model, data)
    keyframe = data.xpos[h.body_ids]
    assert np.allclose(np.linalg.norm(pose - pose[0], axis=1), np.linalg.norm(keyframe - keyframe[0], axis=1))  # a rigid move
    assert np.allclose(pose[:, 2], keyframe[:, 2])


def test_with_no_goal_the_controller_plans_standing_and_stands(generator, stand_height):
    c = Controller(generator, ZeroPolicy(), goals=[], seed=0, config=ControllerConfig(**STILL))
    assert c.done and c.log.plan_seconds == []  # nothing to plan: standing is held
    summary = c.run(2.0, stop_when_done=False)
    tracked = np.array([c.reference_at(k) for k in range(len(c.log.qpos))])
    assert len(tracked) == 60 and np.allclose(tracked[:, 0, 2], stand_height)
    assert pelvis_speed(tracked).max() == 0.0 and summary["underruns"] == 0
    qpos = np.array(c.log.qpos)  # PD on the standing reference, 2 s: still up
    assert summary["falls"] == 0 and qpos[:, 2].min() > 0.8


def test_the_shipped_tracker_stands_with_no_goal(generator, stand_height):
    from hsn_sim.controller.setup import controller_policy

    c = Controller(generator, controller_policy("tracker"), goals=[], seed=0, config=ControllerConfig(rewind_seconds=0.0))
    summary = c.run(6.0, stop_when_done=False)
    qpos = np.array(c.log.qpos)
    assert summary["falls"] == 0 and qpos[:, 2].min() > stand_height - 0.1  # up the whole time
    assert np.linalg.norm(qpos[-1, :2] - qpos[0, :2]) < 0.15  # where it started
    assert np.linalg.norm(np.diff(qpos[-30:, :2], axis=0), axis=1).max() * 30 < 0.1  # and still in its last second


def test_after_the_last_goal_the_reference_stops_and_holds_still(generator, stand_height):
    goal = np.array([2.5, 0.0])
    c = Controller(generator, ZeroPolicy(), goals=[goal], seed=2, config=ControllerConfig(**STILL))
    recorder = RunRecorder()
    summary = c.run(12.0, hold=2.0, stop_on_fall=False, on_step=recorder)
    reference = recorder.recording(c).reference_positions
    if summary["all_goals_reached"]:  # the reference's pelvis passed the goal and it stood the hold after it
        assert summary["ended"] == "all_goals_reached"
        assert len(c.log.qpos) == round((c.reached[0] + 2.0) * 30)
    plan = c.positions  # the whole plan: into standing near the goal, then held
    still = np.flatnonzero(pelvis_speed(plan) > 0)[-1] + 1  # the first frame of the hold
    assert len(plan) - still >= c.config.hold_frames
    assert np.allclose(plan[still:, 0, 2], stand_height)
    assert np.linalg.norm(plan[:still, 0, :2] - goal, axis=1).min() < 0.5  # it passed the goal before stopping
    n = generator.interp.frames  # the stop: n - 2 frames of transition, then the pose, a steady stop's distance on
    end, before = plan[still - n + 1, 0, :2], plan[still - n, 0, :2]
    np.testing.assert_allclose(plan[still, 0, :2], end + 0.5 * (end - before) * (n - 1), atol=1e-9)
    walking = pelvis_speed(plan[still - n - 60 : still - n - 30]).mean()
    assert np.linalg.norm(end - before) * 30 < 0.5 * walking  # the walk slowed down before the stop
    assert pelvis_speed(reference[-30:]).max() == 0.0  # what the character tracked in its last second


def test_a_new_goal_starts_walking_from_standing(generator, stand_height):
    c = Controller(generator, ZeroPolicy(), goals=[], seed=3, config=ControllerConfig(**STILL))
    for _ in range(10):
        c.step()
    assert c.buffer.at_rest
    c.add_goal([2.0, 1.0])
    c.step()  # the leg is generated by add_goal and retargeted onto the buffer by the next step
    plan = c.positions[c.frame :]
    speed = pelvis_speed(plan)
    assert speed[0] < 0.2 and speed.max() > 0.5  # from rest into a walk
    assert np.linalg.norm(plan[:, 0, :2] - [2.0, 1.0], axis=1).min() < 0.5


def test_a_start_from_rest_speeds_up_and_a_stop_slows_down_over_the_ramp():
    from hsn_sim.controller.planner import eased, ramp_phases, resampled

    # floor 0.5 over 4 frames: speeds 0.5, 0.625, 0.75, 0.875 (sum 2.75), scaled to end on frame 3
    expected = np.r_[np.array([0.0, 0.5, 1.125, 1.875, 2.75]) * 3 / 2.75, np.arange(4.0, 10.0)]
    np.testing.assert_allclose(ramp_phases(10, ramp=4, floor=0.5), expected)
    line = np.arange(10.0)[:, None, None] * np.ones((1, 21, 3))  # a pelvis moving 1 m per frame
    np.testing.assert_allclose(resampled(line, expected)[:, 0, 0], expected)
    walk = np.arange(100.0)[:, None, None] * np.ones((1, 21, 3))
    both = eased(walk, start=True, stop=True)[:, 0, 0]
    assert both[0] == 0.0 and both[-1] == 99.0  # the whole motion, played from its first frame to its last
    steps = np.diff(both)
    assert steps[0] == pytest.approx(0.2, rel=0.1) and steps[-1] == pytest.approx(0.2, rel=0.1)  # RAMP_FLOOR
    assert np.allclose(steps[40:-40], 1.0) and len(both) > 100  # full speed between, the ramps take longer


def test_a_scenario_starts_standing_and_the_same_seed_gives_the_same_run(generator, stand_height):
    runs = []
    for _ in range(2):
        c = Controller.scenario(generator, ZeroPolicy(), seed=5)
        assert np.allclose(c.positions[0, 0, 2], stand_height) and np.array_equal(c.positions[0], c.positions[1])
        c.run(1.5, stop_when_done=False, stop_on_fall=False)
        runs.append(np.array(c.log.qpos))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_a_saved_run_loads_and_plays_back_with_the_ghost(generator, tmp_path):
    import imageio.v2 as imageio

    from hsn_sim.cli import main

    c = Controller(generator, ZeroPolicy(), goals=[[1.5, 0.0]], seed=0)
    recorder = RunRecorder()
    c.run(2.0, stop_when_done=False, stop_on_fall=False, on_step=recorder)
    path = recorder.recording(c, {"test": True}).save(tmp_path / "run.npz")
    run = Recording.load(path)
    assert len(run) == 60 and run.fps == 30.0 and run.provenance["test"]
    np.testing.assert_array_equal(run.qpos, np.array(c.log.qpos))
    np.testing.assert_array_equal(run.reference_positions, np.array([c.reference_at(k) for k in range(60)]))
    np.testing.assert_array_equal(run.goals, [[1.5, 0.0]])
    assert np.isnan(run.goals_reached_s).all() == (c.reached[0] is None)
    frames = {}
    for ghost in ("over", "none"):
        video = tmp_path / f"{ghost}.mp4"
        assert main(["play", str(path), "--video", str(video), "--size", "160x128", "--ghost", ghost]) == 0
        frames[ghost] = imageio.mimread(video)
    assert len(frames["over"]) == 60 and frames["over"][0].shape == (128, 160, 3)
    differs = [np.abs(a.astype(int) - b.astype(int)).sum() for a, b in zip(frames["over"], frames["none"], strict=True)]
    assert min(differs) > 0  # the ghost (the reference tracked) is drawn in every frame


def test_a_damaged_recording_is_refused(tmp_path):
    with pytest.raises(ValueError, match="reference_positions has shape"):
        Recording(np.zeros((5, 42)), np.zeros((5, 42)), np.zeros((4, 21, 3)), 30.0)
    path = tmp_path / "not.npz"
    np.savez(path, qpos=np.zeros((3, 42)))
    with pytest.raises(ValueError, match="cannot load a recording .not a recording"):
        Recording.load(path)


def test_pushes_move_the_character_and_are_counted(generator):
    def run(pushes):
        c = Controller(generator, ZeroPolicy(), goals=[], seed=0, config=ControllerConfig(**STILL))
        c.run(3.0, stop_when_done=False, stop_on_fall=False, on_step=pushes)
        return c, np.array(c.log.qpos)

    pushes = Pushes(seed=1, force=400.0, seconds=0.2, interval=(0.5, 0.5), until=1.0)
    np.testing.assert_array_equal(pushes.starts, [15])  # one push, at 0.5 s
    c, pushed = run(pushes)
    _, quiet = run(None)
    np.testing.assert_array_equal(pushed[:15], quiet[:15])  # the force acts from the 16th step (at 0.5 s) on
    assert not np.array_equal(pushed[15], quiet[15])
    moved = (pushed[30, :2] - quiet[30, :2]) @ pushes.forces[0, :2] / 400.0
    assert moved > 0.02  # pushed the way the force points
    report = pushes.report(c)
    fell = any(15 <= f < 75 for f in pushes.falls)
    assert report["given"] == report["judged"] == 1 and report["absorbed"] == (0 if fell else 1)
    assert report["absorbed"] == int(c.log.falls == 0)
    with pytest.raises(ValueError, match="positive numbers"):
        Pushes(0, force=-1.0)


@pytest.mark.parametrize("version", ["v0", "v1"])
def test_the_environment_takes_its_reference_through_one_method(version):
    from hsn_sim.envs.library import MotionLibrary
    from hsn_sim.envs.track import TrackingEnv as TrackingEnvV0
    from hsn_sim.envs.tracking import TrackingEnv
    from hsn_sim.envs.tracking.references import held, standing_pose

    clip = held(standing_pose(), 2.0)
    env = (
        TrackingEnvV0(MotionLibrary([clip]), termination_distance=np.inf)
        if version == "v0"
        else TrackingEnv(MotionLibrary([clip]))
    )
    env.reset(options={"clip": 0, "frame": 10})
    longer = held(standing_pose(), 3.0)
    env.set_reference(longer, dropped=4)
    assert env.frame == 6
    if version == "v0":
        assert env.library.clips[0] is longer
    else:  # the bank reads the clip's own arrays: a shift in place handed over again is what is tracked
        assert env.batch.bank.qpos is longer.qpos and env.batch.bank.length(0) == 90
        before = env.batch.observe()[0]
        longer.body_pos[7:, :, 0] += 1.0  # the next reference frame, a metre ahead
        env.set_reference(longer)
        moved = env.batch.observe()[0]
        # the first reference block's "reference minus simulated" positions (its second 63 inputs) grow by 1 m in x
        first = 313 + 63
        assert np.allclose((moved - before)[first : first + 63 : 3], 1.0, atol=1e-5)
    with pytest.raises(ValueError, match="dropped 7 frames"):
        env.set_reference(longer, dropped=7)


def test_demo_and_tracker_evaluation_save_what_they_simulated(imported, mocap, tmp_path, capsys):
    import json

    from hsn_sim.cli import main
    from hsn_sim.io.load import load_motion

    run, bvh = tmp_path / "run.npz", tmp_path / "run.bvh"
    demo = ["demo", "--headless", "--policy", "zero", "--duration", "2", "--goal", "1,0", "--cache", str(imported[0])]
    assert main([*demo, "--save", str(run), "--bvh", str(bvh), "--hold", "0.5"]) == 0
    summary = json.loads(capsys.readouterr().out)
    recording = Recording.load(run)
    assert len(recording) == round(summary["simulated_seconds"] * 30) and summary["saved"] == str(run)
    np.testing.assert_array_equal(recording.goals, [[1.0, 0.0]])
    motion = load_motion(bvh)
    assert len(motion) == len(recording) and motion.fps == 30.0
    np.testing.assert_allclose(motion.positions[:, 0], recording.simulated().body_positions[:, 0], atol=2e-3)

    folder = tmp_path / "episodes"
    clip = mocap / "deepmimic/motions/humanoid3d_walk.txt"
    evaluation = ["eval", "tracker", "tracker_controller", "--motions", str(clip), "--max-seconds", "1"]
    assert main([*evaluation, "--save-folder", str(folder), "--log-folder", str(tmp_path / "runs")]) == 0
    files = sorted(folder.glob("*.npz"))
    assert len(files) == 1 and files[0].name.startswith("0000_")
    episode = Recording.load(files[0])
    assert 2 <= len(episode) <= 31 and episode.provenance["source"] == "hsn-sim eval tracker"
    assert main(["play", str(files[0]), "--video", str(tmp_path / "episode.mp4"), "--size", "160x128"]) == 0
