"""The short-range style model: bilinear fusion, losses, overfitting, files, bad input."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hsn_sim.generator.features import N_FEATURES, Normalizer, features_to_positions, motion_features, window_features
from hsn_sim.generator.style import MODEL_VERSION, BilinearFusion, StyleModel, StyleNetConfig, StyleTransferNet
from hsn_sim.generator.train_style import StyleTrainConfig, style_pairs, train_style, training_windows

TINY = StyleNetConfig(content_channels=8, style_channels=8, fused_channels=16, hidden=16, decoder_hidden=32)


@pytest.fixture(scope="module")
def windows(dataset):
    """(16, 120, 65) features of 16 real training windows from 16 different clips, and their clip ids."""
    picked, clips = [], []
    for w in dataset.windows("train", length=120, stride=120):
        if w.length == 120 and w.clip not in clips and dataset.clips[w.clip].group.startswith("bandai"):
            picked.append(window_features(dataset.window_motion(w)))
            clips.append(w.clip)
        if len(picked) == 16:
            break
    return np.stack(picked).astype(np.float32), np.array(clips)


def tiny_model(feats: np.ndarray, seed: int = 0) -> StyleModel:
    torch.manual_seed(seed)
    return StyleModel(StyleTransferNet(TINY), Normalizer.fit(feats))


def test_bilinear_fusion_is_linear_in_each_argument():
    torch.manual_seed(0)
    layer = BilinearFusion(5, 3, 4).double()
    a, b = torch.randn(2, 7, 5, dtype=torch.float64), torch.randn(2, 7, 5, dtype=torch.float64)
    s, t = torch.randn(2, 7, 3, dtype=torch.float64), torch.randn(2, 7, 3, dtype=torch.float64)
    torch.testing.assert_close(layer(2.0 * a - 3.0 * b, s), 2.0 * layer(a, s) - 3.0 * layer(b, s))
    torch.testing.assert_close(layer(a, 0.5 * s + 4.0 * t), 0.5 * layer(a, s) + 4.0 * layer(a, t))
    # and it is h_c W h_s^T with W of shape (C_ctn, C_out, C_sty)
    expected = torch.einsum("bti,ioj,btj->bto", a, layer.weight, s)
    torch.testing.assert_close(layer(a, s), expected)


def test_features_round_trip(windows):
    feats = windows[0][0].astype(np.float64)
    positions = features_to_positions(feats)
    np.testing.assert_allclose(motion_features(positions), feats, atol=1e-5)


def test_bone_length_error_is_zero_on_real_motion_and_the_mean_squared_stretch_otherwise(windows):
    from hsn_sim.skeleton import canonical

    feats, _ = windows
    model = tiny_model(feats)
    real = torch.as_tensor(feats[:2])
    assert model.bone_length_error(model.normalize(real)).item() == pytest.approx(0.0, abs=1e-6)  # canonical bones
    positions = features_to_positions(feats[:2].astype(np.float64))
    root = positions[..., :1, :]
    stretched = np.stack([motion_features(p) for p in root + 1.1 * (positions - root)])  # every bone 10 % longer
    lengths = canonical().bone_lengths[1:]
    expected = np.mean((0.1 * lengths / 0.1) ** 2)  # (0.1 L_j / POSITION_UNIT)^2 averaged over the bones
    x = model.normalize(torch.as_tensor(stretched, dtype=torch.float32))
    assert model.bone_length_error(x).item() == pytest.approx(expected, rel=1e-3)


def test_every_loss_term_is_a_finite_scalar(windows):
    feats, clips = windows
    model = tiny_model(feats)
    x = model.normalize(torch.as_tensor(feats[:8]))
    pair = style_pairs(clips[:8], torch.Generator().manual_seed(0))
    assert np.all(clips[:8][pair.numpy()] != clips[:8])  # style sources come from other clips
    terms = model.losses(x, pair, foot_weight=0.3)
    assert set(terms) == {"rec", "cst", "rte", "trn", "foot", "ms", "sr", "bone", "total"}
    for name, value in terms.items():
        assert value.shape == (), name
        assert torch.isfinite(value), name
    assert terms["foot"] > 0
    total = terms["rec"] + 0.01 * terms["cst"] + 0.5 * terms["rte"] + terms["trn"] + 0.3 * terms["foot"]
    torch.testing.assert_close(terms["total"], total)
    assert model.losses(x, pair, transfer_loss=False)["trn"] == 0
    assert model.losses(x, pair)["foot"] == 0  # the paper's objective by default
    assert terms["ms"] == 0  # no mode-seeking term by default
    assert terms["sr"] == 0  # nor a style regression


def test_mode_seeking_is_code_distance_over_output_distance():
    """L_ms = 1 / (mean|out_a - out_b| / mean|code_a - code_b| + eps), by hand: outputs 0.5 apart everywhere,
    codes 0.25 apart, L_ms = 1 / (2 + 1e-5); the gradient reaches the outputs, not the codes."""
    from hsn_sim.generator.style import mode_seeking

    out_a = torch.zeros(2, 3, 4, requires_grad=True)
    out_b = torch.full((2, 3, 4), 0.5)
    code_a = torch.zeros(2, 5, requires_grad=True)
    code_b = torch.tensor([[0.25] * 5, [-0.25] * 5])
    value = mode_seeking(out_a, out_b, code_a, code_b)
    torch.testing.assert_close(value, torch.tensor(1 / (2 + 1e-5)))
    value.backward()
    # dL/d out_a = -1/r^2 * d r / d out_a, r = d_out / d_code, d d_out / d out_a = -sign(b - a) / 24 = -1/24
    r = 2.0
    torch.testing.assert_close(out_a.grad, torch.full((2, 3, 4), (1 / (r + 1e-5) ** 2) * (1 / 0.25) / 24))
    assert code_a.grad is None or torch.all(code_a.grad == 0)
    # outputs twice as far apart halve the term; identical codes give no pull and no division by zero
    torch.testing.assert_close(
        mode_seeking(torch.zeros(2, 3, 4), torch.ones(2, 3, 4), code_a, code_b), torch.tensor(1 / (4 + 1e-5))
    )
    assert torch.isfinite(mode_seeking(out_a, out_b, code_b, code_b)) and mode_seeking(out_a, out_b, code_b, code_b) < 1e-6
    with pytest.raises(ValueError, match="one per output item"):
        mode_seeking(out_a, out_b[:1], code_a, code_b)
    # clipped at a bound below r = 2: the value of the bound, and no pull on the outputs any more
    out_c = torch.zeros(2, 3, 4, requires_grad=True)
    clipped = mode_seeking(out_c, out_b, code_a, code_b, bound=1.5)
    torch.testing.assert_close(clipped, torch.tensor(1 / (1.5 + 1e-5)))
    clipped.backward()
    assert torch.all(out_c.grad == 0)
    torch.testing.assert_close(mode_seeking(out_a, out_b, code_a, code_b, bound=3.0), value.detach())  # r = 2 < 3: as unbounded
    with pytest.raises(ValueError, match="bound 0"):
        mode_seeking(out_a, out_b, code_a, code_b, bound=0)


def test_mode_seeking_term_compares_two_transfers_of_the_same_contents(windows):
    from hsn_sim.generator.style import mode_seeking

    feats, clips = windows
    model = tiny_model(feats)
    x = model.normalize(torch.as_tensor(feats[:8]))
    pair = style_pairs(clips[:8], torch.Generator().manual_seed(0))
    terms = model.losses(x, pair, generator=torch.Generator().manual_seed(1), mode_seeking_weight=0.7)
    with torch.no_grad():
        h_c, h_s = model.encode(x)
        second = pair.roll(1)
        expected = mode_seeking(
            model.net.decode(h_c, h_s[pair]), model.net.decode(h_c, h_s[second]), h_s[pair].mean(1), h_s[second].mean(1)
        )
    torch.testing.assert_close(terms["ms"].detach(), expected)
    plain = model.losses(x, pair, generator=torch.Generator().manual_seed(1))
    torch.testing.assert_close(terms["total"], plain["total"] + 0.7 * terms["ms"])


def test_root_relative_positions_follow_the_bones_with_canonical_lengths(windows):
    from hsn_sim.skeleton import canonical

    feats, _ = windows
    model = tiny_model(feats)
    sk = canonical()
    up = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12}  # spine, neck, head and arms point up, the legs down
    raw = np.zeros((2, 21, 3))
    for j in range(1, 21):  # every raw bone twice its canonical length, the whole body 0.9 m up and 0.3 m aside
        raw[:, j] = raw[:, sk.parents[j]] + [0.0, 0.0, (2.0 if j in up else -2.0) * sk.bone_lengths[j]]
    raw += [0.3, -0.2, 0.9]
    local = raw - [0.3, -0.2, 0.0]  # the features' local positions: the root's ground position taken off
    f = np.concatenate([local.reshape(2, 63), np.zeros((2, 2))], 1)
    out = model.root_relative_positions(model.normalize(torch.as_tensor(f[None], dtype=torch.float32)))
    assert out.shape == (1, 2, 21, 3)
    # by hand: spine 0.11 above the root, chest 0.11 + 0.15, neck + 0.21, head + 0.12; a knee 0.103 + 0.416 below
    for j, z in ((0, 0.0), (1, 0.11), (2, 0.26), (3, 0.47), (4, 0.59), (14, -0.519), (15, -0.938), (20, -1.09)):
        np.testing.assert_allclose(out[0, :, j].numpy(), [[0.0, 0.0, z]] * 2, atol=2e-3)
    torch.testing.assert_close(
        model.mode_seeking_view(model.normalize(torch.as_tensor(f[None], dtype=torch.float32)), "positions"), out / 0.1
    )
    with pytest.raises(ValueError, match="mode_seeking_space 'joints'"):
        model.mode_seeking_view(out, "joints")


def test_posture_view_is_the_mean_and_spread_over_frames_of_the_positions(windows):
    from hsn_sim.skeleton import canonical

    feats, _ = windows
    model = tiny_model(feats)
    sk = canonical()
    raw = np.zeros((2, 21, 3))
    for j in range(1, 21):  # every bone up, three times its length
        raw[:, j] = raw[:, sk.parents[j]] + [0.0, 0.0, 3.0 * sk.bone_lengths[j]]
    raw[1, 1:] = raw[1, 1:] - raw[1, 1] + [0.5, 0.0, 0.0]  # frame 1: the spine bone along +x (0.5 m raw, 0.11 m fitted)
    f = np.concatenate([raw.reshape(2, 63), np.zeros((2, 2))], 1)
    view = model.mode_seeking_view(model.normalize(torch.as_tensor(f[None], dtype=torch.float32)), "posture")
    assert view.shape == (1, 21, 3, 2)
    # by hand, the spine joint in tenths of a metre: (0, 0, 1.1) and (1.1, 0, 0); mean (0.55, 0, 0.55),
    # standard deviation over the two frames (n - 1 = 1) |1.1 - 0| / sqrt(2) = 0.778 in x and z
    np.testing.assert_allclose(view[0, 1, :, 0].numpy(), [0.55, 0.0, 0.55], atol=2e-3)
    np.testing.assert_allclose(view[0, 1, :, 1].numpy(), [0.778, 0.0, 0.778], atol=2e-3)
    np.testing.assert_allclose(view[0, 0].numpy(), np.zeros((3, 2)), atol=1e-6)  # the root: always at the origin


def test_judged_style_reads_the_encoder_without_training_it(windows):
    feats, _ = windows
    model = tiny_model(feats)
    x = model.normalize(torch.as_tensor(feats[:3])).requires_grad_(True)
    code = model.judged_style(x)
    torch.testing.assert_close(code, model.net.style(x).mean(1))
    code.sum().backward()
    assert x.grad is not None and x.grad.abs().sum() > 0  # the output is moved
    assert all(p.grad is None for p in model.net.style_encoder.parameters())  # the encoder is not


def test_style_regression_and_mode_seeking_spaces_in_the_losses(windows):
    from hsn_sim.generator.style import mode_seeking

    feats, clips = windows
    model = tiny_model(feats)
    x = model.normalize(torch.as_tensor(feats[:8]))
    pair = style_pairs(clips[:8], torch.Generator().manual_seed(0))
    plain = model.losses(x, pair, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        h_c, h_s = model.encode(x)
        out, out_2 = model.net.decode(h_c, h_s[pair]), model.net.decode(h_c, h_s[pair.roll(1)])
    for space in ("positions", "style"):
        terms = model.losses(
            x, pair, generator=torch.Generator().manual_seed(1), mode_seeking_weight=0.3, mode_seeking_space=space
        )
        expected = mode_seeking(
            model.mode_seeking_view(out, space),
            model.mode_seeking_view(out_2, space),
            h_s[pair].mean(1),
            h_s[pair.roll(1)].mean(1),
        )
        torch.testing.assert_close(terms["ms"].detach(), expected)
        torch.testing.assert_close(terms["total"], plain["total"] + 0.3 * terms["ms"])
    terms = model.losses(x, pair, generator=torch.Generator().manual_seed(1), style_regression_weight=2.0)
    expected = (model.net.style(out).mean(1) - h_s[pair].mean(1)).abs().mean()
    torch.testing.assert_close(terms["sr"].detach(), expected)
    torch.testing.assert_close(terms["total"], plain["total"] + 2.0 * terms["sr"])


def test_tiny_model_overfits_eight_windows(windows):
    feats, clips = windows
    torch.set_num_threads(1)
    model = tiny_model(feats[:8])
    model.net.train()
    x = model.normalize(torch.as_tensor(feats[:8]))
    pair = style_pairs(clips[:8], torch.Generator().manual_seed(0))
    optimizer = torch.optim.Adam(model.net.parameters(), lr=3e-3)
    first = None
    for _ in range(300):
        terms = model.losses(x, pair)
        optimizer.zero_grad()
        terms["total"].backward()
        optimizer.step()
        first = first if first is not None else terms["rec"].item()
    assert terms["rec"].item() < first / 10


def test_save_load_gives_identical_outputs(windows, dataset, tmp_path):
    feats, _ = windows
    model = tiny_model(feats)
    model.save(tmp_path / "m.pt")
    loaded = StyleModel.load(tmp_path / "m.pt")
    walk = dataset.motion(0).slice(0, 60)
    np.testing.assert_array_equal(model.reconstruct(walk).positions, loaded.reconstruct(walk).positions)


def test_a_model_of_another_version_is_refused(windows, tmp_path):
    model = tiny_model(windows[0])
    model.save(tmp_path / "m.pt")
    blob = torch.load(tmp_path / "m.pt", weights_only=False)
    blob["model_version"] = MODEL_VERSION + 1
    torch.save(blob, tmp_path / "new.pt")
    with pytest.raises(ValueError, match=rf"version {MODEL_VERSION + 1}.*needs version 3 or 4 or 5 or {MODEL_VERSION}"):
        StyleModel.load(tmp_path / "new.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a model")
    with pytest.raises(ValueError, match="junk.pt: not a hsn_sim style model"):
        StyleModel.load(tmp_path / "junk.pt")


def test_nan_input_is_refused_naming_frame_and_joint(windows, dataset):
    from hsn_sim.motion import Motion, MotionError

    model = tiny_model(windows[0])
    positions = dataset.motion(0).positions[:40].copy()
    positions[7, 3, 1] = np.nan
    with pytest.raises(MotionError, match="frame 7, joint 'neck'"):
        model.reconstruct(Motion(positions, 30.0))
    x = model.normalize(torch.as_tensor(windows[0][:2]))
    x[1, 9, 4] = float("nan")
    with pytest.raises(ValueError, match="item 1, frame 9"):
        model.encode(x)


def test_outputs_keep_length_place_and_bone_lengths(windows, dataset):
    from hsn_sim.skeleton import canonical

    model = tiny_model(windows[0])
    content, style = dataset.motion(0).slice(0, 90), dataset.motion(5)
    out = model.transfer(content, style, seed=3)
    assert len(out) == 90 and out.fps == content.fps
    # the output starts where the content starts (the canonical frame is undone)
    assert np.linalg.norm(out.positions[0, 0, :2] - content.positions[0, 0, :2]) < 0.5
    sk = canonical()
    bones = np.linalg.norm(out.positions[:, 1:] - out.positions[:, sk.parents[1:]], axis=-1)
    np.testing.assert_allclose(bones, np.broadcast_to(sk.bone_lengths[1:], bones.shape), atol=1e-6)
    assert out.provenance["generated"] == "style_transfer"


def test_training_is_deterministic_and_resumes_exactly(dataset, imported, tmp_path):
    cache = imported[0]
    feats, clips = training_windows(dataset, "train", 0.02, seed=0, stride=60)
    assert len(feats) > 8 and feats.shape[1:] == (120, N_FEATURES)
    config = StyleTrainConfig(cache=str(cache), epochs=2, fraction=0.02, stride=60, log_folder=str(tmp_path / "a"))
    run_a = train_style(config, progress=False, net_config=TINY)
    config_b = StyleTrainConfig(**{**config.__dict__, "epochs": 1, "log_folder": str(tmp_path / "b")})
    run_b = train_style(config_b, progress=False, net_config=TINY)
    run_b = train_style(StyleTrainConfig(**{**config_b.__dict__, "epochs": 2}), resume=str(run_b), progress=False)
    a, b = StyleModel.load(run_a / "model.pt"), StyleModel.load(run_b / "model.pt")
    for (name, pa), pb in zip(a.net.state_dict().items(), b.net.state_dict().values(), strict=True):
        torch.testing.assert_close(pa, pb, rtol=0, atol=0, msg=name)


def test_ground_content_route_keeps_only_the_root_ground_path(windows):
    """With content_route="ground" the content code carries the root's ground position and velocity
    (route channels 0, 1, 3, 4) and nothing of its height or the feet, where posture and gait live."""
    feats, _ = windows
    normalizer = Normalizer.fit(feats)
    model = StyleModel(StyleTransferNet(StyleNetConfig(content_route="ground")), normalizer)
    x = model.normalize(torch.as_tensor(feats[:2]))
    h_c, _ = model.encode(x)
    assert h_c.shape[-1] == StyleNetConfig().content_channels + 4
    torch.testing.assert_close(h_c[..., -4:], model.route_of(x)[..., [0, 1, 3, 4]])
    full, _ = StyleModel(StyleTransferNet(StyleNetConfig(content_route="full")), normalizer).encode(x)
    assert full.shape[-1] == StyleNetConfig().content_channels + 30
    with pytest.raises(ValueError, match="content_route 'feet'"):
        StyleTransferNet(StyleNetConfig(content_route="feet"))


def test_a_version_3_file_loads_as_per_frame_style_and_unpooled_content(windows, tmp_path):
    """Version 3 had neither pooling: its files load with style_pool="frame", content_pool=1."""
    model = StyleModel(
        StyleTransferNet(StyleNetConfig(**{**TINY.__dict__, "style_pool": "frame", "content_pool": 1, "output_smoothing": 0.0})),
        Normalizer.fit(windows[0]),
    )
    model.save(tmp_path / "m.pt")
    blob = torch.load(tmp_path / "m.pt", weights_only=False)
    blob["model_version"] = 3
    for key in ("style_pool", "content_pool", "output_smoothing"):
        del blob["config"][key]
    torch.save(blob, tmp_path / "v3.pt")
    old = StyleModel.load(tmp_path / "v3.pt")
    assert (old.net.config.style_pool, old.net.config.content_pool, old.net.config.output_smoothing) == ("frame", 1, 0.0)
    x = model.normalize(torch.as_tensor(windows[0][:2]))
    torch.testing.assert_close(old.net.decode(*old.encode(x)), model.net.decode(*model.encode(x)))
    blob["model_version"] = 2
    torch.save(blob, tmp_path / "v2.pt")
    with pytest.raises(ValueError, match="version 2, this hsn_sim needs version 3 or 4 or 5 or 6; retrain it"):
        StyleModel.load(tmp_path / "v2.pt")


def test_mean_style_is_the_same_at_every_frame_and_any_style_length(windows):
    """With style_pool="mean" the decoder reads the style clip's mean style: per-frame features with the
    same mean decode alike, and a style code of another length can be given."""
    feats, _ = windows
    model = tiny_model(feats)
    assert model.net.config.style_pool == "mean"
    x = model.normalize(torch.as_tensor(feats[:2]))
    h_c, h_s = model.encode(x)
    flat = h_s.mean(1, keepdim=True).expand_as(h_s)
    torch.testing.assert_close(model.net.decode(h_c, h_s), model.net.decode(h_c, flat))
    torch.testing.assert_close(model.net.decode(h_c, h_s), model.net.decode(h_c, flat[:, :7]))
    with pytest.raises(ValueError, match="style_pool 'max'"):
        StyleTransferNet(StyleNetConfig(style_pool="max"))


def test_pooled_content_code_is_constant_over_one_block(windows):
    """A block as long as the clip leaves one mean per channel: the content code (the route apart) is
    constant in time; per frame (content_pool=1) it is not."""
    feats, _ = windows
    normalizer = Normalizer.fit(feats)
    x = StyleModel(StyleTransferNet(TINY), normalizer).normalize(torch.as_tensor(feats[:2, :40]))
    for pool, constant in ((40, True), (1, False)):
        torch.manual_seed(0)
        model = StyleModel(StyleTransferNet(StyleNetConfig(**{**TINY.__dict__, "content_pool": pool})), normalizer)
        h = model.encode(x)[0][..., : TINY.content_channels]
        assert torch.allclose(h, h[:, :1].expand_as(h), atol=1e-6) == constant
    with pytest.raises(ValueError, match="content_pool 0"):
        StyleTransferNet(StyleNetConfig(content_pool=0))


def test_foot_sliding_is_the_squared_speed_of_planted_feet(windows, dataset):
    """A window moved along x at 0.5 m/s more than it moves: its planted feet slide 0.5 m/s faster.
    Contacts follow Motion.contacts."""
    feats, _ = windows
    model = tiny_model(feats)
    motion = next(
        dataset.window_motion(w) for w in dataset.windows("train", length=60, stride=60) if w.length == 60
    ).canonicalized(0)
    still = motion_features(np.repeat(motion.positions[:1], 60, axis=0))  # standing, feet planted
    x = model.normalize(torch.as_tensor(still[None], dtype=torch.float32))
    contacts = model.contacts(x)
    still_motion = type(motion)(np.repeat(motion.positions[:1], 60, axis=0), motion.fps)
    np.testing.assert_array_equal(contacts[0].numpy().astype(bool), still_motion.contacts)
    moved = still.copy()
    moved[1:, 63] += 0.5  # root ground velocity: every joint moves 0.5 m/s along x after frame 0
    out = model.normalize(torch.as_tensor(moved[None], dtype=torch.float32))
    planted = torch.ones_like(contacts)
    planted[:, 0] = 0  # the first frame's velocity is zero by construction
    torch.testing.assert_close(model.foot_sliding(out, planted), torch.tensor(0.25), atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(model.foot_sliding(x, planted), torch.tensor(0.0), atol=1e-6, rtol=0)


def test_output_low_pass_is_a_gaussian_filter_of_the_decoder_output():
    """output_smoothing = sigma: the decoder's output filtered in time as scipy's gaussian_filter1d does
    (ends repeated); the weights are the same network's, so a sigma-0 copy gives the unfiltered output."""
    from scipy.ndimage import gaussian_filter1d

    torch.manual_seed(0)
    smooth = StyleTransferNet(StyleNetConfig(**{**TINY.__dict__, "output_smoothing": 1.5}))
    raw = StyleTransferNet(StyleNetConfig(**{**TINY.__dict__, "output_smoothing": 0.0}))
    raw.load_state_dict(smooth.state_dict())
    h_c, h_s = torch.randn(2, 30, TINY.content_channels + 4), torch.randn(2, 30, TINY.style_channels)
    with torch.no_grad():
        expected = gaussian_filter1d(raw.decode(h_c, h_s).numpy(), 1.5, axis=1, mode="nearest", truncate=3.0)
        np.testing.assert_allclose(smooth.decode(h_c, h_s).numpy(), expected, atol=1e-5)
    with pytest.raises(ValueError, match="output_smoothing -1"):
        StyleTransferNet(StyleNetConfig(output_smoothing=-1))


