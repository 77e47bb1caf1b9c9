"""``hsn-sim``: the command line. Each command parses its arguments and calls one library function."""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import numpy as np

from hsn_sim import __version__
from hsn_sim.paths import CACHE_ENV, DATA_ENV, cache_dir, data_dir


def _rich_console():
    from rich.console import Console

    # Piped, rich would squeeze tables into 80 columns and cut their first column; tables take only the width they need.
    return Console(width=None if sys.stdout.isatty() else 1000)


def cmd_data_import(args) -> int:
    from rich.table import Table

    from hsn_sim.data.dataset import Dataset
    from hsn_sim.data.importer import ImportOptions, import_motions
    from hsn_sim.progress import progress

    root = Path(args.path) if args.path else data_dir()
    cache = Path(args.cache) if args.cache else cache_dir()
    options = ImportOptions(source=args.source, joint_map=args.joint_map, character=args.character, fps_override=args.fps)
    with progress(desc=f"importing {root}", unit=" files") as bar:
        report = import_motions(
            root, cache, name=args.name, options=options, workers=args.workers, progress=lambda _: bar.update()
        )
    console = _rich_console()
    ds = Dataset.load(cache, [report.name])
    _print_dataset(console, ds, Table)
    if report.ignored:
        table = Table(title="Other files", show_lines=False)
        table.add_column("file")
        table.add_column("use")
        for path, why in report.ignored:
            table.add_row(path, why)
        console.print(
            table
            if args.verbose
            else f"{len(report.ignored)} other files (labels, licences, READMEs, characters); --verbose lists them"
        )
    for path, error in report.failed:
        console.print(f"[red]skipped[/red] {path}: {error}")
    auto = [c.path for c in report.clips if c.joint_map == "auto"]
    if auto:
        console.print(
            f"{len(auto)} files mapped from their joint names (no built-in map fits them); "
            f"the mapping chosen: hsn-sim data joints {root / auto[0] if (root / auto[0]).is_file() else auto[0]}"
        )
    for warning in report.warnings:
        console.print(f"[yellow]warning[/yellow]: {warning}")
    console.print(
        f"{len(report.clips)} motion files, {sum(c.frames for c in report.clips)} frames imported into {cache / report.name} "
        f"in {report.seconds:.1f} s; {len(report.failed)} skipped"
    )
    return 1 if report.failed else 0  # scripts can trust a 0: every motion file was imported


def _print_dataset(console, ds, Table) -> None:
    table = Table(title="Imported motion (30 fps, 120-frame windows, stride 30)")
    for col in ("group / split", "files", "frames", "minutes", "windows", "too short (files / frames)"):
        table.add_column(col, justify="right" if col != "group / split" else "left")
    for key, row in ds.summary().items():
        table.add_row(
            key,
            str(row.get("files", 0)),
            str(row.get("frames", 0)),
            f"{row.get('frames', 0) / 30 / 60:.1f}",
            str(row.get("windows", 0)),
            f"{row.get('too_short_files', 0)} / {row.get('too_short_frames', 0)}",
        )
    console.print(table)
    for key in ("content", "style"):
        counts = ds.label_counts(key)
        if counts:
            t = Table(title=f"Files per {key} (train / held out)")
            t.add_column(key)
            t.add_column("train", justify="right")
            t.add_column("held out", justify="right")
            for label, c in counts.items():
                t.add_row(label, str(c.get("train", 0)), str(c.get("held_out", 0)))
            console.print(t)


def cmd_data_info(args) -> int:
    from rich.table import Table

    from hsn_sim.data.cache import read_import
    from hsn_sim.data.dataset import Dataset, list_imports

    cache = Path(args.cache) if args.cache else cache_dir()
    names = list_imports(cache)
    console = _rich_console()
    if not names:
        console.print(f"No imported data in {cache}. Run 'hsn-sim data import PATH' (or set {DATA_ENV} and run it without PATH).")
        return 1
    console.print(f"Cache: {cache} (imports: {', '.join(names)})")
    broken = []
    for name in names:  # every array checked against its index, NaN and inf included
        try:
            read_import(cache, name, finite=True)
        except ValueError as exc:
            broken.append(name)
            print(f"hsn-sim: error: import {name!r}: {exc}", file=sys.stderr)
    good = [n for n in names if n not in broken]
    if good:
        _print_dataset(console, Dataset.load(cache, good), Table)
    return 1 if broken else 0


def cmd_data_download(args) -> int:
    from tqdm import tqdm

    from hsn_sim.data.download import DATASETS, Resource, download

    resources = [Resource(args.url, sha256=args.sha256)] if args.url else DATASETS[args.dataset]
    dest = Path(args.dest) if args.dest else data_dir() / args.dataset
    for res in resources:
        with tqdm(desc=res.filename, unit="B", unit_scale=True) as bar:

            def progress(done, total, bar=bar):
                bar.total = total
                bar.n = done
                bar.refresh()

            path = download(res, dest, progress=progress)
        print(f"{path} ({path.stat().st_size} bytes). Import it with: hsn-sim data import {path}")
    return 0


def cmd_data_preview(args) -> int:
    from hsn_sim.io.load import load_motion
    from hsn_sim.viz.preview import preview_strip

    motion = load_motion(args.file, source=args.source, joint_map=args.joint_map, fps=args.fps, character=args.character)
    out = preview_strip(motion, args.output, frames=args.frames)
    print(f"{out}: {args.frames} frames of {motion}")
    return 0


