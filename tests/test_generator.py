"""Long-range generation: the (gamma, lambda) parameterisation, reference search, the interpolator and
the hierarchical generator."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from hsn_sim.generator import bones
from hsn_sim.generator.interp import InterpConfig, InterpModel, Interpolator
from hsn_sim.generator.search import SIGMA, MemoryBank, bent, check_goals, random_goals
from hsn_sim.motion import Motion, rotation_z
from hsn_sim.skeleton import canonical


def unit(x):
    return x / x.norm(dim=-1, keepdim=True)


def test_parameterisation_matches_the_paper_and_its_ends():
    torch.manual_seed(0)
    v1, vn = unit(torch.randn(50, 3, dtype=torch.float64)), unit(torch.randn(50, 3, dtype=torch.float64))
    gamma, lam = torch.rand(1, 50, dtype=torch.float64) * 1.5 - 0.2, torch.rand(1, 50, dtype=torch.float64) * 2 - 1
    omega = torch.arccos((v1 * vn).sum(-1))
    # the paper's double slerp, written out
    u = (torch.sin((1 - gamma) * omega)[..., None] * v1 + torch.sin(gamma * omega)[..., None] * vn) / torch.sin(omega)[..., None]
    v3 = torch.linalg.cross(v1, vn) / torch.sin(omega)[..., None]
    big_l = math.pi / 2
    paper = (torch.sin((1 - lam) * big_l)[..., None] * u + torch.sin(lam * big_l)[..., None] * v3) / math.sin(big_l)
    ours = bones.from_params(v1, vn, gamma, lam)
    torch.testing.assert_close(ours, paper)
    torch.testing.assert_close(ours.norm(dim=-1), torch.ones(1, 50, dtype=torch.float64))
    zeros = torch.zeros(1, 50, dtype=torch.float64)
    torch.testing.assert_close(bones.from_params(v1, vn, zeros, zeros)[0], v1)
    torch.testing.assert_close(bones.from_params(v1, vn, zeros + 1, zeros)[0], vn)
    g, lm = bones.to_params(v1, vn, ours)
    torch.testing.assert_close(bones.from_params(v1, vn, g, lm), ours)


def test_parallel_and_antiparallel_bones_give_no_nan():
    v1 = torch.tensor([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], dtype=torch.float64)
    for vn in (v1.clone(), -v1):
        path = bones.slerp_directions(v1, vn, 40)
        assert torch.isfinite(path).all()
        torch.testing.assert_close(path[0], v1)
        torch.testing.assert_close(path[-1], vn, atol=1e-6, rtol=0)
        torch.testing.assert_close(path.norm(dim=-1), torch.ones(40, 3, dtype=torch.float64))
        g = torch.full((1, 3), 0.5, dtype=torch.float64)
        assert torch.isfinite(bones.from_params(v1, vn, g, g)).all()


def test_forward_kinematics_keeps_bone_lengths_exactly():
    torch.manual_seed(1)
    dirs = unit(torch.randn(7, 20, 3))
    pos = bones.forward_kinematics(torch.randn(7, 3), dirs)
    sk = canonical()
    lengths = (pos[:, 1:] - pos[:, list(sk.parents[1:])]).norm(dim=-1)
    torch.testing.assert_close(lengths, torch.as_tensor(sk.bone_lengths[1:], dtype=torch.float32).expand(7, -1))
    torch.testing.assert_close(bones.directions(pos), dirs)


@pytest.fixture(scope="module")
def bank(dataset):
    return MemoryBank.from_dataset(dataset, "train")


def test_bank_distances_and_query_band(bank, dataset):
    k = 17
    m = bank.motion(k)
    assert bank.distance[k] == pytest.approx(np.linalg.norm(m.root_positions[-1, :2] - m.root_positions[0, :2]), abs=1e-6)
    disp = m.root_positions[-1, :2] - m.root_positions[0, :2]
    assert bank.alpha[k] == pytest.approx(np.arctan2(disp[1], disp[0]), abs=1e-6)
    rng = np.random.default_rng(0)
    for d in (0.5, 1.7, 3.2):
        i = bank.query(d, rng)
        assert d - SIGMA < bank.distance[i] < d
    i = bank.query(1e3, rng)  # beyond the bank: the longest window
    assert bank.distance[i] == bank.d_max


def test_placement_points_the_window_along_the_heading(bank):
    i = int(np.argmax(bank.distance > 2.0))
    p = bank.place(i, np.array([1.0, -2.0]), heading=np.pi / 3, target=float(bank.distance[i]))
    placed = bank.placed(p)
    np.testing.assert_allclose(placed.root_positions[0, :2], [1.0, -2.0], atol=1e-9)
    disp = placed.root_positions[-1, :2] - placed.root_positions[0, :2]
    assert np.arctan2(disp[1], disp[0]) == pytest.approx(np.pi / 3, abs=1e-9)


def test_cut_displacements_are_those_of_the_placed_frames(bank):
    """The goal-mode query weighs the part of each window a segment keeps, not the whole window."""
    for i, target in ((3, 1.0), (40, 2.5), (200, 50.0)):
        distance, alpha = bank.cut_displacements(target)
        p = bank.place(i, np.zeros(2), heading=0.0, target=target)
        root = bank.motion(i).slice(0, p.frames).root_positions[:, :2]
        disp = root[-1] - root[0]
        assert distance[i] == pytest.approx(np.linalg.norm(disp), abs=1e-9)
        assert alpha[i] == pytest.approx(np.arctan2(disp[1], disp[0]), abs=1e-9)
    distance, _ = bank.cut_displacements(50.0)  # nothing is cut
    np.testing.assert_allclose(distance, bank.distance, atol=1e-9)


def test_bent_path_turns_gradually_and_keeps_each_pose():
    """Five frames 1 m apart along +X, a joint 0.2 m to the left of the root: bent by 90 degrees, frame k
    turns by 22.5 k degrees and the root's k-th step points that way."""
    positions = np.zeros((5, 21, 3))
    positions[:, :, 0] = np.arange(5)[:, None]
    positions[:, :, 2] = 0.9
    positions[:, 1, 1] = 0.2
    out = bent(Motion(positions, 30.0), np.pi / 2).positions
    angles = np.radians(22.5) * np.arange(5)
    np.testing.assert_array_equal(out[0], positions[0])
    root = np.concatenate([[[0.0, 0.0]], np.cumsum(np.stack([np.cos(angles[1:]), np.sin(angles[1:])], axis=1), axis=0)])
    np.testing.assert_allclose(out[:, 0, :2], root, atol=1e-12)
    np.testing.assert_allclose(
        out[:, 1, :2] - out[:, 0, :2], 0.2 * np.stack([-np.sin(angles), np.cos(angles)], axis=1), atol=1e-12
    )
    np.testing.assert_array_equal(out[..., 2], positions[..., 2])