def test_the_content_code_keeps_its_means_without_instance_normalisation(windows):
    """content_norm="instance": every content channel has mean 0 over the clip (before Tanh and pooling,
    so nearly 0 after); "none" keeps the means, with the same weights (neither has parameters)."""
    feats, _ = windows
    normalizer = Normalizer.fit(feats)
    torch.manual_seed(0)
    normed = StyleModel(StyleTransferNet(StyleNetConfig(**{**TINY.__dict__, "content_pool": 1})), normalizer)
    raw = StyleModel(StyleTransferNet(StyleNetConfig(**{**TINY.__dict__, "content_pool": 1, "content_norm": "none"})), normalizer)
    raw.net.load_state_dict(normed.net.state_dict())
    x = normed.normalize(torch.as_tensor(feats[:4]))
    with torch.no_grad():
        a = normed.encode(x)[0][..., : TINY.content_channels]
        b = raw.encode(x)[0][..., : TINY.content_channels]
        encoder = raw.net.content_encoder
        expected = torch.tanh(encoder[2](encoder[1](encoder[0](x.transpose(1, 2))))).transpose(1, 2)
    assert a.mean(1).abs().max() < 0.1 and b.mean(1).abs().max() > 0.1
    torch.testing.assert_close(b, expected)
    with pytest.raises(ValueError, match="content_norm 'batch'"):
        StyleTransferNet(StyleNetConfig(content_norm="batch"))


