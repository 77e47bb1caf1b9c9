"""Training-only critics of the style model (ours, not the paper's; none of them is saved with the model).

The paper trains the short-range network self-supervised (L_rec, L_cst, L_rte, L_trn). Measured on
D_R, its codes were not disentangled (a linear probe on the content code named the window's style
77 % of the time, one on the style code its content 92 %), so the content code carried the content's
style into the output and the style code the style source's action. These critics use the labels of
the D_T windows (Bandai-Namco's style and content names; never D_R's, never the evaluation's
classifiers) to push the codes apart and the outputs towards the style source's style:

- :class:`CodeAdversary`: a classifier that reads a code through a gradient reversal layer. It learns
  to name the label from the code; the encoder behind it receives the negated gradient (times
  ``weight``) and so learns to make the code useless for naming it (Ganin & Lempitsky 2015). One
  reads the content code (route channels excluded) and names the style, one reads the clip's mean
  style code and names the content.
- :class:`StyleDiscriminator`: a label-conditioned real/fake discriminator of motions (one output per
  style label, as in Aberman et al. 2020, "Unpaired motion style transfer from video to animation"):
  real D_T windows under their own style's output, transfer outputs under their style source's. The
  generator's term asks transfer outputs to pass as real motion of the style source's style
  (least-squares GAN losses). Labels may also come as several columns (an output per style and one
  per content, say): each column is judged and the terms are averaged.
"""

from __future__ import annotations

import torch
from torch import nn

from hsn_sim.generator.features import N_FEATURES

UNLABELLED = -1


class _ReverseGradient(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x: torch.Tensor, weight: float) -> torch.Tensor:
        ctx.weight = weight
        return x.view_as(x)

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        return -ctx.weight * grad, None


def reverse_gradient(x: torch.Tensor, weight: float) -> torch.Tensor:
    """The identity forwards; backwards the gradient times ``-weight``."""
    return _ReverseGradient.apply(x, weight)


def labelled_cross_entropy(logits: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Mean cross-entropy over the items whose label is not UNLABELLED (0 where none is)."""
    known = labels != UNLABELLED
    if not known.any():
        return logits.sum() * 0.0
    return nn.functional.cross_entropy(logits[known], labels[known])


class CodeAdversary(nn.Module):
    """Names a label from a code read through gradient reversal: per-frame codes (B, T, C) through two
    convolutions of width 5 and a mean over time, or a clip's code (B, C) through two linear layers."""

    def __init__(self, channels: int, classes: int, temporal: bool, hidden: int = 64):
        super().__init__()
        self.channels = channels  # the code's first channels it reads (the content code's route left out)
        self.temporal = temporal
        if temporal:
            self.body = nn.Sequential(
                nn.Conv1d(channels, hidden, 5, padding=2),
                nn.LeakyReLU(0.2),
                nn.Conv1d(hidden, hidden, 5, padding=2),
                nn.LeakyReLU(0.2),
            )
        else:
            self.body = nn.Sequential(nn.Linear(channels, hidden), nn.LeakyReLU(0.2))
        self.head = nn.Linear(hidden, classes)

    def forward(self, code: torch.Tensor, weight: float) -> torch.Tensor:
        h = reverse_gradient(code, weight)
        h = self.body(h.transpose(1, 2)).mean(-1) if self.temporal else self.body(h)
        return self.head(h)

    def loss(self, code: torch.Tensor, labels: torch.Tensor, weight: float) -> tuple[torch.Tensor, torch.Tensor]:
        """(cross-entropy, accuracy on the labelled items) of naming ``labels`` from ``code``."""
        logits = self(code, weight)
        known = labels != UNLABELLED
        accuracy = (logits[known].argmax(-1) == labels[known]).float().mean() if known.any() else torch.zeros(())
        return labelled_cross_entropy(logits, labels), accuracy.detach()


class StyleDiscriminator(nn.Module):
    """Real/fake score of normalised features (B, T, 65) under a style label (B,): three strided
    convolutions of width 5, a mean over time, one linear output per style label."""

    def __init__(self, classes: int, width: int = 64):
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv1d(N_FEATURES, width, 5, padding=2, stride=2),
            nn.LeakyReLU(0.2),
            nn.Conv1d(width, 2 * width, 5, padding=2, stride=2),
            nn.LeakyReLU(0.2),
            nn.Conv1d(2 * width, 2 * width, 5, padding=2, stride=2),
            nn.LeakyReLU(0.2),
        )
        self.head = nn.Linear(2 * width, classes)

    def scores(self, x: torch.Tensor) -> torch.Tensor:
        """(B, classes): every output for every item."""
        return self.head(self.body(x.transpose(1, 2)).mean(-1))

    def forward(self, x: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        return self.scores(x).gather(1, labels.clamp(min=0)[:, None])[:, 0]

    def _term(self, x: torch.Tensor, labels: torch.Tensor, target: float) -> torch.Tensor | None:
        """Mean over the label columns of ``labels`` ((B,) or (B, K): K outputs per item) of the mean squared
        distance to ``target`` of the labelled items' outputs; None where no item has a label."""
        columns = labels[:, None] if labels.dim() == 1 else labels
        scores = self.scores(x)
        terms = []
        for column in columns.T:
            known = column != UNLABELLED
            if known.any():
                terms.append(torch.mean((scores[known].gather(1, column[known][:, None])[:, 0] - target) ** 2))
        return sum(terms) / len(terms) if terms else None

    def loss(self, real: torch.Tensor, real_labels: torch.Tensor, fake: torch.Tensor, fake_labels: torch.Tensor) -> torch.Tensor:
        """The discriminator's least-squares loss: real windows towards 1, outputs (detached) towards 0."""
        terms = [self._term(real, real_labels, 1.0), self._term(fake.detach(), fake_labels, 0.0)]
        terms = [t for t in terms if t is not None]
        return sum(terms) if terms else torch.zeros(())

    def generator_loss(self, fake: torch.Tensor, fake_labels: torch.Tensor) -> torch.Tensor:
        """The generator's least-squares term: outputs towards 1 under their labels."""
        term = self._term(fake, fake_labels, 1.0)
        return fake.sum() * 0.0 if term is None else term