def test_placement_bends_what_the_turn_limit_leaves(bank):
    """Facing 0, heading 40 degrees, at most 5 degrees of turn at the seam: the window starts within 5 degrees
    of the facing and its path is bent until its displacement points at the heading."""
    i = int(np.argmin(np.abs(bank.alpha)))
    p = bank.place(i, np.array([1.0, 2.0]), np.radians(40), 50.0, facing=0.0, max_turn=np.radians(5), max_bend=np.radians(90))
    assert np.degrees(p.yaw) == pytest.approx(5.0)
    whole = bank.window(p).transformed(p.yaw, p.translation).root_positions
    np.testing.assert_allclose(whole[0, :2], [1.0, 2.0], atol=1e-9)
    disp = whole[-1, :2] - whole[0, :2]
    assert np.degrees(np.arctan2(disp[1], disp[0])) == pytest.approx(40.0, abs=1.0)
    assert bank.place(i, np.zeros(2), np.radians(40), 50.0, facing=0.0, max_turn=np.radians(5)).bend == 0.0


def test_random_goals_turn_at_most_a_right_angle(bank):
    rng = np.random.default_rng(3)
    goals = random_goals(np.zeros(2), 0.0, 6, bank, rng)
    legs = np.diff(np.vstack([np.zeros(2), goals]), axis=0)
    heading = np.unwrap(np.arctan2(legs[:, 1], legs[:, 0]))
    assert np.all(np.abs(np.diff(np.concatenate([[0.0], heading]))) <= np.pi / 2 + 1e-9)
    assert np.all(np.linalg.norm(legs, axis=1) <= bank.d_max + 1e-9)
    with pytest.raises(ValueError, match="segments must be at least 1"):
        random_goals(np.zeros(2), 0.0, 0, bank, rng)
    with pytest.raises(ValueError, match="goal 1 is not finite"):
        check_goals([[1, 2], [np.nan, 0]])


