"""Short-range generation: content/style disentanglement fused by a bilinear transform (Xu et al. 2020, Sec. 3.2).

Architecture (paper and its supplementary material; the rest is ours, as stated):

- content encoder phi_ec: Conv1d k=1 (65 -> 128), LeakyReLU, Conv1d k=3 (128 -> 16),
  instance normalisation over time, Tanh. The normalisation is ours: it removes each content
  channel's mean and spread over the clip, which is where a motion's style lives (posture offsets,
  amplitudes); without it the content code carries the whole motion and the decoder learns to
  ignore the style branch (a model trained without it transferred no style at all: the style
  classifier still recognised the content's style in 94 % of the outputs). Since version 4 the
  code is averaged over blocks of ``content_pool`` frames (default 4) and linearly interpolated
  back to every frame (ours: the action's course stays, each frame's posture detail goes);
  the moving route c (normalised) is appended: with ``content_route="full"`` all 30 channels
  (root and foot positions and velocities), so h_c has C_ctn = 46 channels, the paper's reading
  ("the moving route is treated as a part of the content feature"); with ``"ground"`` (the
  pretrained model's) only the root's ground position and velocity, C_ctn = 20. Ours: the root's
  height and the feet's placement carry much of a style (a hunched or a wide-legged walk), and
  given to the decoder with the content they passed the content's style through (the style
  classifier found the content's style in 48 % of transfers, the style source's in 9 %; with the
  ground route 9 % and 34 %). L_rte still compares the full route;
- style encoder phi_es: four Conv1d k=11 (65 -> 128 -> 128 -> 128 -> 32), LeakyReLU inside, Tanh at
  the end (receptive field 41 frames, about 1.4 s at 30 fps). The decoder reads, since version 4,
  the mean of these per-frame features over the clip (``style_pool="mean"``), the same at every
  frame: the paper asks the style to be constant in time and penalises it only weakly (0.01 L_cst);
  per frame (``"frame"``, the paper's and version 3's) the style source's features followed its
  own movement (Fig. 4b) and so brought some of its action into the output. L_cst, the Gram term
  and Fig. 4b still read the per-frame features;
  Since version 5 the instance normalisation may be left out (``content_norm="none"``, the shipped
  model's): it also removed what tells a raised hand from a lowered one and which hand waves (the
  content classifier kept 0 % of raised hands and 28-31 % of one-handed waves through version 4's
  transfers); the style is then kept out of the content code by a trained adversary
  (:mod:`hsn_sim.generator.style_critics`);
- fusion per time step: B(h_c, h_s) = h_c W h_s^T, W in R^(C_ctn x C_out x C_sty) with C_out = 64
  (:class:`BilinearFusion`, no bias); since version 5 the clip's mean style code may also scale and
  shift the decoder's input and hidden layer (``style_modulation``, :class:`StyleModulation`, ours:
  AdaIN-like, without the normalisation);
- decoder phi_d: Conv1d k=3 (64 -> 256), LeakyReLU, Conv1d k=3 (256 -> 65) back to the features,
  then (ours, version 4) a fixed Gaussian low-pass in time of ``output_smoothing`` frames (default
  1, 33 ms: it leaves the judges' readings of real windows unchanged) so that the decoder's
  frame-to-frame noise does not become jerk; training sees the filtered output.
- (ours, ``ground_output``, off by default and in the shipped model) ``transfer`` moves its output
  vertically as one piece so that its feet stand at the content's height (:func:`match_ground`).

Inputs are the per-frame features of :mod:`hsn_sim.generator.features` (root-relative joint
positions and the root's ground velocity in the window's canonical frame), each channel
normalised by its mean and standard deviation over D_T.

Losses, on normalised features: L_rec (MSE of the reconstruction), L_cst (MSE between the style
features of two random time steps of each input), L_rte (MSE between the route of the
reconstruction and the input's), and L_trn for content from window m and style from window n of
another clip: MSE between the content features of the generated clip and of m (the route
included) plus MSE between the Gram matrices (over time, divided by its length) of the
generated clip's and of n's style features. L = L_rec + 0.01 L_cst + 0.5 L_rte + L_trn, and
(ours, ``foot_weight``) + w L_foot: the mean squared horizontal speed of the foot joints of the
reconstruction and of the transfer output at the frames where m's sole points are planted
(:func:`hsn_sim.motion.contacts_of_soles`), the content giving the steps; and (ours, ``mode_seeking_weight``,
0 by default and for the shipped model) + w L_ms, the mode-seeking term of Mao et al. 2019
(:func:`mode_seeking`) between two transfers of the same contents in two styles: with the
label-conditioned discriminator of the critics every exemplar of a style label gave nearly the
same output; the two outputs compared as normalised features, as root-relative joint positions or as
their own style codes (``mode_seeking_space``); and (ours, ``style_regression_weight``, 0 by default)
+ w L_sr, MUNIT's style reconstruction (Huang et al. 2018): the transfer output's mean style code, read
by the style encoder held fixed, against its style source's; and (ours, ``bone_weight``, 0 by default)
+ w L_bone, the outputs' bone lengths against the canonical skeleton's (:meth:`StyleModel.bone_length_error`).

Diversity at generation time comes from the style source: ``transfer(content, style)`` keeps the
content's actions and route and takes the style of another clip; ``seed`` picks the style window
when the style motion is longer than the content, and the random style clip in the generator.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from hsn_sim.generator.artifact import load_model, save_model
from hsn_sim.generator.bones import PARENTS, bone_lengths
from hsn_sim.generator.features import N_FEATURES, N_ROUTE, Normalizer, features_to_positions, motion_features, route
from hsn_sim.motion import Motion, contacts_of_soles, rotation_z, sole_points
from hsn_sim.paths import policies_dir
from hsn_sim.retarget import fit_skeleton
from hsn_sim.skeleton import canonical

MODEL_VERSION = 6  # 6: transfer() may move its output to the content's ground height (ground_output)
# 5: the pooled style code may also modulate the decoder's layers (style_modulation), and
# the content code's instance normalisation may be left out (content_norm)
# 4: the style code pooled over time, the content code pooled over blocks of frames
# 3: the content code's route channels are configurable (default: the ground path). Older files load
# as the version-6 network with what they were: version 5 without ground matching, version 4 also without
# modulation, version 3 also with per-frame style and unpooled content.
READS_VERSIONS = (3, 4, 5, 6)
VERSION_4_CONFIG = {"style_modulation": False, "content_norm": "instance"}
VERSION_3_CONFIG = {**VERSION_4_CONFIG, "style_pool": "frame", "content_pool": 1, "output_smoothing": 0.0}
OLDER_CONFIGS = {3: VERSION_3_CONFIG, 4: VERSION_4_CONFIG}
WINDOW = 120

MIN_TRANSFER_FRAMES = 2  # the encoders' normalisation needs two frames
# L_ms's output distance: "features" (normalised, every channel by the inverse of its spread over D_T),
# root-relative joint "positions", their "posture" (mean and spread over the clip) or the outputs' mean
# "style" codes (StyleModel.mode_seeking_view)
MODE_SEEKING_SPACES = ("features", "positions", "posture", "style")
POSITION_UNIT = 0.1  # m: root-relative positions in L_ms in tenths of a metre, about one feature channel's spread


@dataclass(frozen=True)
class StyleNetConfig:
    content_channels: int = 16
    style_channels: int = 32
    fused_channels: int = 64
    hidden: int = 128
    decoder_hidden: int = 256
    content_route: str = "ground"  # the route channels the content code carries: "ground" or "full" (see ROUTE_CHANNELS)
    style_pool: str = "mean"  # the style code the decoder reads: "mean" over the clip's frames, or per "frame" (the paper's)
    content_pool: int = 4  # the content code averaged over blocks of this many frames and interpolated back (1: per frame)
    output_smoothing: float = 1.0  # standard deviation (frames) of a fixed Gaussian low-pass on the decoder's output (0: none)
    style_modulation: bool = False  # the clip's mean style code also scales and shifts the decoder's layers (StyleModulation)
    content_norm: str = "instance"  # the content code's normalisation over time: "instance" or "none" (see CONTENT_NORMS)
    ground_output: bool = False  # transfer() lifts or lowers its output to the content's ground height (match_ground)


STYLE_POOLS = ("frame", "mean")
# "instance": each content channel's mean and spread over the clip removed (versions 1-4's); "none": kept,
# for a content code that must tell a raised hand from a lowered one (style then kept out of it by other means)
CONTENT_NORMS = ("instance", "none")


# The route (features.route: root position 0-2, root velocity 3-5, foot positions 6-17, foot
# velocities 18-29) appended to the content code: all of it, as the paper says, or only the root's
# ground position and velocity, since root height and foot placement also carry style (posture, gait).
ROUTE_CHANNELS = {"full": list(range(N_ROUTE)), "ground": [0, 1, 3, 4]}


class BilinearFusion(nn.Module):
    """B(h_c, h_s)_o = sum_ij h_c,i W_i,o,j h_s,j per time step, W of shape (C_ctn, C_out, C_sty).

    Computed as the outer product h_c h_s^T flattened and multiplied by W reshaped: one matrix
    product, many times faster on a CPU than ``torch.nn.Bilinear``'s general trilinear kernel."""

    def __init__(self, content_channels: int, style_channels: int, out_channels: int):
        super().__init__()
        self.weight = nn.Parameter(torch.empty(content_channels, out_channels, style_channels))
        bound = 1.0 / np.sqrt(content_channels * style_channels)
        nn.init.uniform_(self.weight, -bound, bound)

    def forward(self, h_c: torch.Tensor, h_s: torch.Tensor) -> torch.Tensor:
        c, o, s = self.weight.shape
        outer = (h_c[..., :, None] * h_s[..., None, :]).flatten(-2)  # (..., C_ctn * C_sty)
        return outer @ self.weight.permute(0, 2, 1).reshape(c * s, o)


