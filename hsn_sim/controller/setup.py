"""The controller's set-up: its memory bank, generator and tracker, shared by ``hsn-sim demo``, training
in the controller's loop (:mod:`hsn_sim.rl.train`), the scripts and the tests."""

from __future__ import annotations

from pathlib import Path

CONTROLLER_INTERP = "interp10"  # short transitions: a tracker stalls in the 40-frame ones (they glide instead of stepping)
# The Track-v1 tracker, the one policy of the demo, the controller and `hsn-sim eval tracker` (its card
# gives its scenarios on the selection seeds; the Track-v0 policies/tracker_controller is kept for comparison).
CONTROLLER_POLICY = "tracker"


def demo_bank(cache: Path | None, excluded_styles: tuple[str, ...] = ()):
    """The controller's memory bank: the walks of the cache's training split in every style, or without
    ``excluded_styles`` (style label prefixes), or, with nothing imported (or ``cache`` None, whatever is
    imported), the packaged walk."""
    from hsn_sim.data.dataset import WALKS
    from hsn_sim.generator.search import cache_bank, packaged_bank

    if cache is None:
        return packaged_bank(contents=WALKS)
    return cache_bank(cache, "train", contents=WALKS, exclude_styles=excluded_styles)


def controller_generator(cache: Path | None, style_model=None, excluded_styles: tuple[str, ...] = ()):
    """The controller's generator: :func:`demo_bank` and the short-transition interpolator."""
    from hsn_sim.generator.hierarchical import HierarchicalGenerator
    from hsn_sim.generator.interp import default_interp_model

    return HierarchicalGenerator(demo_bank(cache, excluded_styles), default_interp_model(CONTROLLER_INTERP), style_model)


def controller_policy(spec: str | None = None):
    """The tracker: a policy folder or packaged name (default: CONTROLLER_POLICY), Track-v0 or Track-v1 (the
    controller steps the environment it was trained in), or 'zero' (PD on the reference)."""
    from hsn_sim.controller.config import ZeroPolicy
    from hsn_sim.paths import packaged_or_path
    from hsn_sim.rl.policy import TrackerPolicy

    if spec == "zero":
        return ZeroPolicy()
    return TrackerPolicy.load(packaged_or_path(spec or CONTROLLER_POLICY))


def excluded_styles_arg(text: str) -> tuple[str, ...]:
    """``--exclude-styles``: comma-separated style label prefixes; '' for none."""
    return tuple(t.strip() for t in text.split(",") if t.strip())