def cmd_data_joints(args) -> int:
    from hsn_sim.automap import auto_joint_map, format_table
    from hsn_sim.io.load import SOURCE_MAPS, read_source
    from hsn_sim.retarget import detect_joint_map, load_joint_map

    src = read_source(args.file, character=args.character)
    jm = load_joint_map(args.joint_map) if args.joint_map else detect_joint_map(src, SOURCE_MAPS[args.source])
    if jm.name == "auto":
        print(f"{args.file}: joint map found from the joint names and tree (canonical joint <- source joint):")
        print(format_table(auto_joint_map(src)[1]))
    else:
        print(f"{args.file}: joint map {jm.name!r} ({jm.description})")
        print(format_table([(k, v if isinstance(v, str) else str(v)) for k, v in jm.joints.items()]))
    return 0


def load_reference(path: str, args):
    """A ReferenceTrajectory from a saved one, or any motion file retargeted with IK; also its joint positions."""
    from hsn_sim.io.load import load_motion
    from hsn_sim.sim.reference import ReferenceTrajectory, is_reference_file

    if path.endswith(".npz") and is_reference_file(path):
        ref = ReferenceTrajectory.load(path)
        return ref, ref.body_positions
    motion = load_motion(path, source=args.source, joint_map=args.joint_map, fps=args.fps, character=args.character)
    return ReferenceTrajectory.from_motion(motion), motion.positions


def _video_size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--size {text!r} is not WIDTHxHEIGHT, e.g. 640x480") from None
    if not (16 <= width <= 4096 and 16 <= height <= 4096 and width % 16 == 0 and height % 16 == 0):
        raise ValueError(f"--size {text!r}: width and height must be multiples of 16 from 16 to 4096")
    return width, height


def cmd_play(args) -> int:
    from hsn_sim.viz.render import NoDisplayError, VideoSettings, has_display, play_in_viewer, write_video

    if not args.video and not has_display():
        raise NoDisplayError(
            "no display (DISPLAY is not set), so the interactive viewer cannot open; "
            f"render a video instead: hsn-sim play {args.file} --video out.mp4"
        )
    width, height = _video_size(args.size)
    ref, joints = load_reference(args.file, args)
    if args.save_reference:
        ref.save(args.save_reference)
    if args.video:
        settings = VideoSettings(width=width, height=height, camera=args.camera, quality=args.quality)
        out = write_video(ref, args.video, ghost=joints, ghost_mode=args.ghost, settings=settings)
        print(f"{out}: {len(ref)} frames at {ref.fps:g} fps ({ref.duration:.1f} s), {width}x{height}, camera {args.camera}")
    else:
        play_in_viewer(ref, ghost=joints, ghost_mode=args.ghost, loop=not args.once)
    return 0


def _library_path(spec: str, split: str, log_folder: Path, cache: Path) -> str:
    """A MotionLibrary file: given as a path, built from any motion file (one clip, e.g. for DeepMimic's
    one-clip mode), built from the cache's locomotion clips ('locomotion', Track-v0's), or from every
    clip of the cache's tracker set ('all': train, validation or held_out, :mod:`hsn_sim.rl.libraries`)."""
    from hsn_sim.data.dataset import LOCOMOTION
    from hsn_sim.rl.train import build_library

    if spec == "all":
        from hsn_sim.rl.libraries import build_tracker_library

        which = {"held_out": "validation"}.get(split, split)
        out = log_folder / "libraries" / f"all_{which}.npz"
        if not out.is_file():
            build_tracker_library(cache, which, out, standing=120 if which == "train" else 0)
        return str(out)
    if spec != "locomotion":
        path = Path(spec)
        if not path.is_file():
            raise FileNotFoundError(f"{spec}: no such motion library or motion file")
        if path.suffix == ".npz" and "library_version" in np.load(path).files:
            return spec
        from hsn_sim.envs.library import MotionLibrary
        from hsn_sim.io.load import load_motion

        out = log_folder / "libraries" / f"{path.stem}_library.npz"
        out.parent.mkdir(parents=True, exist_ok=True)
        MotionLibrary.from_motions([load_motion(path)]).save(out)
        return str(out)
    out = log_folder / "libraries" / f"locomotion_{split}.npz"
    if not out.is_file():
        out.parent.mkdir(parents=True, exist_ok=True)
        build_library(cache, LOCOMOTION, split, out, max_clips=None if split == "train" else 60)
    return str(out)


def _change_run_libraries(run: Path, args, log_folder: Path, cache: Path) -> None:
    """A resumed run continues on other libraries or another Ray cluster (config.yml updated; the change
    logged in changes.log)."""
    import time

    import yaml

    saved = yaml.safe_load((run / "config.yml").read_text())
    changed = {}
    if args.motions:
        changed["motions"] = _library_path(args.motions, "train", log_folder, cache)
    if args.eval_motions:
        changed["eval_motions"] = _library_path(args.eval_motions, "held_out", log_folder, cache)
    if args.ray:
        changed.update(ray=args.ray, **({"ray_workers": args.ray_workers} if args.ray_workers else {}))
    (run / "config.yml").write_text(yaml.safe_dump({**saved, **changed}, sort_keys=False))
    with open(run / "changes.log", "a") as f:
        f.write(f"{time.strftime('%Y-%m-%d %H:%M:%S')} {changed}\n")