class StyleModulation(nn.Module):
    """Scale and shift per channel of a decoder layer from the clip's mean style code (AdaIN-like, without
    the normalisation): x (B, C, T) -> x * (1 + gamma(s)) + beta(s). Zero-initialised, so that a new
    modulation leaves the layer as it was (a network trained without it can be trained on with it)."""

    def __init__(self, style_channels: int, channels: int):
        super().__init__()
        self.linear = nn.Linear(style_channels, 2 * channels)
        nn.init.zeros_(self.linear.weight)
        nn.init.zeros_(self.linear.bias)

    def forward(self, x: torch.Tensor, style: torch.Tensor) -> torch.Tensor:
        gamma, beta = self.linear(style).unsqueeze(-1).chunk(2, dim=1)  # (B, C, 1) each
        return x * (1 + gamma) + beta


class StyleTransferNet(nn.Module):
    def __init__(self, config: StyleNetConfig = StyleNetConfig()):
        super().__init__()
        self.config = config
        c = config
        self.content_encoder = nn.Sequential(
            nn.Conv1d(N_FEATURES, c.hidden, 1),
            nn.LeakyReLU(0.2),
            nn.Conv1d(c.hidden, c.content_channels, 3, padding=1),
            nn.InstanceNorm1d(c.content_channels) if c.content_norm == "instance" else nn.Identity(),
            nn.Tanh(),
        )
        layers, width = [], N_FEATURES
        for k in range(4):
            out = c.style_channels if k == 3 else c.hidden
            layers += [nn.Conv1d(width, out, 11, padding=5), nn.Tanh() if k == 3 else nn.LeakyReLU(0.2)]
            width = out
        self.style_encoder = nn.Sequential(*layers)
        if c.content_route not in ROUTE_CHANNELS:
            raise ValueError(f"content_route {c.content_route!r}: choose one of {sorted(ROUTE_CHANNELS)}")
        if c.style_pool not in STYLE_POOLS:
            raise ValueError(f"style_pool {c.style_pool!r}: choose one of {list(STYLE_POOLS)}")
        if c.content_norm not in CONTENT_NORMS:
            raise ValueError(f"content_norm {c.content_norm!r}: choose one of {list(CONTENT_NORMS)}")
        if c.content_pool < 1:
            raise ValueError(f"content_pool {c.content_pool}: give a block length of 1 frame (no pooling) or more")
        if c.output_smoothing < 0:
            raise ValueError(f"output_smoothing {c.output_smoothing}: give a standard deviation of 0 frames (none) or more")
        self.register_buffer("smoothing_kernel", gaussian_kernel(c.output_smoothing), persistent=False)
        self.route_channels = ROUTE_CHANNELS[c.content_route]
        self.bilinear = BilinearFusion(c.content_channels + len(self.route_channels), c.style_channels, c.fused_channels)
        self.decoder = nn.Sequential(
            nn.Conv1d(c.fused_channels, c.decoder_hidden, 3, padding=1),
            nn.LeakyReLU(0.2),
            nn.Conv1d(c.decoder_hidden, N_FEATURES, 3, padding=1),
        )
        if c.style_modulation:  # before each of the decoder's convolutions: the fused input and the hidden layer
            self.modulation = nn.ModuleList(
                [StyleModulation(c.style_channels, c.fused_channels), StyleModulation(c.style_channels, c.decoder_hidden)]
            )

    # All tensors are (B, T, C); convolutions run on (B, C, T).
    def content(self, x: torch.Tensor, route_norm: torch.Tensor) -> torch.Tensor:
        h = self.content_encoder(x.transpose(1, 2))  # (B, C, T)
        k = self.config.content_pool
        if k > 1:  # block means, linearly interpolated back: the code keeps the action, not each frame's posture
            T = h.shape[-1]
            h = nn.functional.avg_pool1d(h, k, stride=k, ceil_mode=True)
            h = nn.functional.interpolate(h, size=T, mode="linear", align_corners=False)
        return torch.cat([h.transpose(1, 2), route_norm[..., self.route_channels]], -1)

    def style(self, x: torch.Tensor) -> torch.Tensor:
        """Per-frame style features (B, T, C_sty): what L_cst, the Gram term and Fig. 4b read."""
        return self.style_encoder(x.transpose(1, 2)).transpose(1, 2)

    def decode(self, h_c: torch.Tensor, h_s: torch.Tensor) -> torch.Tensor:
        """Output features for content codes (B, T, .) and per-frame style features (B, T_s, C_sty);
        with ``style_pool="mean"`` the style is their mean over T_s, the same at every frame, and
        T_s may differ from T; per frame, T_s must be T."""
        pooled = h_s.mean(1)  # (B, C_sty)
        if self.config.style_pool == "mean":
            h_s = pooled[:, None].expand(-1, h_c.shape[1], -1)
        fused = self.bilinear(h_c, h_s).transpose(1, 2)  # (B, C_out, T)
        if self.config.style_modulation:
            first, activation, last = self.decoder
            hidden = activation(first(self.modulation[0](fused, pooled)))
            out = last(self.modulation[1](hidden, pooled))
        else:
            out = self.decoder(fused)  # (B, 65, T)
        if len(self.smoothing_kernel) > 1:  # the same low-pass on every channel, ends padded with their values
            r = len(self.smoothing_kernel) // 2
            padded = nn.functional.pad(out, (r, r), mode="replicate")
            kernel = self.smoothing_kernel.to(out.dtype).expand(out.shape[1], 1, -1)
            out = nn.functional.conv1d(padded, kernel, groups=out.shape[1])
        return out.transpose(1, 2)


