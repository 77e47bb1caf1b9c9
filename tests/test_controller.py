"""The real-time controller, headless, with PD-on-reference control and an untrained interpolator
(the checks are about the loop, not about the quality of the models)."""

from __future__ import annotations

import numpy as np
import pytest

from hsn_sim.controller import Controller, ControllerConfig, ZeroPolicy, scenario_goals, scenario_time_limit
from hsn_sim.generator.hierarchical import HierarchicalGenerator
from hsn_sim.generator.interp import InterpConfig, InterpModel, Interpolator
from hsn_sim.generator.search import MemoryBank, packaged_bank
from hsn_sim.motion import facing_directions


@pytest.fixture(scope="module")
def generator(dataset):
    bank = MemoryBank.from_dataset(dataset, "train", contents=["walk"])
    return HierarchicalGenerator(bank, InterpModel(Interpolator(InterpConfig())))


def test_headless_scenario_summary_matches_the_recorded_trajectory(generator):
    goals = [[2.5, 0.0], [3.5, 2.0]]
    c = Controller(generator, ZeroPolicy(), goals=goals, seed=0, duration=8.0, config=ControllerConfig(recentre_rate=0.0))
    summary = c.run(8.0, stop_when_done=False, stop_on_fall=False)
    qpos = np.array(c.log.qpos)
    assert summary["simulated_seconds"] == pytest.approx(len(qpos) / 30)
    assert summary["underruns"] == 0
    assert summary["planning_ms"]["count"] >= 1
    for g, report in zip(goals, summary["goals"], strict=True):
        dist = np.linalg.norm(qpos[:, :2] - np.asarray(g), axis=1)
        assert report["closest_m"] == pytest.approx(dist.min())
        if report["reached"]:
            first = int(np.argmax(dist < c.config.goal_radius))
            assert report["time_s"] == pytest.approx((first + 1) / 30)
    assert summary["mean_body_error_m"] == pytest.approx(np.mean(c.log.body_error))
    # the reference itself leads to the goals in order (not recentred on the falling character here)
    ref_root = c.positions[:, 0, :2]
    for g in goals:
        assert np.linalg.norm(ref_root - g, axis=1).min() < 0.5


class FarSightedZeroPolicy(ZeroPolicy):
    far_frames = (20,)


@pytest.mark.parametrize("policy", [ZeroPolicy(), FarSightedZeroPolicy()], ids=["near", "far"])
def test_goal_change_replans_without_a_jump(generator, dataset, policy):
    c = Controller(generator, policy, goals=[[3.0, 0.0]], seed=1, config=ControllerConfig(reset_on_fall=True))
    assert c.horizon == max((2, *policy.far_frames))
    assert c.obs.shape == (1 + 60 + 126 + 63 + 63 + 315 * (2 + len(policy.far_frames)),)
    for _ in range(45):
        c.step()
    cut = c.frame + c.horizon + c.config.keep_after_replan  # the frames the policy has looked at stay
    c.set_goals([[1.0, 3.0]])
    jumps = np.linalg.norm(np.diff(c.positions, axis=0), axis=-1).max(-1)  # (T - 1,) largest joint step
    real = np.concatenate(
        [
            np.linalg.norm(np.diff(dataset.motion(i).positions, axis=0), axis=-1).max(-1)
            for i, clip in enumerate(dataset.clips)
            if clip.split == "held_out"
        ]
    )
    p99 = np.percentile(real, 99)
    assert jumps[cut - 3 : cut + 3].max() < p99
    assert np.linalg.norm(c.positions[:, 0, :2] - [1.0, 3.0], axis=1).min() < 0.5  # replanned towards the new goal


def test_bad_goals_are_refused(generator):
    with pytest.raises(ValueError, match="goal 1 is not finite"):
        Controller(generator, ZeroPolicy(), goals=[[1.0, 0.0], [np.nan, 2.0]])
    with pytest.raises(ValueError, match="goal 0 .* is 6[0-9.]* m from the previous point; the limit is 50 m"):
        Controller(generator, ZeroPolicy(), goals=[[60.0, 0.0]])
    with pytest.raises(ValueError, match="out of reach within 10 s"):
        Controller(generator, ZeroPolicy(), goals=[[10.0, 0.0], [10.0, 10.0]], duration=10.0)