def test_bank_leaves_out_the_excluded_styles(dataset):
    """Walks without dataset 1's styles and dataset 2's "active": the training split's full-length walking
    windows every 30 frames of every other clip, counted by hand from the clips' lengths."""
    bank = MemoryBank.from_dataset(dataset, "train", contents=["walk"], exclude_styles=("dataset-1_", "dataset-2_active"))
    styles = {bank.label(i, "style") for i in range(len(bank))}
    assert styles and not any(s.startswith("dataset-1_") or s == "dataset-2_active" for s in styles)
    expected = sum(
        (c.frames - 120) // 30 + 1
        for c in dataset.clips
        if c.split == "train"
        and (c.content or "").endswith("_walk")
        and not (c.style or "").startswith(("dataset-1_", "dataset-2_active"))
        and c.frames >= 120
        and not c.loop
    )
    assert len(bank) == expected
    everything = MemoryBank.from_dataset(dataset, "train", contents=["walk"])
    assert {"dataset-2_active", "dataset-1_sad"} <= {everything.label(i, "style") for i in range(len(everything))}


def test_empty_bank_is_refused(dataset):
    with pytest.raises(ValueError, match="memory bank .* is empty"):
        MemoryBank(dataset, [], name="nothing")


def test_untrained_interpolator_is_the_slerp_baseline_and_equivariant(dataset):
    from hsn_sim.generator.evaluate_interp import slerp_transition
    from hsn_sim.generator.train_interp import generate, transition_clips

    clips, _, _ = transition_clips(dataset, "held_out", max_clips=4)
    clips = torch.as_tensor(clips)
    net = Interpolator(InterpConfig())  # zero-initialised heads
    out, full = generate(net, clips)
    torch.testing.assert_close(out["fused"], slerp_transition(clips), atol=1e-5, rtol=0)
    assert full.shape == (4, 40, 21, 3)
    # the world-frame API: moving both sides moves the transition with them
    model = InterpModel(net)
    before, after = clips[0, :2].double().numpy(), clips[0, 40:].double().numpy()
    rot, shift = rotation_z(0.7), np.array([3.0, -1.0, 0.0])
    base = model.transition(before, after)
    moved = model.transition(before @ rot.T + shift, after @ rot.T + shift)
    np.testing.assert_allclose(moved, base @ rot.T + shift, atol=1e-4)
    with pytest.raises(ValueError, match="after must have shape"):
        model.transition(before, after[:, :20])


def test_generator_structure_and_determinism(bank, tmp_path):
    from hsn_sim.generator.hierarchical import HierarchicalGenerator

    interp = InterpModel(Interpolator(InterpConfig()))
    gen = HierarchicalGenerator(bank, interp)
    start = bank.motion(3).slice(0, 2)
    end = bank.motion(40).transformed(0.3, (5.0, 2.0, 0.0)).slice(0, 2)
    a = gen.generate(start=start, end=end, segments=3, seed=7)
    b = gen.generate(start=start, end=end, segments=3, seed=7)
    np.testing.assert_array_equal(a.positions, b.positions)
    assert len(a.provenance["windows"]) == 3
    assert len(a) == 1 + sum(38 + f for f in a.provenance["window_frames"]) + 38 + 1
    np.testing.assert_allclose(a.positions[0], start.positions[-1])
    np.testing.assert_allclose(a.positions[-1], end.positions[0])
    sk = canonical()
    lengths = np.linalg.norm(a.positions[:, 1:] - a.positions[:, sk.parents[1:]], axis=-1)
    assert np.abs(lengths - sk.bone_lengths[1:]).max() < 1e-3
    c = gen.generate(start=start, goals=[[4.0, 0.0], [4.0, 4.0]], seed=1)
    assert np.linalg.norm(c.positions[-1, 0, :2] - [4.0, 4.0]) < 1.0  # the last goal is reached
    with pytest.raises(ValueError, match="segments of at least 1"):
        gen.generate(start=start, segments=0)
    with pytest.raises(ValueError, match="goal 0 is not finite"):
        gen.generate(start=start, goals=[[np.inf, 0.0]])
    with pytest.raises(ValueError, match="no style model"):
        gen.generate(start=start, segments=1, style="random")