def cmd_train_tracker(args) -> int:
    from hsn_sim.rl.train import ENV_ID, V0_ENV_ID, TrackerConfig, default_log_folder, train_tracker

    log_folder = Path(args.log_folder or default_log_folder())
    cache = Path(args.cache) if args.cache else cache_dir()
    v1 = args.env == "v1"
    if args.ray_workers and not args.ray:
        raise ValueError("--ray-workers needs --ray ADDRESS (or --ray local)")
    motions = args.motions or ("all" if v1 else "locomotion")
    eval_motions = args.eval_motions or motions
    config = TrackerConfig(
        motions=_library_path(motions, "train", log_folder, cache) if not args.resume else "",
        eval_motions=_library_path(eval_motions, "held_out", log_folder, cache) if not args.resume else None,
        env_id=ENV_ID if v1 else V0_ENV_ID,
        **({"timesteps": args.timesteps} if args.timesteps else {}),
        **({"n_envs": args.n_envs} if args.n_envs else {} if v1 else {"n_envs": 2}),
        **({} if v1 else {"n_steps": 2048, "batch_size": 512, "n_epochs": 5, "gamma": 0.95, "learning_rate": 5e-5}),
        seed=args.seed,
        log_folder=str(log_folder),
        device=args.device,
        phase_obs=args.phase,
        far_frames=args.far_frames,
        **({"learning_rate": args.learning_rate} if args.learning_rate else {}),
        controller_envs=args.controller_envs,
        controller_cache=str(cache),
        init_from=args.init_from,
        **({"ray": args.ray, "ray_workers": args.ray_workers or 1} if args.ray else {}),
    )
    if v1 and (args.phase or args.far_frames):
        from hsn_sim.envs.tracking import TrackingConfig
        from hsn_sim.envs.tracking.config import ObservationConfig

        task = TrackingConfig.from_dict(config.task)
        config.task = task.replace(observation=ObservationConfig(far_frames=tuple(args.far_frames), phase=args.phase)).to_dict()
    resume = args.resume
    if resume and (Path(resume) / "policy.json").is_file():  # an exported policy (a milestone): a new run from it
        from hsn_sim.rl.train import run_from_policy

        motions_path = _library_path(args.motions, "train", log_folder, cache) if args.motions else None
        eval_path = _library_path(args.eval_motions, "held_out", log_folder, cache) if args.eval_motions else None
        resume = str(run_from_policy(Path(resume), log_folder, motions_path, eval_path))
    if resume and (args.motions or args.eval_motions or args.ray):
        _change_run_libraries(Path(resume), args, log_folder, cache)
    run = train_tracker(config, resume=resume, timesteps=args.timesteps)
    print(f"run folder: {run}")
    return 0


def cmd_train_style(args) -> int:
    _check_device(args.device)
    from hsn_sim.generator.style import StyleNetConfig
    from hsn_sim.generator.train_style import StyleTrainConfig, train_style

    config = StyleTrainConfig(
        cache=str(Path(args.data) if args.data else cache_dir()),
        epochs=args.epochs,
        fraction=args.fraction,
        transfer_loss=not args.no_transfer_loss,
        seed=args.seed,
        device=args.device,
        log_folder=args.log_folder,
    )
    net_config = StyleNetConfig(**({"content_route": args.content_route} if args.content_route else {}))
    run = train_style(config, resume=args.resume, net_config=net_config)
    print(f"run folder: {run}; model: {run / 'model.pt'}")
    return 0


def cmd_train_interp(args) -> int:
    _check_device(args.device)
    from hsn_sim.generator.train_interp import InterpTrainConfig, train_interp

    config = InterpTrainConfig(
        cache=str(Path(args.data) if args.data else cache_dir()),
        epochs=args.epochs,
        adversarial=not args.no_adversarial,
        parameterisation=args.parameterisation,
        seed=args.seed,
        device=args.device,
        log_folder=args.log_folder,
    )
    from hsn_sim.generator.interp import InterpConfig

    net = InterpConfig(frames=args.frames, parameterisation=args.parameterisation)
    run = train_interp(config, resume=args.resume, net_config=net)
    print(f"run folder: {run}; model: {run / 'model.pt'}")
    return 0


def load_motion_or_window(spec: str, cache: Path | None = None):
    """A motion file (any importable format) or a dataset window id CLIP@START:STOP from the cache."""
    from hsn_sim.io.load import load_motion

    if Path(spec).exists():
        return load_motion(spec)
    if "@" in spec:
        from hsn_sim.data.dataset import Dataset

        ds = Dataset.load(cache or cache_dir())
        return ds.window_motion(ds.parse_window_id(spec), canonical=False)
    raise FileNotFoundError(f"{spec}: neither a motion file nor a window id CLIP@START:STOP")


def cmd_style(args) -> int:
    from hsn_sim.generator.style import StyleModel, default_style_model

    model = StyleModel.load(args.model) if args.model else default_style_model()
    cache = Path(args.cache) if args.cache else None
    content = load_motion_or_window(args.content, cache)
    style = load_motion_or_window(args.style, cache)
    out = model.transfer(content, style, seed=args.seed)
    out.save(args.output)
    print(f"{args.output}: {out}")
    if args.bvh:
        from hsn_sim.io.export import write_motion_bvh

        print(write_motion_bvh(out, args.bvh))
    if args.video:
        from hsn_sim.sim.reference import ReferenceTrajectory
        from hsn_sim.viz.render import write_video

        print(write_video(ReferenceTrajectory.from_motion(out), args.video, ghost=out.positions))
    return 0


def cmd_eval_style(args) -> int:
    import json

    from hsn_sim.data.dataset import Dataset
    from hsn_sim.generator.evaluate_style import evaluate_style, style_feature_plot
    from hsn_sim.generator.style import StyleModel

    ds = Dataset.load(Path(args.cache) if args.cache else cache_dir())
    models = {path: StyleModel.load(path) for path in args.models}
    reports, classifiers = {}, None
    for path, model in models.items():
        result = evaluate_style(model, ds, pairs=args.pairs, seed=args.seed, classifiers=classifiers)
        classifiers = result.classifiers  # the same classifiers judge every model
        reports[path] = result.report
        print(json.dumps({path: result.report}, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(reports, indent=1))
    if args.plot:
        names = args.plot_names.split(",") if args.plot_names else list(models)
        print(style_feature_plot(dict(zip(names, models.values(), strict=True)), ds, args.plot, seed=args.seed))
    return 0


def _check_device(device: str) -> None:
    import torch

    if device == "cuda" and not torch.cuda.is_available():
        raise RuntimeError(f"--device cuda, but this torch {torch.__version__} sees no CUDA GPU; use --device cpu")


def _goal(text: str):
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"goal {text!r} is not X,Y (metres on the ground)") from None
    return x, y