def match_ground(motion: Motion, reference: Motion) -> Motion:
    """``motion`` moved vertically, as one piece, so that the mean over its frames of the lowest sole point's
    height is the reference's (the content's: its feet stand where the content's stand). The network's
    features carry absolute heights; a whole-body vertical offset is not style (the diversity and the
    judges' root-relative readings do not see it) but sinks the feet into the floor or lifts them."""
    lowest = lambda m: sole_points(m.positions)[..., 2].min(-1).mean()  # noqa: E731
    lift = float(lowest(reference) - lowest(motion))
    return Motion(motion.positions + np.array([0.0, 0.0, lift]), motion.fps, {**motion.provenance, "ground_lift_m": lift})


def gaussian_kernel(sigma: float) -> torch.Tensor:
    """Normalised Gaussian weights over [-3 sigma, 3 sigma] frames; [1] for sigma 0."""
    if sigma == 0:
        return torch.ones(1)
    r = max(1, int(np.ceil(3 * sigma)))
    w = torch.exp(-0.5 * (torch.arange(-r, r + 1, dtype=torch.float64) / sigma) ** 2)
    return (w / w.sum()).float()


class FeatureCodec:
    """Motions to normalised network features and back, with the statistics of the training windows
    (shared by the style model and the short-range baselines)."""

    def __init__(self, normalizer: Normalizer, fps: float = 30.0):
        self.normalizer = normalizer
        self.fps = fps
        n = normalizer.to_dict()
        self._mean, self._std = n["mean"], n["std"]
        self._rmean, self._rstd = n["route_mean"], n["route_std"]

    def normalize(self, features: torch.Tensor) -> torch.Tensor:
        return (features - self._mean) / self._std

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        return x * self._std + self._mean

    def route_of(self, x: torch.Tensor) -> torch.Tensor:
        """Normalised route of normalised features."""
        return (route(self.denormalize(x), self.fps) - self._rmean) / self._rstd

    def _window_tensor(self, motion: Motion) -> torch.Tensor:
        if motion.fps != self.fps:
            raise ValueError(f"the model works at {self.fps:g} fps, the motion is at {motion.fps:g}")
        feats = motion_features(motion.positions, motion.fps)
        return self.normalize(torch.as_tensor(feats, dtype=torch.float32))[None]

    def _to_motion(self, x: torch.Tensor, like: Motion, yaw: float, shift: np.ndarray, provenance: dict) -> Motion:
        feats = self.denormalize(x[0]).double().numpy()
        positions = features_to_positions(feats, self.fps)
        positions = fit_skeleton(positions, canonical_source=True)  # exact bone lengths
        positions = (positions - shift) @ rotation_z(-yaw).T  # back from the canonical frame to the content's place
        return Motion(positions, like.fps, {**like.provenance, **provenance})

    def _content_tensor(self, content: Motion) -> tuple[torch.Tensor, float, np.ndarray]:
        yaw, shift = content.canonical_frame_transform(0)
        return self._window_tensor(content.transformed(yaw, shift)), yaw, shift

    def _style_tensor(self, style: Motion, frames: int, seed: int | None) -> torch.Tensor:
        """Normalised features of the style clip; a longer one is cut to ``frames`` where ``seed`` says."""
        s = self._window_tensor(style.canonicalized(0))
        if s.shape[1] > frames:
            start = int(np.random.default_rng(seed).integers(0, s.shape[1] - frames + 1)) if seed is not None else 0
            s = s[:, start : start + frames]
        return s


