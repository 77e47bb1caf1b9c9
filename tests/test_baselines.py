"""The paper's baselines: their kinematics, a short training each on real windows, saving and loading."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hsn_sim.baselines.long_range import TransitionBaseline, TransitionBaselineConfig, bone_length_loss, train_transition_baseline
from hsn_sim.baselines.short_range import (
    BaselineTrainConfig,
    BoneChain,
    DeepSyn,
    QuaterNet,
    quat_between,
    quat_rotate,
    train_deepsyn,
    train_quaternet,
)
from hsn_sim.generator.evaluate_interp import per_frame_error
from hsn_sim.generator.evaluate_style import frechet_distance
from hsn_sim.skeleton import canonical


def test_quaternion_between_vectors_including_opposite_ones():
    a = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.6, 0.8, 0.0]])
    b = torch.tensor([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-0.6, -0.8, 0.0]])
    q = quat_between(a, b)
    assert torch.isfinite(q).all()
    torch.testing.assert_close(q.norm(dim=-1), torch.ones(3))
    torch.testing.assert_close(quat_rotate(q, a), b, atol=1e-6, rtol=0)
    # a quarter turn about z: (cos 45, 0, 0, sin 45)
    torch.testing.assert_close(q[0], torch.tensor([np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)], dtype=torch.float32))


def test_bone_chain_reproduces_real_positions(dataset):
    p = torch.tensor(dataset.window_motion(dataset.windows("held_out")[3]).positions, dtype=torch.float32)
    chain = BoneChain()
    rotations = chain.inverse(p)
    torch.testing.assert_close(rotations.norm(dim=-1), torch.ones(len(p), 20))
    torch.testing.assert_close(chain.forward(p[:, 0], rotations), p, atol=1e-5, rtol=0)
    assert bone_length_loss(p.flatten(1)[None]) < 1e-10  # retargeted clips have the canonical lengths


def test_frechet_distance_by_hand():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(4000, 3))
    assert frechet_distance(a, a) == pytest.approx(0.0, abs=1e-9)
    # same covariance, means 3 apart: the distance is the squared mean difference
    assert frechet_distance(a, a + [3.0, 0.0, 0.0]) == pytest.approx(9.0, abs=1e-9)
    # N(0, I) against N(0, 4 I) in 3-D: 3 (1 + 4 - 2 * 2) = 3
    assert frechet_distance(rng.normal(size=(200000, 3)), 2 * rng.normal(size=(200000, 3))) == pytest.approx(3.0, abs=0.05)


@pytest.mark.parametrize("kind", ["deepsyn", "quaternet"])
def test_short_range_baselines_train_transfer_and_reload(kind, dataset, imported, tmp_path):
    config = BaselineTrainConfig(str(imported), fraction=0.02, epochs=1)
    model = (train_deepsyn if kind == "deepsyn" else train_quaternet)(config, dataset)
    windows = dataset.windows("held_out")
    content, style = dataset.window_motion(windows[0]), dataset.window_motion(windows[40])  # odd length, style shorter
    out = model.transfer(content, style, seed=1)
    assert out.positions.shape == content.positions.shape and np.isfinite(out.positions).all()
    sk = canonical()
    lengths = np.linalg.norm(out.positions[:, 1:] - out.positions[:, sk.parents[1:]], axis=-1)
    assert np.abs(lengths - sk.bone_lengths[1:]).max() < 1e-3  # both keep the skeleton exactly
    np.testing.assert_allclose(out.positions[0, 0, :2], content.positions[0, 0, :2], atol=0.2)  # where the content is
    model.save(tmp_path / "m.pt")
    again = (DeepSyn if kind == "deepsyn" else QuaterNet).load(tmp_path / "m.pt")
    np.testing.assert_allclose(again.transfer(content, style, seed=1).positions, out.positions, atol=1e-5)
    with pytest.raises(ValueError, match="not a hsn_sim"):
        (QuaterNet if kind == "deepsyn" else DeepSyn).load(tmp_path / "m.pt")


@pytest.mark.parametrize("name", ["hpgan", "mtvae"])
def test_transition_baselines_learn_and_reload(name, dataset, imported, tmp_path):
    from hsn_sim.generator.train_interp import transition_clips

    clips = torch.as_tensor(transition_clips(dataset, "held_out", 40, stride=40, max_clips=64)[0])
    untrained = TransitionBaseline(name, *_untrained(name))
    model = train_transition_baseline(name, TransitionBaselineConfig(str(imported), epochs=3, max_clips=512), dataset)
    pred = model.predict(clips)
    assert pred.shape == (64, 38, 21, 3)
    assert per_frame_error(pred, clips).mean() < per_frame_error(untrained.predict(clips), clips).mean()
    model.save(tmp_path / "m.pt")
    torch.testing.assert_close(TransitionBaseline.load(tmp_path / "m.pt", name).predict(clips), pred)


def _untrained(name: str):
    from hsn_sim.baselines.long_range import HPGANGenerator, MTVAENet

    torch.manual_seed(0)
    config = TransitionBaselineConfig("")
    return (HPGANGenerator if name == "hpgan" else MTVAENet)(config.hidden), config