def _names(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def _offsets(text: str) -> list[int]:
    try:
        return [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of frame offsets such as 10,20") from None


def cmd_generate(args) -> int:
    import torch

    from hsn_sim.generator.hierarchical import HierarchicalGenerator
    from hsn_sim.generator.interp import InterpModel, default_interp_model
    from hsn_sim.generator.style import StyleModel, default_style_model

    torch.set_num_threads(1)
    if not args.goal and args.segments is None:
        raise ValueError("give --goal X,Y (one or more) or --segments L")
    if args.goal:
        from hsn_sim.controller import check_goal_list

        check_goal_list(np.zeros(2), np.array(args.goal), None)  # the demo's rule: each goal within reach of the last
    _check_device(args.device)
    cache = Path(args.cache) if args.cache else cache_dir()
    bank = memory_bank(cache, args.bank_split)
    interp = InterpModel.load(args.interp_model) if args.interp_model else default_interp_model()
    style_model = None
    if args.style:
        style_model = StyleModel.load(args.style_model) if args.style_model else default_style_model()
        style_model.net.to(args.device)
    interp.net.to(args.device)
    style = args.style
    if style and style != "random" and (Path(style).exists() or "@" in style):
        style = load_motion_or_window(style, cache)
    start = load_motion_or_window(args.start, cache) if args.start else None
    end = load_motion_or_window(args.end, cache) if args.end else None
    generator = HierarchicalGenerator(bank, interp, style_model)
    motion = generator.generate(
        start=start, end=end, goals=args.goal or None, segments=args.segments, style=style, seed=args.seed
    )
    motion.save(args.output)
    print(f"{args.output}: {motion}; windows: {len(motion.provenance['windows'])}")
    if args.bvh:
        from hsn_sim.io.export import write_motion_bvh

        print(write_motion_bvh(motion, args.bvh))
    if args.video:
        from hsn_sim.sim.reference import ReferenceTrajectory
        from hsn_sim.viz.render import VideoSettings, write_video

        print(write_video(ReferenceTrajectory.from_motion(motion), args.video, ghost=motion.positions, settings=VideoSettings()))
    return 0


def cmd_eval_interp(args) -> int:
    import json

    from hsn_sim.data.dataset import Dataset
    from hsn_sim.generator import evaluate_interp as ev
    from hsn_sim.generator.interp import InterpModel

    ds = Dataset.load(Path(args.cache) if args.cache else cache_dir())
    models = {"model": InterpModel.load(args.model)}
    if args.ablation:
        models["positions (ablation)"] = InterpModel.load(args.ablation)
    report = ev.evaluate_transitions(models, ds, max_clips=args.max_clips)
    if args.plot_errors:
        ev.plot_transition_errors(report, args.plot_errors)
    if args.plot_foot:
        ev.plot_foot_height(models["model"], ds, args.plot_foot)
    if args.sequences:
        from hsn_sim.generator.hierarchical import HierarchicalGenerator
        from hsn_sim.generator.search import MemoryBank
        from hsn_sim.generator.style import StyleModel, default_style_model

        style_model = StyleModel.load(args.style_model) if args.style_model else default_style_model()
        generator = HierarchicalGenerator(MemoryBank.from_dataset(ds, "train"), models["model"], style_model)
        report["full_sequences"] = ev.evaluate_sequences(generator, ds, conditions=args.sequences)
    text = json.dumps({k: v for k, v in report.items() if k != "per_frame_error_mm"}, indent=1)
    print(text)
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1))
    return 0


DEFAULT_GOALS = [(3.0, 0.0), (5.0, 3.0), (2.0, 5.0)]


CONTROLLER_INTERP = "interp10"  # short transitions: a tracker stalls in the 40-frame ones (they glide instead of stepping)
CONTROLLER_POLICY = "tracker_controller"  # the tracker trained on in the controller's own loop


# Walking styles left out of the controller's memory bank (style label prefixes): the tracker falls far more
# often after a transition into them. Over 719 transitions of seeds 100-179, windows of Bandai-Namco dataset
# 1's acted walks threw it at 32 % of theirs, dataset 2's "active" at 16 %, dataset 2's other styles at
# 0-10 %; without these, 74 % and 72 % of the scenarios of seeds 100-259 and 260-419 complete (with them
# 64 % and 66 %; see the controller tracker's model card).
CONTROLLER_EXCLUDED_STYLES = ("dataset-1_", "dataset-2_active")


def memory_bank(cache: Path, split: str = "train", walks_only: bool = False):
    """The windows of the imported data's ``split`` (``walks_only``: the controller's, its walks without
    CONTROLLER_EXCLUDED_STYLES), or, with nothing imported, the packaged clips."""
    import time

    from hsn_sim.data.dataset import WALKS, Dataset, list_imports
    from hsn_sim.generator.search import MemoryBank, packaged_bank
    from hsn_sim.progress import notice

    began = time.perf_counter()
    if list_imports(cache):
        notice(f"building the memory bank from {cache} ...")
        selection = {"contents": list(WALKS), "exclude_styles": CONTROLLER_EXCLUDED_STYLES} if walks_only else {}
        bank = MemoryBank.from_dataset(Dataset.load(cache), split, **selection)
    else:
        notice(f"no imported dataset in {cache}: the memory bank is the DeepMimic clips of the pybullet package ...")
        bank = packaged_bank(contents=("walk",) if walks_only else None)
    notice(f"memory bank: {len(bank)} windows ({time.perf_counter() - began:.1f} s)")
    return bank