def test_packaged_bank_needs_no_dataset():
    bank = packaged_bank()
    contents = {bank.label(i, "content") for i in range(len(bank))}
    assert contents == {"deepmimic_walk", "deepmimic_run"}
    # curved unrolls: windows whose facing turns, in both directions
    turns = []
    for i in range(0, len(bank), 7):
        f = bank.motion(i).facing
        turns.append(np.arctan2(f[-1, 1], f[-1, 0]) - np.arctan2(f[0, 1], f[0, 0]))
    turns = np.angle(np.exp(1j * np.array(turns)))
    assert turns.min() < -0.3 and turns.max() > 0.3


def test_scenarios_follow_their_rules():
    assert scenario_time_limit(np.zeros(2), np.array([[3.0, 0.0], [3.0, 4.0]])) == pytest.approx(2 * 7.0 + 5.0)
    counts = set()
    for seed in range(50):
        heading = 0.3 * seed
        goals = scenario_goals(np.array([1.0, -2.0]), heading, seed)
        counts.add(len(goals))
        steps = np.diff(np.vstack([[1.0, -2.0], goals]), axis=0)
        legs = np.linalg.norm(steps, axis=1)
        assert np.all((legs >= 2.0) & (legs <= 6.0))
        headings = np.concatenate([[heading], np.arctan2(steps[:, 1], steps[:, 0])])
        turns = np.angle(np.exp(1j * np.diff(headings)))
        assert np.all(np.abs(turns) <= np.pi / 2 + 1e-9)
        np.testing.assert_array_equal(goals, scenario_goals(np.array([1.0, -2.0]), heading, seed))
    assert counts == {3, 4, 5}


def test_a_given_action_drives_the_same_loop(generator):
    goals = [[2.5, 0.0]]
    with_policy = Controller(generator, ZeroPolicy(), goals=goals, seed=3, config=ControllerConfig(rewind_seconds=0.0))
    without = Controller(generator, None, goals=goals, seed=3)
    assert not without.rewinding  # training in the loop: the falls are what the policy learns from
    for _ in range(40):
        a = with_policy.step()
        b = without.step(np.zeros(35))
        assert a["reward"] == b["reward"]
    np.testing.assert_array_equal(with_policy.log.qpos, without.log.qpos)
    with pytest.raises(ValueError, match="no policy: pass each step's action"):
        without.step()


def test_a_scenario_is_drawn_from_its_start_and_faces_its_first_goal(generator):
    c = Controller.scenario(generator, ZeroPolicy(), seed=4)
    probe = Controller(generator, ZeroPolicy(), seed=4)  # the same seed draws the same start window
    start = probe.positions[-1]
    fx, fy = facing_directions(start[None])[0]
    goals = scenario_goals(start[0, :2], float(np.arctan2(fy, fx)), 4)
    np.testing.assert_array_equal(c.goals, goals)
    assert c.duration == pytest.approx(scenario_time_limit(start[0, :2], goals))
    fx, fy = facing_directions(c.positions[1][None])[0]
    to_goal = goals[0] - c.positions[1, 0, :2]
    assert np.degrees(abs(np.angle(complex(fx, fy) / complex(*to_goal)))) < 10.0


def test_a_far_goal_is_planned_in_legs(generator):
    from hsn_sim.controller import PLAN_REACH

    goal = np.array([2.5 * PLAN_REACH, 0.0])
    c = Controller(generator, ZeroPolicy(), goals=[goal], seed=0, config=ControllerConfig(recentre_rate=0.0))
    while c.planned_goals < 1:
        c.step()
    assert len(c.log.plan_seconds) >= 3  # 15 m in legs of at most 6 m
    assert np.linalg.norm(c.positions[:, 0, :2] - goal, axis=1).min() < 0.5


def test_a_goal_passed_without_reaching_it_is_planned_for_again(generator):
    goal = np.array([2.5, 0.0])
    config = ControllerConfig(recentre_rate=0.0, goal_radius=0.01, reset_on_fall=True, rewind_seconds=0.0)
    c = Controller(generator, ZeroPolicy(), goals=[goal], seed=0, config=config)
    arrival, grace = c.queue.arrival[0], int(config.missed_goal_seconds * 30)
    assert np.linalg.norm(c.positions[arrival, 0, :2] - goal) < 0.5  # where the first plan arrives
    while c.log.missed_goal_replans == 0:
        assert c.frame + c.buffer.trimmed <= arrival + grace
        c.step()
    assert c.frame + c.buffer.trimmed == arrival + grace + 1  # the first step past the grace
    assert c.queue.arrival[0] > c.frame and c.planned_goals == 1
    ahead = c.positions[c.frame :, 0, :2]
    assert np.linalg.norm(ahead - goal, axis=1).min() < 0.5  # the new plan leads back to the goal


