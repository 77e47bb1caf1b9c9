"""``hsn-sim demo``: the controller set up (:mod:`hsn_sim.controller.setup`), run in the viewer, into a
video or headless, and what it simulated saved (:class:`hsn_sim.sim.recording.Recording`, BVH)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

DEFAULT_GOALS = [(3.0, 0.0), (5.0, 3.0), (2.0, 5.0)]
VIDEO_HOLD_SECONDS = 3.0  # a video goes on this long past the last goal, so that the stop is seen


@dataclass
class DemoConfig:
    cache: Path
    goals: list | None = None  # X, Y ground points (default: DEFAULT_GOALS, or none with random_goals)
    random_goals: bool = False
    style: object = None  # None, 'random', a style label of the bank, or a Motion
    seed: int = 0
    duration: float = 30.0
    hold: float | None = None  # s simulated after the last goal (default: VIDEO_HOLD_SECONDS in a video, else 0)
    video: str | None = None
    headless: bool = False  # neither viewer nor video
    summary_only: bool = False  # the summary is what is asked for: no default video
    camera: str = "track"
    policy: str | None = None  # folder or packaged name, or 'zero'
    reset_on_fall: bool = False
    rewind: bool = True
    save: str | None = None  # the recording (.npz)
    bvh: str | None = None  # the simulated motion as BVH
    excluded_styles: tuple[str, ...] = ()  # style label prefixes left out of the memory bank


def run_demo(config: DemoConfig) -> dict:
    """Set up the controller, run it and write what was asked; returns the run's summary."""
    import torch

    from hsn_sim.controller import Controller, ControllerConfig, RandomGoals
    from hsn_sim.controller.recording import RunRecorder
    from hsn_sim.controller.setup import controller_generator, controller_policy
    from hsn_sim.generator.style import default_style_model
    from hsn_sim.progress import notice
    from hsn_sim.viz.demo import record_video, run_viewer
    from hsn_sim.viz.render import VideoSettings, has_display

    torch.set_num_threads(1)
    if config.hold is not None and not config.hold >= 0:
        raise ValueError(f"--hold {config.hold}: give the seconds to simulate after the last goal (0 or more)")
    # A video when asked, or when nothing else would show the run (no display, not headless, no summary asked).
    video = config.video or (None if config.headless or config.summary_only or has_display() else "demo.mp4")
    policy = controller_policy(config.policy)
    generator = controller_generator(config.cache, default_style_model() if config.style else None, config.excluded_styles)
    notice("planning the first stretch of motion ...")
    controller = Controller(
        generator,
        policy,
        goals=config.goals or ([] if config.random_goals else DEFAULT_GOALS),
        style=config.style,
        seed=config.seed,
        duration=config.duration,
        goal_feed=RandomGoals(config.seed) if config.random_goals else None,
        config=ControllerConfig(reset_on_fall=config.reset_on_fall, **({} if config.rewind else {"rewind_seconds": 0.0})),
    )
    recorder = RunRecorder() if config.save or config.bvh else None
    if video:
        if not config.video:
            notice(f"no display: the run goes to {video} (--headless or --json for the summary only)")
        hold = VIDEO_HOLD_SECONDS if config.hold is None else config.hold
        summary = record_video(
            controller, video, config.duration, VideoSettings(camera=config.camera), hold=hold, on_step=recorder
        )
    elif config.headless or not has_display():
        summary = controller.run(config.duration, show_progress=True, hold=config.hold or 0.0, on_step=recorder)
    else:
        if recorder is not None:
            raise ValueError("--save and --bvh record a video or headless run; add --headless or --video FILE")
        summary = run_viewer(controller, config.duration)
    if recorder is not None:
        recording = recorder.recording(
            controller, {"command": "hsn-sim demo", "style": config.style if isinstance(config.style, str) else None}
        )
        if config.save:
            summary["saved"] = str(recording.save(config.save))
        if config.bvh:
            from hsn_sim.io.export import write_motion_bvh

            summary["bvh"] = str(write_motion_bvh(recording.simulated_motion(), config.bvh))
    return summary