def test_interp_training_resumes_exactly(imported, tmp_path):
    from hsn_sim.generator.train_interp import InterpTrainConfig, train_interp

    tiny = InterpConfig(hidden=16, fusion_hidden=16)
    config = InterpTrainConfig(cache=str(imported[0]), epochs=2, max_clips=96, batch_size=32, log_folder=str(tmp_path / "a"))
    run_a = train_interp(config, progress=False, net_config=tiny)
    config_b = InterpTrainConfig(**{**config.__dict__, "epochs": 1, "log_folder": str(tmp_path / "b")})
    run_b = train_interp(config_b, progress=False, net_config=tiny)
    run_b = train_interp(InterpTrainConfig(**{**config_b.__dict__, "epochs": 2}), resume=str(run_b), progress=False)
    a, b = InterpModel.load(run_a / "model.pt"), InterpModel.load(run_b / "model.pt")
    for (name, pa), pb in zip(a.net.state_dict().items(), b.net.state_dict().values(), strict=True):
        torch.testing.assert_close(pa, pb, rtol=0, atol=0, msg=name)


def test_foot_locking_holds_a_sliding_planted_foot(dataset):
    from hsn_sim.generator.footlock import LEGS, lock_feet

    stand = dataset.motion(0).positions[0]
    T = 30
    positions = np.repeat(stand[None], T, axis=0)
    hip, knee, ankle, toe = LEGS["left"]
    slide = np.zeros((T, 3))
    slide[:, 0] = np.linspace(0.0, 0.06, T)  # the left foot slides 6 cm forwards (2 mm per frame)
    positions[:, [ankle, toe]] += slide[:, None]
    editable = np.zeros(T, bool)
    editable[10:25] = True
    out = lock_feet(positions, editable)
    np.testing.assert_array_equal(out[~editable], positions[~editable])  # fixed frames untouched
    held = out[10:20, ankle, :2]
    np.testing.assert_allclose(held, np.repeat(positions[9:10, ankle, :2], 10, axis=0), atol=1e-6)  # where it was planted
    sk = canonical()
    moved = out[10:24]  # the held frames and the ease-out (the test's slid input itself has a stretched shin)
    bones = np.linalg.norm(moved[:, 1:] - moved[:, sk.parents[1:]], axis=-1)
    np.testing.assert_allclose(bones, np.broadcast_to(sk.bone_lengths[1:], bones.shape), atol=1e-6)  # float32 source
    # the right foot, not sliding, stays where it is
    np.testing.assert_allclose(out[:, list(LEGS["right"])], positions[:, list(LEGS["right"])], atol=1e-9)


def test_restyled_windows_have_their_planted_feet_held_as_transitions_do(bank):
    """The style network's output slides its feet as the interpolator's does; captured windows stay as captured."""
    from hsn_sim.generator.footlock import LEGS, PLANTED_SPEED
    from hsn_sim.generator.hierarchical import HierarchicalGenerator
    from hsn_sim.generator.style import default_style_model
    from hsn_sim.metrics import CONTACT_HEIGHT
    from hsn_sim.motion import sole_points

    interp, style = InterpModel(Interpolator(InterpConfig(frames=10))), default_style_model()
    start, goals = bank.motion(3).slice(0, 2), [[4.0, 0.0], [4.0, 4.0]]
    legs = [j for leg in LEGS.values() for j in leg[1:]]  # the hips stay where the pelvis puts them
    upper = [j for j in range(len(canonical().names)) if j not in legs]
    for chosen in (None, "random"):
        held = HierarchicalGenerator(bank, interp, style).generate(start=start, goals=goals, style=chosen, seed=4)
        free = HierarchicalGenerator(bank, interp, style, foot_locking=False).generate(
            start=start, goals=goals, style=chosen, seed=4
        )
        np.testing.assert_array_equal(held.positions[:, upper], free.positions[:, upper])
        first = 1 + 8  # the start frame and the first transition's inner frames
        window = slice(first, first + held.provenance["window_frames"][0])
        if chosen is None:  # captured motion: untouched
            np.testing.assert_array_equal(held.positions[window], free.positions[window])
        else:  # the ankles planted by footlock's rule (low and slower than PLANTED_SPEED) slow down
            low = sole_points(free.positions)[window, :, 2].reshape(-1, 2, 2).min(axis=2) < CONTACT_HEIGHT
            ankles = [LEGS[side][2] for side in ("left", "right")]
            speeds = [
                np.linalg.norm(np.diff(m.positions[:, ankles, :2], axis=0), axis=2)[window.start - 1 : window.stop - 1] * m.fps
                for m in (held, free)
            ]
            planted = low & (speeds[1] < PLANTED_SPEED)
            assert planted.sum() > 10
            assert speeds[0][planted].mean() < 0.5 * speeds[1][planted].mean()