def demo_bank(cache: Path):
    """The controller's memory bank (see :func:`memory_bank`)."""
    return memory_bank(cache, "train", walks_only=True)


def controller_generator(cache: Path, style_model=None):
    """The controller's generator: :func:`demo_bank` and the short-transition interpolator."""
    from hsn_sim.generator.hierarchical import HierarchicalGenerator
    from hsn_sim.generator.interp import default_interp_model

    return HierarchicalGenerator(demo_bank(cache), default_interp_model(CONTROLLER_INTERP), style_model)


def cmd_demo(args) -> int:
    import json

    import torch

    from hsn_sim.controller import Controller, ControllerConfig, RandomGoals, ZeroPolicy
    from hsn_sim.generator.style import default_style_model
    from hsn_sim.paths import packaged_or_path
    from hsn_sim.progress import notice
    from hsn_sim.rl.policy import TrackerPolicy
    from hsn_sim.viz.demo import record_video, run_viewer
    from hsn_sim.viz.render import VideoSettings, has_display

    torch.set_num_threads(1)
    # A video when asked, or when nothing else would show the run (no display, no --json, not --headless).
    video = args.video or (None if args.headless or args.json or has_display() else "demo.mp4")
    cache = Path(args.cache) if args.cache else cache_dir()
    policy = ZeroPolicy() if args.policy == "zero" else TrackerPolicy.load(packaged_or_path(args.policy or CONTROLLER_POLICY))
    generator = controller_generator(cache, default_style_model() if args.style else None)
    style = args.style
    if style and style != "random" and (Path(style).exists() or "@" in style):
        style = load_motion_or_window(style, cache)
    notice("planning the first stretch of motion ...")
    controller = Controller(
        generator,
        policy,
        goals=args.goal or ([] if args.random_goals else DEFAULT_GOALS),
        style=style,
        seed=args.seed,
        duration=args.duration,
        goal_feed=RandomGoals(args.seed) if args.random_goals else None,
        config=ControllerConfig(reset_on_fall=args.reset_on_fall, **({"rewind_seconds": 0.0} if args.no_rewind else {})),
    )
    if video:
        if not args.video:
            notice(f"no display: the run goes to {video} (--headless or --json for the summary only)")
        summary = record_video(controller, video, args.duration, VideoSettings(camera=args.camera))
    elif args.headless or not has_display():
        summary = controller.run(args.duration, show_progress=True)
    else:
        summary = run_viewer(controller, args.duration)
    text = json.dumps(summary, indent=1)
    if args.json and args.json != "-":
        Path(args.json).write_text(text)
    print(text)
    return 0


def _run_model(run: Path, checkpoint: str | None) -> tuple[Path, Path]:
    """A training run's model and its statistics: ``best`` (the evaluation's best), ``latest`` (the newest
    checkpoint) or ``final`` (saved when training ended); None: the best, or the final one without it."""
    from hsn_sim.rl.train import latest_checkpoint, saved_config

    best = (run / "best_model.zip", run / "best_vecnormalize.pkl")
    final = (run / f"{saved_config(run).run_prefix}.zip", run / "vecnormalize.pkl")
    if checkpoint is None:
        checkpoint = "best" if all(p.is_file() for p in best) else "final"
    if checkpoint == "latest":
        return latest_checkpoint(run)[:2]
    chosen = best if checkpoint == "best" else final
    missing = [p.name for p in chosen if not p.is_file()]
    if missing:
        has = sorted(p.name for p in run.iterdir()) if run.is_dir() else []
        raise FileNotFoundError(f"{run}: no {checkpoint} model ({', '.join(missing)} missing); the run holds: {', '.join(has)}")
    return chosen


def _policy_folder(path: str) -> Path:
    """A policy folder (a packaged one by name), or a training run (its model is exported into <run>/policy first)."""
    import yaml

    from hsn_sim.paths import packaged_or_path
    from hsn_sim.rl.policy import export_policy

    folder = packaged_or_path(path)
    if (folder / "policy.json").is_file():
        return folder
    if (folder / "config.yml").is_file():
        config = yaml.safe_load((folder / "config.yml").read_text())
        model, stats = _run_model(folder, None)
        return export_policy(model, stats, folder / "policy", config)
    raise FileNotFoundError(f"{path}: neither a policy folder (policy.json) nor a training run (config.yml)")


def _evaluation_library(specs: list[str], groups: list[str] | None, log_folder: Path, cache: Path):
    """The references of ``hsn-sim eval tracker --motions``: a tracker set of the cache ('held_out', the
    default, or 'validation', every clip, optionally of ``groups``), 'locomotion', a library .npz, or motion
    files and folders in any format the importer reads."""
    from hsn_sim.envs.library import MotionLibrary
    from hsn_sim.rl.libraries import TRACKER_SETS, build_tracker_library

    if len(specs) == 1 and specs[0] in TRACKER_SETS:
        name = f"eval_{specs[0]}" + ("_" + "_".join(groups) if groups else "") + ".npz"
        out = log_folder / "libraries" / name
        if not out.is_file():
            build_tracker_library(cache, specs[0], out, groups=tuple(groups) if groups else None)
        return MotionLibrary.load(out)
    if len(specs) == 1 and (specs[0] == "locomotion" or specs[0].endswith(".npz") and Path(specs[0]).is_file()):
        return MotionLibrary.load(_library_path(specs[0], "held_out", log_folder, cache))
    from hsn_sim.io.load import load_motion

    files = []
    for spec in specs:
        path = Path(spec)
        if path.is_dir():
            files += sorted(p for p in path.rglob("*") if p.is_file())
        elif path.is_file():
            files.append(path)
        else:
            raise FileNotFoundError(f"{spec}: no such motion file, folder or library")
    motions, refused = [], []
    for f in files:
        try:
            motions.append(load_motion(f))
        except Exception as exc:  # any reader's error: the file is listed, the others go on
            refused.append(f"{f}: {exc}")
    for line in refused:
        print(f"skipped {line}", file=sys.stderr)
    if not motions:
        raise ValueError(f"no readable motion among {len(files)} file(s)")
    return MotionLibrary.from_motions(motions, show_progress=True)