def test_a_version_4_file_loads_without_style_modulation(windows, tmp_path):
    """Version 4 had no style modulation: its files load with style_modulation=False, same outputs."""
    model = tiny_model(windows[0])
    model.save(tmp_path / "m.pt")
    blob = torch.load(tmp_path / "m.pt", weights_only=False)
    blob["model_version"] = 4
    del blob["config"]["style_modulation"], blob["config"]["content_norm"]
    torch.save(blob, tmp_path / "v4.pt")
    old = StyleModel.load(tmp_path / "v4.pt")
    assert old.net.config.style_modulation is False and not hasattr(old.net, "modulation")
    assert old.net.config.content_norm == "instance"
    x = model.normalize(torch.as_tensor(windows[0][:2]))
    torch.testing.assert_close(old.net.decode(*old.encode(x)), model.net.decode(*model.encode(x)))


def test_style_modulation_starts_as_the_identity_and_reads_only_the_mean_style(windows):
    """A new modulation is zero: the network decodes as the same weights without it. Trained (random
    here), it changes the output, and per-frame style features with the same mean still decode alike."""
    from hsn_sim.generator.style import StyleModulation

    feats, _ = windows
    normalizer = Normalizer.fit(feats)
    torch.manual_seed(0)
    plain = StyleModel(StyleTransferNet(TINY), normalizer)
    modulated = StyleModel(StyleTransferNet(StyleNetConfig(**{**TINY.__dict__, "style_modulation": True})), normalizer)
    missing, unexpected = modulated.net.load_state_dict(plain.net.state_dict(), strict=False)
    assert not unexpected and missing and all(k.startswith("modulation.") for k in missing)
    x = plain.normalize(torch.as_tensor(feats[:3]))
    h_c, h_s = plain.encode(x)
    with torch.no_grad():
        torch.testing.assert_close(modulated.net.decode(h_c, h_s), plain.net.decode(h_c, h_s))
        for layer in modulated.net.modulation:
            torch.nn.init.normal_(layer.linear.weight, std=0.3)
        out = modulated.net.decode(h_c, h_s)
        assert not torch.allclose(out, plain.net.decode(h_c, h_s), atol=1e-3)
        flat = h_s.mean(1, keepdim=True).expand_as(h_s)
        torch.testing.assert_close(out, modulated.net.decode(h_c, flat[:, :9]))
    assert out.shape == x.shape
    layer = StyleModulation(4, 6)
    with torch.no_grad():
        layer.linear.bias.copy_(torch.tensor([1.0] * 6 + [0.5] * 6))  # gamma 1, beta 0.5: x * 2 + 0.5
        h = torch.randn(2, 6, 5)
        torch.testing.assert_close(layer(h, torch.zeros(2, 4)), 2 * h + 0.5)