def test_keep_route_puts_a_drifted_transfer_back_on_its_contents_route_and_keeps_its_sway(bank):
    from hsn_sim.generator.hierarchical import ROUTE_SMOOTHING, keep_route

    content = bank.motion(11)
    root = content.positions[:, :1] * [1.0, 1.0, 0.0]
    drifted = Motion((content.positions - root) @ rotation_z(0.3).T + root + [0.4, -0.2, 0.0], content.fps)
    # every frame turned by 0.3 rad about its root and moved by 0.45 m: a constant error, all of it taken out
    np.testing.assert_allclose(keep_route(drifted, content).positions, content.positions, atol=1e-6)
    inner = slice(int(ROUTE_SMOOTHING * content.fps), len(content) - int(ROUTE_SMOOTHING * content.fps))
    sway = np.zeros_like(content.positions)
    sway[..., 1] = 0.05 * np.sin(2 * np.pi * np.arange(len(content)) / 10)[:, None]  # 3 periods per second
    swaying = Motion(content.positions + sway, content.fps)
    np.testing.assert_allclose(keep_route(swaying, content).positions[inner], swaying.positions[inner], atol=1e-6)


def test_goal_mode_windows_begin_where_the_motion_ends(bank):
    """Motion matching: after motion, a window is chosen to begin the way the motion ends, its frame 0 is put
    where the motion ends, and it plays from frame N - 1, so the N-frame transition stands in for its first
    N - 1 intervals instead of inserting time between two matching poses."""
    from hsn_sim.generator.hierarchical import HierarchicalGenerator

    gen = HierarchicalGenerator(bank, InterpModel(Interpolator(InterpConfig(frames=10))))
    before = bank.motion(5).slice(0, 2).positions
    placements = gen.plan(before, np.array([[8.0, 0.0], [8.0, 8.0]]), np.random.default_rng(2), goal_mode=True)
    previous = before
    for p in placements:
        assert p.first == 9
        window = bent(bank.motion(p.index).slice(0, p.frames), p.bend).transformed(p.yaw, p.translation).positions
        np.testing.assert_allclose(window[0, 0, :2], previous[-1, 0, :2], atol=1e-9)
        np.testing.assert_array_equal(bank.placed(p).positions, window[9:])
        previous = bank.placed(p).positions
    assert bank.place(p.index, np.zeros(2), 0.0, 0.1, first=39).frames == 41  # a cut keeps two frames past ``first``
    with pytest.raises(ValueError, match="first frame 119 leaves fewer than 2 of its 120 frames"):
        bank.place(p.index, np.zeros(2), 0.0, 50.0, first=119)


def test_goal_mode_from_rest_covers_the_gap_at_the_mean_of_its_end_speeds(bank):
    """From a single pose (at rest) there is nothing to match: the window plays from its frame 0, and the
    transition's root should leave at rest and arrive at the speed the window begins with, so the gap is
    their mean times the span of N - 1 intervals."""
    from hsn_sim.generator.hierarchical import HierarchicalGenerator

    gen = HierarchicalGenerator(bank, InterpModel(Interpolator(InterpConfig(frames=10))))
    before = bank.motion(5).slice(0, 1).positions
    p = gen.plan(before, np.array([[8.0, 0.0]]), np.random.default_rng(2), goal_mode=True)[0]
    assert p.first == 0
    placed = bank.placed(p).positions
    v_after = np.linalg.norm(placed[1, 0, :2] - placed[0, 0, :2]) * 30
    gap = np.linalg.norm(placed[0, 0, :2] - before[-1, 0, :2])
    assert gap == pytest.approx(0.5 * (0.0 + v_after) * 9 / 30, rel=1e-6)