def test_a_goal_queue_tells_a_passed_goal_from_one_ahead():
    from hsn_sim.controller.goals import GoalQueue

    q = GoalQueue(np.zeros(2), [[2.0, 0.0], [4.0, 0.0]], None)
    assert not q.missed(100, 30)  # nothing planned yet
    q.planned, q.arrival[0] = 1, 50
    assert not q.missed(80, 30) and q.missed(81, 30)
    q.unplan_pending()  # replanning: no arrival until a new plan leads there
    assert q.planned == 0 and q.arrival == [None, None] and not q.missed(200, 30)
    q.planned, q.arrival[0] = 1, 150
    q.measure(np.array([1.9, 0.0]), 2.7, 0.5)  # reached: the next goal is not planned yet
    assert not q.missed(300, 30)


# --- rewinding a fall, with the shipped tracker and generator (they walk; the tests shove) ---
@pytest.fixture(scope="module")
def shipped(imported):
    from hsn_sim.controller.setup import controller_generator
    from hsn_sim.paths import policies_dir
    from hsn_sim.rl.policy import TrackerPolicy

    # a Track-v0 tracker: the shoves below collapse it through Track-v0's servo ranges
    return controller_generator(imported[0]), TrackerPolicy.load(policies_dir() / "tracker_controller")


def walking_start(generator, goals, seed: int = 0):
    """A start in stride (the first frames of a random walking window, facing the first goal): today's tracker
    falls when it starts standing, and these tests are about rewinding falls they cause themselves."""
    bank = generator.bank
    walks = [i for i in range(len(bank)) if (bank.label(i, "content") or "").endswith("_walk")]
    start = bank.motion(walks[int(np.random.default_rng(seed).integers(len(walks)))]).slice(0, 2)
    return start.transformed(float(np.arctan2(goals[0][1], goals[0][0])))


class Shove:
    """The shipped tracker until the log holds ``at`` steps, then every servo to the end of its range (the
    character collapses); with ``once``, only until the controller has rewound once."""

    def __init__(self, policy, at: int, once: bool = False):
        self.policy, self.at, self.once, self.controller = policy, at, once, None
        self.future_frames, self.far_frames = policy.future_frames, policy.far_frames

    def act(self, obs, deterministic=True):
        c = self.controller
        shove = len(c.log.qpos) >= self.at and not (self.once and c.log.rewinds)
        return np.ones(35, np.float32) if shove else self.policy.act(obs)


def shoved(shipped, at: int, once: bool = False, goals=((3.0, 0.0), (5.0, 3.0))):
    generator, policy = shipped
    shove = Shove(policy, at, once)
    c = Controller(generator, shove, goals=goals, seed=0, start=walking_start(generator, goals))
    shove.controller = c
    rewinds = []
    restore = c.restore
    c.restore = lambda back: (rewinds.append(back), restore(back))[1]
    return c, rewinds


def touches_ground(c: Controller, qpos: np.ndarray) -> bool:
    import mujoco

    env = c.env
    d = mujoco.MjData(env.model)
    d.qpos[:] = qpos
    mujoco.mj_forward(env.model, d)
    geoms = d.contact.geom[: d.ncon]
    other = np.where(geoms[:, 0] == env.floor, geoms[:, 1], np.where(geoms[:, 1] == env.floor, geoms[:, 0], -1))
    return bool(np.any(~env.allowed_ground[other[other >= 0]]))


def test_restore_puts_the_controller_back_exactly(shipped):
    c, _ = shoved(shipped, at=10**6, goals=((4.0, 0.0), (8.0, 2.0), (10.0, 6.0)))
    for _ in range(30):
        c.step()
    qpos, obs, buffer = c.env.data.qpos.copy(), c.obs.copy(), c.positions.copy()
    reference = c.clip.qpos.copy()
    for _ in range(90):  # recentring moves the frames ahead, and plans are appended
        c.step()
    first_run = np.array(c.log.qpos[30:])
    assert len(c.positions) > len(buffer)
    c.restore(90)
    assert len(c.log.qpos) == len(c.log.reference_frame) == 30
    np.testing.assert_array_equal(c.env.data.qpos, qpos)
    np.testing.assert_array_equal(c.obs, obs)
    np.testing.assert_allclose(c.positions, buffer, atol=1e-12)
    np.testing.assert_allclose(c.clip.qpos, reference, atol=1e-12)
    for _ in range(90):  # the same random state: the same plans and the same motion again
        c.step()
    np.testing.assert_allclose(np.array(c.log.qpos[30:]), first_run, atol=1e-8)
    with pytest.raises(ValueError, match="can rewind 1 to 90 steps, not 91"):
        c.restore(91)