def test_gradient_reversal_negates_and_scales_the_gradient():
    from hsn_sim.generator.style_critics import reverse_gradient

    x = torch.randn(3, 4, requires_grad=True)
    y = reverse_gradient(x, 0.7)
    torch.testing.assert_close(y, x)
    (y * torch.arange(4.0)).sum().backward()
    torch.testing.assert_close(x.grad, -0.7 * torch.arange(4.0).expand(3, 4))


def test_critics_read_codes_and_motions_and_skip_unlabelled_windows():
    from hsn_sim.generator.style_critics import UNLABELLED, CodeAdversary, StyleDiscriminator

    torch.manual_seed(0)
    frames = CodeAdversary(16, 5, temporal=True)
    clip = CodeAdversary(32, 7, temporal=False)
    assert frames(torch.randn(4, 120, 16), 1.0).shape == (4, 5)
    assert clip(torch.randn(4, 32), 1.0).shape == (4, 7)
    labels = torch.tensor([0, UNLABELLED, 3, UNLABELLED])
    ce, accuracy = frames.loss(torch.randn(4, 120, 16), labels, 1.0)
    assert torch.isfinite(ce) and 0 <= accuracy <= 1
    # the unlabelled items do not count: the loss is that of the labelled ones alone
    code = torch.randn(4, 120, 16)
    torch.testing.assert_close(frames.loss(code, labels, 1.0)[0], frames.loss(code[[0, 2]], labels[[0, 2]], 1.0)[0])
    assert frames.loss(code, torch.full((4,), UNLABELLED), 1.0)[0] == 0
    disc = StyleDiscriminator(5)
    x = torch.randn(4, 120, N_FEATURES)
    scores = disc(x, torch.tensor([0, 1, 2, 4]))
    assert scores.shape == (4,)
    # one output per label: an item's score is its label's output
    torch.testing.assert_close(disc(x, torch.tensor([2, 2, 2, 2]))[2], scores[2])
    assert torch.isfinite(disc.loss(x, labels, x, labels)) and torch.isfinite(disc.generator_loss(x, labels))
    assert disc.generator_loss(x, torch.full((4,), UNLABELLED)) == 0