def _clip_labels(cache: Path) -> dict[str, tuple[str | None, str | None]]:
    from hsn_sim.data.dataset import Dataset, list_imports

    if not list_imports(cache):
        return {}
    return {c.id: (c.content, c.style) for c in Dataset.load(cache).clips}


def cmd_eval_tracker(args) -> int:
    import json

    from hsn_sim.rl.evaluate import evaluate_tracker
    from hsn_sim.rl.policy import TrackerPolicy

    policy = TrackerPolicy.load(_policy_folder(args.policy))
    cache = Path(args.cache) if args.cache else cache_dir()
    library = _evaluation_library(args.motions, args.groups, Path(args.log_folder), cache)
    if args.max_clips:
        library = library.subset(args.max_clips, seed=args.seed)
    report = evaluate_tracker(policy, library, max_seconds=args.max_seconds, videos=args.videos, labels=_clip_labels(cache))
    text = json.dumps({k: v for k, v in report.items() if k != "per_clip"}, indent=1)
    print(text)
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1))
    return 0


def cmd_export_tracker(args) -> int:

    from hsn_sim.rl.policy import export_onnx
    from hsn_sim.rl.train import export_run

    run = Path(args.run)
    if not (run / "config.yml").is_file():
        raise FileNotFoundError(f"{run}: not a training run (no config.yml)")
    model, stats = _run_model(run, args.checkpoint)
    out = export_run(run, Path(args.output), (model, stats))
    print(f"exported {model} to {out}")
    if args.onnx:
        print(f"ONNX graph (observation normalisation and policy): {export_onnx(out)}")
    return 0