def test_a_fall_undone_leaves_no_trace_in_the_kept_motion(shipped):
    c, rewinds = shoved(shipped, at=100, once=True)
    summary = c.run(6.0, stop_when_done=False)
    assert rewinds == [45]  # 1.5 s at 30 Hz
    assert summary["rewinds"] == 1 and summary["falls"] == 0
    assert summary["simulated_seconds"] == pytest.approx(6.0)
    assert not any(touches_ground(c, q) for q in c.log.qpos)
    assert len(c.log.body_error) == len(c.log.qpos)


def test_a_fall_that_comes_back_is_rewound_further_then_kept(shipped):
    c, rewinds = shoved(shipped, at=100)
    summary = c.run(10.0, stop_when_done=False)
    cfg = c.config
    assert summary["rewinds"] == len(rewinds) == cfg.rewind_tries == 4
    assert summary["falls"] == 1
    # 1.5 s, then 0.5 s further each time, never past the oldest step kept (3 s behind the front)
    assert rewinds[:2] == [45, 60]
    assert all(back <= 45 + 15 * k for k, back in enumerate(rewinds))
    assert touches_ground(c, c.log.qpos[-1])  # the run stops at the fall kept
    assert not any(touches_ground(c, q) for q in c.log.qpos[:-5])


def test_pending_goals_follow_the_times_reached(shipped):
    generator, policy = shipped
    goals = [[1.5, 0.0], [3.0, 0.0]]
    c = Controller(generator, policy, goals=goals, seed=0, start=walking_start(generator, goals))
    c.run(8.0)
    assert c.done
    for step in range(len(c.log.qpos)):
        expected = [g for g, t in zip(c.goals, c.reached, strict=True) if (step + 1) / 30 < t - 1e-9]
        np.testing.assert_array_equal(c.pending_goals_at(step), expected)
    assert len(c.pending_goals_at(0)) == 2 and len(c.pending_goals_at(len(c.log.qpos) - 1)) == 0


def test_a_video_shows_the_motion_kept_frame_by_frame(shipped, tmp_path):
    import imageio.v2 as imageio

    from hsn_sim.viz.demo import record_video
    from hsn_sim.viz.render import VideoSettings

    c, rewinds = shoved(shipped, at=60, once=True)
    summary = record_video(c, tmp_path / "run.mp4", 3.0, VideoSettings(width=160, height=128))
    assert rewinds == [45] and summary["falls"] == 0
    frames = imageio.mimread(tmp_path / "run.mp4")
    assert len(frames) == len(c.log.qpos) == 90  # one frame per step kept, none of those rewound
    assert frames[0].shape == (128, 160, 3)


def test_the_viewer_shows_only_what_is_kept_and_keys_act_on_the_step_shown(shipped, monkeypatch):
    """The viewer's loop with MuJoCo's passive viewer stood in for (there is no display here)."""
    import contextlib

    import mujoco
    import mujoco.viewer

    from hsn_sim.viz import demo

    generator, policy = shipped
    c = Controller(generator, policy, goals=[[3.0, 0.0]], seed=0, start=walking_start(generator, [[3.0, 0.0]]))
    shown = []  # (qpos on screen, goals then) at every frame drawn

    class StandIn:
        def __init__(self, model, data, key_callback):
            self.data, self.press, self.user_scn = data, key_callback, mujoco.MjvScene(model, maxgeom=500)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def is_running(self):
            return True

        def lock(self):
            return contextlib.nullcontext()

        def sync(self):
            shown.append((self.data.qpos.copy(), len(c.goals)))
            if len(shown) == 30:
                self.press(ord("N"))  # a goal 3 m ahead of the character on screen

    monkeypatch.setattr(mujoco.viewer, "launch_passive", StandIn)
    monkeypatch.setattr(demo, "has_display", lambda: True)
    summary = demo.run_viewer(c, 4.0)
    assert len(shown) == len(c.log.qpos) == 120 and summary["simulated_seconds"] == pytest.approx(4.0)
    for k, (qpos, _) in enumerate(shown):  # frame k shows step k of the motion kept
        np.testing.assert_array_equal(qpos, c.log.qpos[k])
    assert [n for _, n in shown[:30]] == [1] * 30 and shown[30][1] == 2
    q = c.log.qpos[29]  # on screen when N was pressed
    heading = np.arctan2(2 * (q[3] * q[6] + q[4] * q[5]), 1 - 2 * (q[5] ** 2 + q[6] ** 2))
    np.testing.assert_allclose(c.goals[-1], q[:2] + 3.0 * np.array([np.cos(heading), np.sin(heading)]))