def test_training_with_critics_from_an_initial_model_resumes_exactly(dataset, imported, tmp_path):
    """The adversaries, the discriminator and its optimiser are saved for resumption; a run started from
    a model file (init_model) begins at its weights, a style modulation it lacks at zero."""
    from hsn_sim.generator.train_style import init_weights, window_labels

    cache = imported[0]
    feats, clips = training_windows(dataset, "train", 0.02, seed=0, stride=60)
    classes, labels = window_labels(dataset, clips, "style")
    assert classes == sorted(classes) and labels.shape == (len(clips),) and labels.max() < len(classes)
    start = tiny_model(feats)
    start.save(tmp_path / "start.pt")
    modulated = StyleNetConfig(**{**TINY.__dict__, "style_modulation": True})
    net = StyleTransferNet(modulated)
    init_weights(net, start)
    x = start.normalize(torch.as_tensor(feats[:2]))
    with torch.no_grad():
        torch.testing.assert_close(net.decode(*StyleModel(net, start.normalizer).encode(x)), start.net.decode(*start.encode(x)))
    with pytest.raises(ValueError, match="does not fit"):
        init_weights(StyleTransferNet(StyleNetConfig(**{**TINY.__dict__, "content_channels": 4})), start)
    config = StyleTrainConfig(
        cache=str(cache),
        epochs=2,
        fraction=0.02,
        stride=60,
        content_adversary=0.5,
        style_adversary=0.5,
        discriminator_weight=0.1,
        discriminator_labels="style-content",
        init_model=str(tmp_path / "start.pt"),
        log_folder=str(tmp_path / "a"),
    )
    run_a = train_style(config, progress=False, net_config=modulated)
    config_b = StyleTrainConfig(**{**config.__dict__, "epochs": 1, "log_folder": str(tmp_path / "b")})
    run_b = train_style(config_b, progress=False, net_config=modulated)
    run_b = train_style(StyleTrainConfig(**{**config_b.__dict__, "epochs": 2}), resume=str(run_b), progress=False)
    a, b = StyleModel.load(run_a / "model.pt"), StyleModel.load(run_b / "model.pt")
    assert a.net.config.style_modulation and a.meta["discriminator_weight"] == 0.1
    for (name, pa), pb in zip(a.net.state_dict().items(), b.net.state_dict().values(), strict=True):
        torch.testing.assert_close(pa, pb, rtol=0, atol=0, msg=name)