class StyleModel(FeatureCodec):
    """The network with its feature statistics: the library's face of short-range generation."""

    def __init__(self, net: StyleTransferNet, normalizer: Normalizer, fps: float = 30.0, meta: dict | None = None):
        super().__init__(normalizer, fps)
        self.net = net.eval()
        self.meta = dict(meta or {})

    def encode(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(content features with the route, style features) of normalised features (B, T, 65)."""
        return self.content_code(x), self.net.style(x)

    def content_code(self, x: torch.Tensor) -> torch.Tensor:
        """Content features with the route of normalised features (B, T, 65), checked to be finite."""
        bad = ~torch.isfinite(x).all(-1)
        if bad.any():
            b, t = (int(v) for v in torch.nonzero(bad)[0])
            raise ValueError(f"style model input has NaN or inf at item {b}, frame {t}")
        return self.net.content(x, self.route_of(x))

    def contacts(self, x: torch.Tensor) -> torch.Tensor:
        """(B, T, 4) float: the sole points of normalised features x (B, T, 65) on the ground, by the rule
        of :attr:`hsn_sim.motion.Motion.contacts` (left ankle, left toe, right ankle, right toe)."""
        positions = features_to_positions(self.denormalize(x).detach().double().numpy(), self.fps)
        sole = sole_points(positions)
        speed = np.gradient(sole, 1.0 / self.fps, axis=-3)
        return torch.as_tensor(contacts_of_soles(sole, speed), dtype=x.dtype)

    def foot_sliding(self, out: torch.Tensor, contacts: torch.Tensor) -> torch.Tensor:
        """Mean squared horizontal speed (m^2/s^2) of the output's foot joints where ``contacts`` (B, T, 4) says
        the foot is planted (the content's contacts: the content sets the steps)."""
        velocity = route(self.denormalize(out), self.fps)[..., 18:30].reshape(out.shape[:2] + (4, 3))[..., :2]
        return ((velocity**2).sum(-1) * contacts).sum() / contacts.sum().clamp(min=1.0)

    def losses(
        self,
        x: torch.Tensor,
        pair: torch.Tensor,
        generator: torch.Generator | None = None,
        transfer_loss: bool = True,
        foot_weight: float = 0.0,
        tensors: dict | None = None,
        mode_seeking_weight: float = 0.0,
        mode_seeking_bound: float | None = None,
        mode_seeking_space: str = "features",
        style_regression_weight: float = 0.0,
        bone_weight: float = 0.0,
    ) -> dict:
        """Every loss term for a batch x (B, T, 65, normalised); ``pair[b]`` is the style source of b for L_trn.
        ``foot_weight``: weight of L_foot, the foot sliding of the reconstruction and of the transfer
        output where x's feet are planted (ours; 0: the paper's objective). ``mode_seeking_weight``:
        weight of L_ms (:func:`mode_seeking`, ours; 0: none) between the transfer output and a second
        transfer of the same content in the style of ``pair`` rolled by one, its ratio clipped at
        ``mode_seeking_bound`` (None: not clipped), the outputs compared in ``mode_seeking_space``
        (:meth:`mode_seeking_view`). ``style_regression_weight``: weight of L_sr (ours; 0: none), the
        mean absolute difference between the transfer output's mean style code, read by the style encoder
        as a fixed judge (:meth:`judged_style`), and its style source's, detached (MUNIT's style
        reconstruction, Huang et al. 2018): each exemplar's code, not only its label, must come out in
        the output. ``bone_weight``: weight of L_bone (ours; 0: none), :meth:`bone_length_error` of the
        reconstruction and of the transfer output. A dict given as ``tensors``
        receives the codes "content" and "style" of x and, with L_trn, the transfer output "transfer"
        (for the training-only critics of :mod:`hsn_sim.generator.style_critics`)."""
        h_c, h_s = self.encode(x)
        if tensors is not None:
            tensors.update(content=h_c, style=h_s)
        rec = self.net.decode(h_c, h_s)
        T = x.shape[1]
        i = torch.randint(0, T, (x.shape[0],), generator=generator)
        j = torch.randint(0, T, (x.shape[0],), generator=generator)
        b = torch.arange(x.shape[0])
        terms = {
            "rec": torch.mean((rec - x) ** 2),
            "cst": torch.mean((h_s[b, i] - h_s[b, j]) ** 2),
            "rte": torch.mean((self.route_of(rec) - self.route_of(x)) ** 2),
        }
        contacts = self.contacts(x) if foot_weight > 0 else None
        terms["foot"] = self.foot_sliding(rec, contacts) if contacts is not None else torch.zeros(())
        terms["bone"] = self.bone_length_error(rec) if bone_weight > 0 else torch.zeros(())
        if transfer_loss:
            h_s_other = h_s[pair]
            out = self.net.decode(h_c, h_s_other)
            if tensors is not None:
                tensors["transfer"] = out
            c_hat, s_hat = self.encode(out)
            terms["trn"] = torch.mean((c_hat - h_c) ** 2) + torch.mean((gram(s_hat) - gram(h_s_other)) ** 2)
            if contacts is not None:
                terms["foot"] = terms["foot"] + self.foot_sliding(out, contacts)
            if bone_weight > 0:
                terms["bone"] = terms["bone"] + self.bone_length_error(out)
            terms["ms"] = torch.zeros(())
            if mode_seeking_weight > 0:  # the same contents in a second set of styles: item b-1's style source
                second = pair.roll(1)
                out_2 = self.net.decode(h_c, h_s[second])
                terms["ms"] = mode_seeking(
                    self.mode_seeking_view(out, mode_seeking_space),
                    self.mode_seeking_view(out_2, mode_seeking_space),
                    h_s[pair].mean(1),
                    h_s[second].mean(1),
                    bound=mode_seeking_bound,
                )
            terms["sr"] = torch.zeros(())
            if style_regression_weight > 0:
                terms["sr"] = (self.judged_style(out) - h_s_other.mean(1).detach()).abs().mean()
        else:
            terms["trn"] = terms["ms"] = terms["sr"] = torch.zeros(())
        terms["total"] = (
            terms["rec"]
            + 0.01 * terms["cst"]
            + 0.5 * terms["rte"]
            + terms["trn"]
            + foot_weight * terms["foot"]
            + mode_seeking_weight * terms["ms"]
            + style_regression_weight * terms["sr"]
            + bone_weight * terms["bone"]
        )
        return terms

    def bone_length_error(self, x: torch.Tensor) -> torch.Tensor:
        """Mean over bones and frames of the squared difference between each bone's length in normalised features
        x (B, T, 65) and its canonical length, in units of POSITION_UNIT. Real features have canonical bones
        (0); ``transfer`` stretches an output's bones to them along their directions, and a short raw bone's
        direction is unstable: a wrist the decoder put a few centimetres from its elbow swung the fitted
        forearm by 0.5-0.8 rad a frame."""
        local = self._local_joints(x)
        lengths = (local[..., 1:, :] - local[..., list(PARENTS[1:]), :]).norm(dim=-1)
        return torch.mean(((lengths - bone_lengths(x.dtype)) / POSITION_UNIT) ** 2)

    def _local_joints(self, x: torch.Tensor) -> torch.Tensor:
        """(B, T, 21, 3) the joint positions (m) of normalised features x (B, T, 65), over the root's ground point."""
        return self.denormalize(x)[..., :63].reshape(x.shape[:-1] + (21, 3))

    def root_relative_positions(self, x: torch.Tensor) -> torch.Tensor:
        """(B, T, 21, 3) joint positions relative to the root joint (m) of normalised features x (B, T, 65), on the
        canonical skeleton: from the root, each bone along its direction in x with its canonical length,
        about what ``transfer`` shows of an output (its fit_skeleton keeps the bones' directions and
        rescales the root's height by the legs' length). So neither the root's height and path nor the raw
        output's bone lengths count: the root-relative coordinates that the diversity protocol reads."""
        local = self._local_joints(x)
        skeleton = canonical()
        lengths = torch.as_tensor(skeleton.bone_lengths, dtype=x.dtype)
        joints = [torch.zeros_like(local[..., 0, :])]
        for j in range(1, local.shape[-2]):
            parent = int(skeleton.parents[j])  # parents come before their children
            bone = local[..., j, :] - local[..., parent, :]
            direction = bone / bone.norm(dim=-1, keepdim=True).clamp(min=1e-6)
            joints.append(joints[parent] + lengths[j] * direction)
        return torch.stack(joints, -2)

    def judged_style(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C_sty) the clip's mean style code of normalised features x (B, T, 65), read by the style encoder
        with its weights held fixed: a term on it moves x (the decoder's output), not the encoder, so that
        it cannot be met by the encoder drawing its codes together."""
        encoder = self.net.style_encoder
        fixed = {name: p.detach() for name, p in encoder.named_parameters()}
        return torch.func.functional_call(encoder, fixed, (x.transpose(1, 2),)).mean(-1)

    def mode_seeking_view(self, out: torch.Tensor, space: str) -> torch.Tensor:
        """What L_ms compares of an output (normalised features, B, T, 65), by ``space`` (MODE_SEEKING_SPACES):
        "features" the normalised features themselves (version 6's candidate); "positions" the root-relative
        joint positions on the canonical skeleton (:meth:`root_relative_positions`) in units of POSITION_UNIT
        (each joint weighted by how far it moves, as the diversity protocol weights it, not by the inverse
        of its spread over D_T; neither a whole-body vertical shift nor a raw output's larger skeleton
        counts); "posture" the same positions' mean and standard deviation over the clip's frames, per joint
        and coordinate (the carriage and the amplitude of the movement, not the course of the action, which
        is the content's); "style" the output's mean style code (:meth:`judged_style`), whose distance is then of the same
        kind as the style sources' codes' distance (a ratio of 1: the outputs' styles differ as the sources' do)."""
        if space == "features":
            return out
        if space == "positions":
            return self.root_relative_positions(out) / POSITION_UNIT
        if space == "posture":
            positions = self.root_relative_positions(out) / POSITION_UNIT
            return torch.stack([positions.mean(1), positions.std(1)], -1)
        if space == "style":
            return self.judged_style(out)
        raise ValueError(f"mode_seeking_space {space!r}: choose one of {list(MODE_SEEKING_SPACES)}")

    # --- motions ---
    @torch.no_grad()
    def reconstruct(self, motion: Motion) -> Motion:
        """Encode and decode a motion (any length: the network is convolutional in time)."""
        yaw, shift = motion.canonical_frame_transform(0)
        x = self._window_tensor(motion.transformed(yaw, shift))
        h_c, h_s = self.encode(x)
        return self._to_motion(self.net.decode(h_c, h_s), motion, yaw, shift, {"generated": "reconstruct"})

    @torch.no_grad()
    def transfer(self, content: Motion, style: Motion, seed: int | None = None) -> Motion:
        """Content's actions and route in the style of ``style``. For a style clip longer than the content,
        ``seed`` picks which stretch of it gives the style (the first one without a seed)."""
        for role, m in (("content", content), ("style", style)):
            if len(m) < MIN_TRANSFER_FRAMES:
                source = m.provenance.get("source", "motion")
                raise ValueError(
                    f"{source}: the {role} motion has {len(m)} frame(s); style transfer needs {MIN_TRANSFER_FRAMES} or more"
                )
        x, yaw, shift = self._content_tensor(content)
        T = x.shape[1]
        s = self._style_tensor(style, T, seed)
        h_c = self.content_code(x)  # the content's own style is not needed
        h_s = self.net.style(s)
        if (
            self.net.config.style_pool == "frame" and h_s.shape[1] < T
        ):  # a shorter style clip: its style, constant in time by L_cst, is repeated
            reps = -(-T // h_s.shape[1])
            h_s = h_s.repeat(1, reps, 1)[:, :T]
        source = {
            "generated": "style_transfer",
            "style_source": str(style.provenance.get("source", "")),
            "style": style.provenance.get("style"),
        }
        out = self._to_motion(self.net.decode(h_c, h_s), content, yaw, shift, source)
        return match_ground(out, content) if self.net.config.ground_output else out

    @torch.no_grad()
    def style_features(self, motion: Motion) -> np.ndarray:
        return self.net.style(self._window_tensor(motion.canonicalized(0)))[0].numpy()

    # --- files ---
    def save(self, path: str | Path) -> None:
        save_model(
            path,
            "hsn_sim.style",
            MODEL_VERSION,
            config=asdict(self.net.config),
            state_dict=self.net.state_dict(),
            normalizer=self.normalizer.to_dict(),
            fps=self.fps,
            meta=self.meta,
        )

    @classmethod
    def load(cls, path: str | Path) -> StyleModel:
        blob = load_model(path, "hsn_sim.style", READS_VERSIONS, "style model")
        config = {**OLDER_CONFIGS.get(blob["model_version"], {}), **blob["config"]}
        net = StyleTransferNet(StyleNetConfig(**config))
        net.load_state_dict(blob["state_dict"])
        return cls(net, Normalizer.from_dict(blob["normalizer"]), blob["fps"], blob.get("meta"))


def default_style_model() -> StyleModel:
    """The pretrained model shipped in ``policies/style``."""
    path = policies_dir() / "style" / "model.pt"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no pretrained style model; train one with `hsn-sim train style` and pass --model")
    return StyleModel.load(path)


def mode_seeking(
    out_a: torch.Tensor,
    out_b: torch.Tensor,
    code_a: torch.Tensor,
    code_b: torch.Tensor,
    eps: float = 1e-5,
    bound: float | None = None,
) -> torch.Tensor:
    """The mode-seeking term of Mao et al. 2019 (MSGAN), L_ms = 1 / (r + eps), r = d_out / d_code: d_out the
    mean absolute difference between two batches of outputs of the same contents (B, ...), d_code that
    between the style codes (B, C_sty) they were made with. Minimising it asks the outputs to differ as
    much as their style codes do, so that a label-conditioned critic cannot collapse every exemplar of a
    style label to one motion. The codes are the encoder's (in MSGAN they are drawn noise): their distance
    is detached, so that the term cannot be lowered by drawing the style codes together. ``bound``: r is
    clipped there (as in Yang et al. 2019, DSGAN), so that the pull stops once the outputs differ that much
    (unbounded, r kept growing and the outputs drifted from their style labels)."""
    if out_a.shape != out_b.shape or code_a.shape != code_b.shape or out_a.shape[0] != code_a.shape[0]:
        raise ValueError(
            f"mode_seeking: outputs {tuple(out_a.shape)} and {tuple(out_b.shape)}, codes {tuple(code_a.shape)} and "
            f"{tuple(code_b.shape)}; give two outputs of one shape and two codes of one shape, one per output item"
        )
    if bound is not None and not bound > 0:
        raise ValueError(f"mode_seeking: bound {bound}; give a ratio above 0, or None for no bound")
    d_out = (out_a - out_b).abs().mean()
    d_code = (code_a - code_b).abs().mean().detach().clamp(min=1e-8)  # identical codes: no pull, no division by zero
    ratio = d_out / d_code
    if bound is not None:
        ratio = ratio.clamp(max=bound)
    return 1.0 / (ratio + eps)


def gram(h: torch.Tensor) -> torch.Tensor:
    """(B, C, C) Gram matrices over time of (B, T, C) features, divided by T."""
    return h.transpose(1, 2) @ h / h.shape[1]