def _add_motion_source_args(p) -> None:
    p.add_argument(
        "--source", default="auto", choices=["auto", "bandai", "cmu", "deepmimic"], help="skeleton family (default: recognised)"
    )
    p.add_argument("--joint-map", help="JSON joint map for a skeleton without a built-in map")
    p.add_argument("--character", help="DeepMimic character file (humanoid3d*.txt or pybullet's humanoid.urdf)")
    p.add_argument("--fps", type=float, help="frame rate of the source, overriding its header")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hsn-sim", description="Hierarchical style-based motion synthesis in MuJoCo physics.")
    parser.add_argument("--version", action="version", version=f"hsn_sim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    data = sub.add_parser("data", help="motion-capture data: import, info, download, preview").add_subparsers(
        dest="data_command", required=True
    )
    p = data.add_parser("import", help="import a folder, file or archive of motion capture into the cache")
    p.add_argument("path", nargs="?", help=f"folder, file, .zip or .tar.* archive (default: ${DATA_ENV} or the user data folder)")
    _add_motion_source_args(p)
    p.add_argument("--name", help="name of the import in the cache (default: the folder or archive name)")
    p.add_argument("--cache", help=f"cache folder (default: ${CACHE_ENV} or the user cache folder)")
    p.add_argument("--workers", type=int, help="parallel parsing processes (default: 2)")
    p.add_argument("-v", "--verbose", action="store_true", help="list every non-motion file and how it was used")
    p.set_defaults(func=cmd_data_import)

    p = data.add_parser("info", help="what is in the cache")
    p.add_argument("--cache", help=f"cache folder (default: ${CACHE_ENV} or the user cache folder)")
    p.set_defaults(func=cmd_data_info)

    p = data.add_parser("download", help="download a public dataset (resumable, checked)")
    p.add_argument("dataset", choices=["bandai", "cmu"])
    p.add_argument("--url", help="download this URL instead of the known location")
    p.add_argument("--sha256", help="expected SHA-256 of the file given by --url")
    p.add_argument("--dest", help=f"folder to write to (default: ${DATA_ENV}/<dataset>)")
    p.set_defaults(func=cmd_data_download)

    p = data.add_parser("joints", help="the joint map a motion file gets: built-in, or found from its joint names")
    p.add_argument("file")
    _add_motion_source_args(p)
    p.set_defaults(func=cmd_data_joints)

    p = data.add_parser("preview", help="stick-figure strip of a motion file as a PNG")
    p.add_argument("file")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--frames", type=int, default=8)
    _add_motion_source_args(p)
    p.set_defaults(func=cmd_data_preview)

    p = sub.add_parser("play", help="play a motion on the humanoid (viewer, or --video to render an mp4)")
    p.add_argument("file", help="Motion or ReferenceTrajectory (.npz), BVH, AMC or DeepMimic clip")
    p.add_argument("--video", help="render offscreen to this mp4 instead of opening the viewer")
    p.add_argument(
        "--ghost", default="over", choices=["none", "over", "beside"], help="draw the source joints as a skeleton (default: over)"
    )
    p.add_argument("--camera", default="track", help="track (follows the pelvis) or fixed")
    p.add_argument("--size", default="640x480", help="video size WxH, multiples of 16")
    p.add_argument("--quality", default="fast", choices=["fast", "high"], help="high: shadows, reflections, anti-aliasing (slow)")
    p.add_argument("--once", action="store_true", help="viewer: stop at the end instead of looping")
    p.add_argument("--save-reference", help="also save the retargeted ReferenceTrajectory (.npz)")
    _add_motion_source_args(p)
    p.set_defaults(func=cmd_play)

    train = sub.add_parser("train", help="train models").add_subparsers(dest="train_command", required=True)
    p = train.add_parser("tracker", help="PPO tracker on hsn_sim/Track-v1 (stable-baselines3)")
    p.add_argument("--env", default="v1", choices=["v1", "v0"], help="Track-v1 (batched, default) or the older Track-v0")
    p.add_argument(
        "--motions",
        help="motion library .npz or motion file; 'all' (Track-v1's default: every clip of the cache's training set, "
        "and standing) or 'locomotion' (Track-v0's default: the training split's walks, runs and turns)",
    )
    p.add_argument(
        "--eval-motions", help="library to validate on: 'all' is the validation set (Track-v0: 'locomotion', held-out clips)"
    )
    p.add_argument("--timesteps", type=int, help="total env steps (default 2,000,000; a resumed run keeps its config.yml's)")
    p.add_argument("--n-envs", type=int, help="environments (Track-v1: stepped together in one process, default 64; v0: 2)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--resume",
        help="run folder to continue from its newest checkpoint, or an exported policy (a milestone in policies/) to "
        "continue in a new run folder",
    )
    p.add_argument(
        "--log-folder",
        help="runs go to LOG_FOLDER/ppo/Track-vN_M (default: $HSN_SIM_RUNS or ./runs; keep it outside the work tree)",
    )
    p.add_argument("--cache", help=f"dataset cache (default: ${CACHE_ENV} or the user cache folder)")
    p.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    p.add_argument(
        "--learning-rate", type=float, help="PPO's initial learning rate, decaying linearly (default: TrackerConfig's)"
    )
    p.add_argument("--phase", action="store_true", help="DeepMimic's one-clip mode: the clip's phase is observed")
    p.add_argument(
        "--far-frames",
        type=_offsets,
        default=[],
        help="farther reference frames observed besides the next two, e.g. 10,20 (with --init-from a policy without "
        "them: its observation is widened, the new inputs starting at zero weight)",
    )
    p.add_argument(
        "--controller-envs",
        type=int,
        default=0,
        help="how many of the environments run the controller's loop (hsn_sim/ControlTrack-v0: random goal scenarios, "
        "the reference planned live from the cache's walks); the evaluation then runs there",
    )
    p.add_argument("--init-from", help="exported policy folder to start from (fine-tuning; a new run with its own step count)")
    p.add_argument(
        "--ray",
        metavar="ADDRESS",
        help="collect rollouts on a Ray cluster (host:port of its head, or 'local' for one on this machine; "
        'needs pip install -e ".[ray]"): --ray-workers actors of --n-envs environments each, one core each',
    )
    p.add_argument("--ray-workers", type=int, help="with --ray: how many workers (default 1)")
    p.set_defaults(func=cmd_train_tracker)

    p = train.add_parser("style", help="the short-range content/style model on the cache's training windows")
    p.add_argument("--data", help=f"dataset cache (default: ${CACHE_ENV} or the user cache folder)")
    p.add_argument("--epochs", type=int, default=15)
    p.add_argument("--fraction", type=float, default=1.0, help="share of the training files to use (0.1 .. 1.0)")
    p.add_argument("--no-transfer-loss", action="store_true", help="ablation: train without L_trn")
    p.add_argument(
        "--content-route",
        choices=["ground", "full"],
        help="route channels in the content code: the root's ground path (default) or all of it (the paper's reading)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    p.add_argument("--resume", help="run folder to continue from its last epoch")
    p.add_argument("--log-folder", default="runs", help="runs go to LOG_FOLDER/style/run_N")
    p.set_defaults(func=cmd_train_style)

    p = train.add_parser("interp", help="the transition interpolator on the cache's training clips")
    p.add_argument("--data", help=f"dataset cache (default: ${CACHE_ENV} or the user cache folder)")
    p.add_argument("--epochs", type=int, default=12)
    p.add_argument("--parameterisation", default="bones", choices=["bones", "positions"], help="positions: the ablation")
    p.add_argument("--frames", type=int, default=40, help="transition length N (frames, both end states included)")
    p.add_argument("--no-adversarial", action="store_true", help="ablation: train with L_pos only")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    p.add_argument("--resume", help="run folder to continue from its last epoch")
    p.add_argument("--log-folder", default="runs", help="runs go to LOG_FOLDER/interp/run_N")
    p.set_defaults(func=cmd_train_interp)

    p = sub.add_parser("generate", help="long motion through ground goals or random sub-goals (the full generator)")
    p.add_argument("--goal", type=_goal, action="append", help="X,Y ground goal in metres; repeat for several")
    p.add_argument("--segments", type=int, help="number of random sub-goals (the paper's L) when no goal is given")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--style", help="motion file, window id, style label of the bank or 'random' (default: none)")
    p.add_argument("--start", help="start state: the last frames of a motion file or window id")
    p.add_argument("--end", help="end state: the first frames of a motion file or window id")
    p.add_argument("-o", "--output", required=True, help="output Motion (.npz)")
    p.add_argument("--bvh", help="also write a BVH")
    p.add_argument("--video", help="also render the result on the humanoid (mp4)")
    p.add_argument("--bank-split", default="train", help="memory bank: the cache's windows of this split")
    p.add_argument("--style-model", help="default: policies/style/model.pt")
    p.add_argument("--interp-model", help="default: policies/interp/model.pt")
    p.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    p.add_argument("--cache")
    p.set_defaults(func=cmd_generate)

    p = sub.add_parser("demo", help="the real-time controller: a simulated humanoid walking to goals")
    p.add_argument("--goal", type=_goal, action="append", help="X,Y ground goal in metres; repeat (default: a built-in scenario)")
    p.add_argument("--style", help="motion file, window id, style label or 'random' (default: none)")
    p.add_argument(
        "--random-goals", action="store_true", help="goals keep coming (2-6 m apart, within 15 m of the start) for --duration"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=30.0, help="seconds of simulated time")
    p.add_argument("--video", help="render to this mp4 (default with neither a display, --json nor --headless: demo.mp4)")
    p.add_argument("--headless", action="store_true", help="neither viewer nor video: just the JSON summary")
    p.add_argument("--json", help="also write the summary to this file ('-': stdout only)")
    p.add_argument(
        "--policy",
        help=f"tracker policy folder or packaged name (default: {CONTROLLER_POLICY}), or 'zero' for PD on the reference",
    )
    p.add_argument("--camera", default="track", help="track or fixed")
    p.add_argument("--reset-on-fall", action="store_true", help="put a fallen character back onto the reference")
    p.add_argument(
        "--no-rewind", action="store_true", help="keep every fall instead of rewinding and replanning (see hsn_sim.controller)"
    )
    p.add_argument("--cache")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("style", help="style transfer: the content of one motion in the style of another")
    p.add_argument("--content", required=True, help="motion file or window id CLIP@START:STOP")
    p.add_argument("--style", required=True, help="motion file or window id CLIP@START:STOP")
    p.add_argument("-o", "--output", required=True, help="output Motion (.npz)")
    p.add_argument("--model", help="style model (default: the pretrained one in policies/style)")
    p.add_argument("--seed", type=int, help="picks the stretch of a style clip longer than the content")
    p.add_argument("--bvh", help="also write a BVH")
    p.add_argument("--video", help="also render the result on the humanoid (mp4)")
    p.add_argument("--cache", help="dataset cache for window ids")
    p.set_defaults(func=cmd_style)

    evaluate = sub.add_parser("eval", help="evaluate models").add_subparsers(dest="eval_command", required=True)
    p = evaluate.add_parser("tracker", help="success rate and errors of a tracker on references")
    p.add_argument("policy", help="policy folder, packaged policy by name (policies/tracker, tracker) or a training run folder")
    p.add_argument(
        "--motions",
        nargs="+",
        default=["held_out"],
        help="'held_out' (every clip of the cache's D_R, the default), 'validation', 'locomotion' (60 held-out "
        "walks, runs and turns), a library .npz, or motion files and folders (any format 'data import' reads)",
    )
    p.add_argument("--groups", type=_names, help="with held_out/validation: only these groups, e.g. bandai-namco")
    p.add_argument("--max-clips", type=int, help="evaluate on this many clips drawn at random across the library")
    p.add_argument("--seed", type=int, default=0, help="the draw of --max-clips")
    p.add_argument("--json", help="write the full report (per clip) to this file")
    p.add_argument("--videos", help="folder for videos of the best and the worst episode")
    p.add_argument("--max-seconds", type=float, default=10.0, help="episode length limit (0: each reference to its end)")
    p.add_argument("--log-folder", default="runs", help="where evaluation libraries are built and kept")
    p.add_argument("--cache")
    p.set_defaults(func=cmd_eval_tracker)

    p = evaluate.add_parser("style", help="style model(s) on the held-out windows: reconstruction, transfer, diversity")
    p.add_argument("models", nargs="+", help="style model files (model.pt); the same classifiers judge them all")
    p.add_argument("--pairs", type=int, default=300, help="transfer pairs of held-out windows")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", help="write the reports to this file")
    p.add_argument("--plot", help="PNG of one style-feature dimension (the paper's Fig. 4b) for the given models")
    p.add_argument("--plot-names", help="comma-separated legend names of the models")
    p.add_argument("--cache")
    p.set_defaults(func=cmd_eval_style)

    p = evaluate.add_parser("interp", help="transitions on held-out gaps against interpolation baselines; full sequences")
    p.add_argument("model", help="interpolation model (model.pt)")
    p.add_argument("--ablation", help="the positions-only ablation model, to compare")
    p.add_argument("--max-clips", type=int, default=2000)
    p.add_argument("--sequences", type=int, default=0, help="also generate this many conditions x 20 full sequences")
    p.add_argument("--style-model", help="for --sequences (default: policies/style/model.pt)")
    p.add_argument("--json")
    p.add_argument("--plot-errors", help="PNG of the error per transition frame (the paper's Fig. 6a)")
    p.add_argument("--plot-foot", help="PNG of the right foot's height for rotated end states (the paper's Fig. 6b)")
    p.add_argument("--cache")
    p.set_defaults(func=cmd_eval_interp)

    export = sub.add_parser("export", help="export trained models").add_subparsers(dest="export_command", required=True)
    p = export.add_parser("tracker", help="copy a run's model and statistics into a self-describing policy folder")
    p.add_argument("run")
    p.add_argument("-o", "--output", required=True)
    p.add_argument(
        "--checkpoint",
        choices=["best", "latest", "final"],
        help="best: the evaluation's best; latest: the newest checkpoint; final: the model saved when training ended "
        "(default: best, or final when the run has no best model)",
    )
    p.add_argument(
        "--onnx", action="store_true", help="also write policy.onnx: observation normalisation and policy in one graph"
    )
    p.set_defaults(func=cmd_export_tracker)
    return parser


def _negative_goals(argv: list[str]) -> list[str]:
    """``--goal -2,3`` as typed: argparse takes a value that starts with '-' for an option unless it is one number."""
    out: list[str] = []
    for token in argv:
        if out and out[-1] == "--goal" and re.match(r"-[\d.]", token):
            out[-1] = f"--goal={token}"
        else:
            out.append(token)
    return out


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(_negative_goals(sys.argv[1:] if argv is None else argv))
    try:
        return args.func(args)
    except (ValueError, KeyError, OSError, RuntimeError, ImportError) as exc:  # ImportError: an optional extra missing
        message = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"hsn-sim: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hsn-sim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