def test_discriminator_labels_pair_the_sources_style_with_the_contents_content():
    from hsn_sim.generator.style_critics import UNLABELLED
    from hsn_sim.generator.train_style import DiscriminatorLabels

    style, content = torch.tensor([0, 1, 1, UNLABELLED]), torch.tensor([2, 0, 1, UNLABELLED])
    seen = {(0, 2), (1, 0), (1, 1), (0, 0), (0, 1)}
    joint = DiscriminatorLabels(style, content, 2, 3, "style-content", seen)
    assert joint.classes() == 6
    idx = torch.tensor([0, 1, 2, 3])
    assert joint.real(idx).tolist() == [2, 3, 4, UNLABELLED]
    pair = torch.tensor([1, 0, 0, 2])  # item 0 takes item 1's style (1) with its content (2): a pair no window has
    assert joint.fake(idx, pair).tolist() == [UNLABELLED, 0 * 3 + 0, 0 * 3 + 1, UNLABELLED]
    only_style = DiscriminatorLabels(style, content, 2, 3, "style", seen)
    assert only_style.classes() == 2 and only_style.fake(idx, pair).tolist() == [1, 0, 0, 1]
    both = DiscriminatorLabels(style, content, 2, 3, "style+content", seen)
    assert both.classes() == 5  # two style outputs, then three content outputs
    assert both.fake(idx, pair).tolist() == [[1, 4], [0, 2], [0, 3], [1, UNLABELLED]]


def test_discriminator_judges_each_label_column_and_skips_unlabelled_items():
    from hsn_sim.generator.style_critics import UNLABELLED, StyleDiscriminator

    torch.manual_seed(0)
    disc = StyleDiscriminator(5)
    x = torch.randn(4, 60, N_FEATURES)
    labels = torch.tensor([[0, 3], [1, UNLABELLED], [UNLABELLED, UNLABELLED], [2, 4]])
    with torch.no_grad():
        scores = disc.scores(x)
        first, second = scores[[0, 1, 3], [0, 1, 2]], scores[[0, 3], [3, 4]]
        real = (torch.mean((first - 1) ** 2) + torch.mean((second - 1) ** 2)) / 2
        torch.testing.assert_close(disc.generator_loss(x, labels), real)
        torch.testing.assert_close(disc.generator_loss(x, labels[:, 0]), torch.mean((first - 1) ** 2))
        fake = (torch.mean(first**2) + torch.mean(second**2)) / 2
        torch.testing.assert_close(disc.loss(x, labels, x, labels), real + fake)


def test_ground_matching_moves_the_whole_output_to_the_contents_foot_height(windows, dataset):
    """A content lowered by 3 cm: the matched motion is the original lifted by -3 cm, every joint alike,
    and a model with ground_output gives transfer outputs whose mean lowest sole point is the content's."""
    from hsn_sim.generator.style import match_ground
    from hsn_sim.motion import Motion, sole_points

    w = next(w for w in dataset.windows("held_out", length=120, stride=120) if w.length == 120)
    motion = dataset.window_motion(w)
    lowered = Motion(motion.positions - np.array([0.0, 0.0, 0.03]), motion.fps)
    matched = match_ground(motion, lowered)
    np.testing.assert_allclose(matched.positions, motion.positions - np.array([0.0, 0.0, 0.03]), atol=1e-9)
    assert matched.provenance["ground_lift_m"] == pytest.approx(-0.03)
    feats, _ = windows
    model = tiny_model(feats)
    grounded = StyleModel(StyleTransferNet(StyleNetConfig(**{**TINY.__dict__, "ground_output": True})), model.normalizer)
    grounded.net.load_state_dict(model.net.state_dict())
    style = dataset.window_motion(next(v for v in dataset.windows("train", length=120, stride=120) if v.length == 120))
    plain, out = model.transfer(lowered, style), grounded.transfer(lowered, style)
    lowest = lambda m: sole_points(m.positions)[..., 2].min(-1).mean()  # noqa: E731
    assert lowest(out) == pytest.approx(lowest(lowered), abs=1e-9)
    lift = out.positions - plain.positions
    np.testing.assert_allclose(lift[..., :2], 0, atol=1e-12)
    np.testing.assert_allclose(lift[..., 2], lift[0, 0, 2], atol=1e-9)


def test_a_version_5_file_loads_without_ground_matching(windows, tmp_path):
    model = tiny_model(windows[0])
    model.save(tmp_path / "m.pt")
    blob = torch.load(tmp_path / "m.pt", weights_only=False)
    blob["model_version"] = 5
    del blob["config"]["ground_output"]
    torch.save(blob, tmp_path / "v5.pt")
    assert not StyleModel.load(tmp_path / "v5.pt").net.config.ground_output


def test_variance_within_labels_by_hand():
    """Outputs 0, 2 (label a) and 10 (label b): total variance var(0, 2, 10) = 56/3, within-label
    (1 * 2 + 0 * 1) / 3 = 2/3; one output per label: no variance within."""
    from hsn_sim.generator.evaluate_style import variance_within_labels

    outputs = np.array([[0.0], [2.0], [10.0]])
    total, within = variance_within_labels(outputs, ["a", "a", "b"])
    assert total == pytest.approx(56 / 3) and within == pytest.approx(2 / 3)
    assert variance_within_labels(outputs, ["a", "b", "c"])[1] == 0
    with pytest.raises(ValueError, match="one label each"):
        variance_within_labels(outputs, ["a", "b"])


def test_a_moving_average_of_the_weights_is_saved_and_resumes_exactly(dataset, imported, tmp_path):
    """With ema_decay, model.pt holds the averaged weights (not the last step's), and a resumed run
    continues the average exactly."""
    cache = imported[0]
    config = StyleTrainConfig(cache=str(cache), epochs=2, fraction=0.02, stride=60, ema_decay=0.5, log_folder=str(tmp_path / "a"))
    run_a = train_style(config, progress=False, net_config=TINY)
    config_b = StyleTrainConfig(**{**config.__dict__, "epochs": 1, "log_folder": str(tmp_path / "b")})
    run_b = train_style(config_b, progress=False, net_config=TINY)
    run_b = train_style(StyleTrainConfig(**{**config_b.__dict__, "epochs": 2}), resume=str(run_b), progress=False)
    a, b = StyleModel.load(run_a / "model.pt"), StyleModel.load(run_b / "model.pt")
    assert a.meta["ema_decay"] == 0.5
    state = torch.load(run_a / "last.pt", weights_only=False)
    averaged = {k.removeprefix("module."): v for k, v in state["averaged"].items() if k.startswith("module.")}
    differs = False
    for (name, pa), pb in zip(a.net.state_dict().items(), b.net.state_dict().values(), strict=True):
        torch.testing.assert_close(pa, pb, rtol=0, atol=0, msg=name)
        torch.testing.assert_close(pa, averaged[name], rtol=0, atol=0, msg=name)
        differs |= not torch.equal(pa, state["net"][name])
    assert differs  # the last step's weights are not what was saved
