"""``hsn-sim train tracker``, ``hsn-sim eval tracker`` and ``hsn-sim export tracker``: the motion libraries,
policies and training runs a command names, and the commands themselves."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from hsn_sim.commands.common import names_arg, offsets_arg, widths_arg
from hsn_sim.controller.setup import excluded_styles_arg
from hsn_sim.paths import CACHE_ENV, cache_dir


def _cached_library(log_folder: Path, stem: str) -> Path:
    """Where a library built from the cache (or a motion file) is kept under ``log_folder``; the IK's version is in
    its name, so that a library retargeted by an earlier IK is rebuilt rather than reused."""
    from hsn_sim.sim.ik import RETARGET_VERSION

    return log_folder / "libraries" / f"{stem}_ik{RETARGET_VERSION}.npz"


def _library_path(spec: str, split: str, log_folder: Path, cache: Path) -> str:
    """A MotionLibrary file: given as a path, built from any motion file (one clip, e.g. for DeepMimic's
    one-clip mode), built from the cache's locomotion clips ('locomotion', Track-v0's), or from every
    clip of the cache's tracker set ('all': train, validation or held_out, :mod:`hsn_sim.rl.libraries`)."""
    from hsn_sim.data.dataset import LOCOMOTION
    from hsn_sim.rl.train import build_library

    if spec == "all":
        from hsn_sim.rl.libraries import build_tracker_library

        which = {"held_out": "validation"}.get(split, split)
        out = _cached_library(log_folder, f"all_{which}")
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

        out = _cached_library(log_folder, f"{path.stem}_library")
        out.parent.mkdir(parents=True, exist_ok=True)
        MotionLibrary.from_motions([load_motion(path)]).save(out)
        return str(out)
    out = _cached_library(log_folder, f"locomotion_{split}")
    if not out.is_file():
        out.parent.mkdir(parents=True, exist_ok=True)
        build_library(cache, LOCOMOTION, split, out, max_clips=None if split == "train" else 60)
    return str(out)


def _task_overrides(path: str) -> dict:
    """The settings of a ``--task`` file: YAML, a part of the task's tree (``TrackingConfig.to_dict``)."""
    import yaml

    try:
        overrides = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as e:
        raise ValueError(f"--task {path}: {e}") from None
    if not isinstance(overrides, dict):
        raise ValueError(f"--task {path}: expected a mapping of settings such as 'reward: {{terms: [...]}}'")
    return overrides


def _resumed_task(saved: dict, overrides: dict, path: str):
    """The run's task before and after ``overrides`` (two ``TrackingConfig``); the observation must stay
    (the policy's inputs)."""
    from hsn_sim.envs.tracking import TrackingConfig

    before = TrackingConfig.from_dict(saved)
    after = before.merged(overrides, where=f"--task {path}")
    if after.observation != before.observation:
        raise ValueError(f"--task {path}: a resumed run keeps its observation (the policy's inputs); start a new run")
    return before, after


def _change_run_settings(run: Path, args, log_folder: Path, cache: Path) -> None:
    """A resumed run continues on other libraries, at another learning rate, with other task settings
    (``--task``) or on another Ray cluster (config.yml updated; the change logged in changes.log)."""
    import time

    import yaml

    saved = yaml.safe_load((run / "config.yml").read_text())
    changed = {}
    if args.task:
        from hsn_sim.rl.train import rescale_checkpoint

        before, after = _resumed_task(saved["task"], _task_overrides(args.task), args.task)
        changed["task"], differences = after.to_dict(), before.differences(after)
        if (rescaled := rescale_checkpoint(run, before.action, after.action)) is not None:
            differences.append(f"{rescaled.name}: action head rescaled to the new action scales")
    if args.motions:
        changed["motions"] = _library_path(args.motions, "train", log_folder, cache)
    if args.eval_motions:
        changed["eval_motions"] = _library_path(args.eval_motions, "held_out", log_folder, cache)
    if args.learning_rate:
        changed["learning_rate"] = args.learning_rate
    if args.threads:
        changed["threads"] = args.threads
    if args.ray:
        changed.update(ray=args.ray, **({"ray_workers": args.ray_workers} if args.ray_workers else {}))
    if args.controller_envs is not None:
        changed["controller_envs"] = args.controller_envs
        changed["controller_cache"] = str(cache)  # this machine's (an exported milestone keeps only its name)
    if args.controller_exclude_styles is not None:
        changed["controller_excluded_styles"] = list(args.controller_exclude_styles)
    if args.controller_style is not None:
        changed["controller_style"] = args.controller_style or None  # '': plans without the style model
    if args.controller_packaged_envs is not None:
        changed["controller_packaged_envs"] = args.controller_packaged_envs
    (run / "config.yml").write_text(yaml.safe_dump({**saved, **changed}, sort_keys=False))
    logged = {**changed, **({"task": differences} if args.task else {})}
    with open(run / "changes.log", "a") as f:
        f.write(f"{time.strftime('%Y-%m-%d %H:%M:%S')} {logged}\n")


ROLLOUT_SAMPLES = 4096  # Track-v1: samples per PPO rollout whatever --n-envs (TrackerConfig's 64 envs x 64 steps)


def cmd_train_tracker(args) -> int:
    from hsn_sim.rl.train import ENV_ID, V0_ENV_ID, TrackerConfig, default_log_folder, train_tracker

    log_folder = Path(args.log_folder or default_log_folder())
    cache = Path(args.cache) if args.cache else cache_dir()
    v1 = args.env == "v1"
    if args.ray_workers and not args.ray:
        raise ValueError("--ray-workers needs --ray ADDRESS (or --ray local)")
    if args.net_arch and args.resume:
        raise ValueError("--net-arch: a run keeps its network; start a new run from its policy with --init-from and --net-arch")
    motions = args.motions or ("all" if v1 else "locomotion")
    eval_motions = args.eval_motions or motions
    config = TrackerConfig(
        motions=_library_path(motions, "train", log_folder, cache) if not args.resume else "",
        eval_motions=_library_path(eval_motions, "held_out", log_folder, cache) if not args.resume else None,
        env_id=ENV_ID if v1 else V0_ENV_ID,
        **({"timesteps": args.timesteps} if args.timesteps else {}),
        **({"n_envs": args.n_envs} if args.n_envs else {} if v1 else {"n_envs": 2}),
        **({"n_steps": max(ROLLOUT_SAMPLES // args.n_envs, 8)} if v1 and args.n_envs else {}),
        **({} if v1 else {"n_steps": 2048, "batch_size": 512, "n_epochs": 5, "gamma": 0.95, "learning_rate": 5e-5}),
        seed=args.seed,
        **({"threads": args.threads} if args.threads else {}),
        log_folder=str(log_folder),
        device=args.device,
        **({} if v1 else {"phase_obs": args.phase, "far_frames": args.far_frames}),  # Track-v1's: in its task, below
        **({"learning_rate": args.learning_rate} if args.learning_rate else {}),
        controller_envs=args.controller_envs or 0,
        controller_cache=str(cache),
        **(
            {} if args.controller_exclude_styles is None else {"controller_excluded_styles": list(args.controller_exclude_styles)}
        ),
        controller_style=None if args.resume else args.controller_style or None,  # a resume's: _change_run_settings
        controller_packaged_envs=0 if args.resume else args.controller_packaged_envs or 0,
        init_from=args.init_from,
        **({"net_arch": args.net_arch} if args.net_arch else {}),
        **({"ray": args.ray, "ray_workers": args.ray_workers or 1} if args.ray else {}),
    )
    if v1 and (args.phase or args.far_frames):
        from hsn_sim.envs.tracking import TrackingConfig
        from hsn_sim.envs.tracking.config import ObservationConfig

        task = TrackingConfig.from_dict(config.task)
        config.task = task.replace(observation=ObservationConfig(far_frames=tuple(args.far_frames), phase=args.phase)).to_dict()
    if args.task and not args.resume:
        if not v1:
            raise ValueError("--task sets Track-v1's settings; Track-v0 has none to set")
        from hsn_sim.envs.tracking import TrackingConfig

        config.task = TrackingConfig.from_dict(config.task).merged(_task_overrides(args.task), f"--task {args.task}").to_dict()
    resume = args.resume
    if resume and (Path(resume) / "policy.json").is_file():  # an exported policy (a milestone): a new run from it
        from hsn_sim.rl.train import run_from_policy

        motions_path = _library_path(args.motions, "train", log_folder, cache) if args.motions else None
        eval_path = _library_path(args.eval_motions, "held_out", log_folder, cache) if args.eval_motions else None
        resume = str(run_from_policy(Path(resume), log_folder, motions_path, eval_path, str(cache)))
    changes = (args.motions, args.eval_motions, args.learning_rate, args.task, args.ray, args.threads)
    loop_changes = (args.controller_envs, args.controller_exclude_styles, args.controller_style, args.controller_packaged_envs)
    if resume and (any(changes) or any(c is not None for c in loop_changes)):
        _change_run_settings(Path(resume), args, log_folder, cache)
    run = train_tracker(config, resume=resume, timesteps=args.timesteps)
    print(f"run folder: {run}")
    return 0


def _run_model(run: Path, checkpoint: str | None) -> tuple[Path, Path]:
    """A training run's model and its statistics: ``best`` (the evaluation's best), ``latest`` (the newest
    checkpoint), ``final`` (saved when training ended) or a step count (that checkpoint); None: the best,
    or the final one without it."""
    from hsn_sim.rl.train import checkpoints, latest_checkpoint, saved_config

    best = (run / "best_model.zip", run / "best_vecnormalize.pkl")
    final = (run / f"{saved_config(run).run_prefix}.zip", run / "vecnormalize.pkl")
    if checkpoint is None:
        checkpoint = "best" if all(p.is_file() for p in best) else "final"
    if checkpoint == "latest":
        return latest_checkpoint(run)[:2]
    if checkpoint.isdigit():
        found = checkpoints(run)
        if int(checkpoint) not in found:
            have = ", ".join(f"{s:,}" for s in sorted(found)) or "none"
            raise FileNotFoundError(f"{run}: no checkpoint at {int(checkpoint):,} steps; it has checkpoints at: {have}")
        return found[int(checkpoint)]
    chosen = best if checkpoint == "best" else final
    missing = [p.name for p in chosen if not p.is_file()]
    if missing:
        has = sorted(p.name for p in run.iterdir()) if run.is_dir() else []
        raise FileNotFoundError(f"{run}: no {checkpoint} model ({', '.join(missing)} missing); the run holds: {', '.join(has)}")
    return chosen


def _checkpoint_arg(text: str) -> str:
    """``--checkpoint``: best, latest, final or a step count (digits; commas and underscores allowed)."""
    if text in ("best", "latest", "final"):
        return text
    digits = text.replace(",", "").replace("_", "")
    if digits.isdigit():
        return digits
    raise argparse.ArgumentTypeError(f"{text!r}: give best, latest, final or a checkpoint's step count, e.g. 34000000")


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
        out = _cached_library(log_folder, f"eval_{specs[0]}" + ("_" + "_".join(groups) if groups else ""))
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
    if args.match:
        library = library.matching(args.match)
    if args.max_clips:
        library = library.subset(args.max_clips, seed=args.seed)
    report = evaluate_tracker(
        policy,
        library,
        max_seconds=args.max_seconds,
        videos=args.videos,
        labels=_clip_labels(cache),
        save_folder=args.save_folder,
    )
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


def add_parsers(train, evaluate, export) -> None:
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
    p.add_argument(
        "--n-envs",
        type=int,
        help=f"environments (Track-v1: stepped together in one process, default 64, each rollout {ROLLOUT_SAMPLES:,} "
        "samples: n_steps = 4096 / N; v0: 2)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--threads",
        type=int,
        help="Track-v1: cores the run uses, its physics threads and torch's in PPO's updates (default 2; give two "
        "runs sharing 2 cores 1 each; with --resume the run goes on with that many)",
    )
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
        "--learning-rate",
        type=float,
        help="PPO's initial learning rate, decaying linearly (default: TrackerConfig's; with --resume the run "
        "goes on at this rate)",
    )
    p.add_argument(
        "--task",
        help="YAML file of Track-v1 settings to change (a part of policy.json's task tree, e.g. reward terms or "
        "termination distance); with --resume the run goes on with them (its observation cannot change)",
    )
    p.add_argument("--phase", action="store_true", help="DeepMimic's one-clip mode: the clip's phase is observed")
    p.add_argument(
        "--far-frames",
        type=offsets_arg,
        default=[],
        help="farther reference frames observed besides the next two, e.g. 10,20 (with --init-from a policy without "
        "them: its observation is widened, the new inputs starting at zero weight)",
    )
    p.add_argument(
        "--controller-envs",
        type=int,
        help="how many of the --n-envs environments run the controller's loop (hsn_sim/ControlTrack-v1 or -v0: random "
        "goal scenarios, the reference planned live from the cache's walks; Track-v0's evaluation then runs there); "
        "with --resume the run goes on with that many",
    )
    p.add_argument(
        "--controller-exclude-styles",
        type=excluded_styles_arg,
        help="with --controller-envs: comma-separated style label prefixes left out of the loop's memory bank, '' for "
        "none (default: none, every walking style)",
    )
    p.add_argument(
        "--controller-style",
        help="with --controller-envs (Track-v1): the loop's plans pass through the style model, in this style label or "
        "'random' as `hsn-sim demo --style` (with --resume, '' goes back to plans without it)",
    )
    p.add_argument(
        "--controller-packaged-envs",
        type=int,
        help="with --controller-envs (Track-v1): how many of them plan on the packaged walks, as the controller does with "
        "nothing imported (their stop goes into the model's keyframe), without a style",
    )
    p.add_argument("--init-from", help="exported policy folder to start from (fine-tuning; a new run with its own step count)")
    p.add_argument(
        "--net-arch",
        type=widths_arg,
        help="hidden layer widths of the policy and value networks, e.g. 1024,512 (default 512,256; a new run only: "
        "with --init-from a narrower policy is widened, acting as before until training uses the new units)",
    )
    p.add_argument(
        "--ray",
        metavar="ADDRESS",
        help="collect rollouts on a Ray cluster (host:port of its head, or 'local' for one on this machine; "
        'needs pip install -e ".[ray]"): --ray-workers actors of --n-envs environments each, one core each',
    )
    p.add_argument("--ray-workers", type=int, help="with --ray: how many workers (default 1)")
    p.set_defaults(func=cmd_train_tracker)

    p = evaluate.add_parser("tracker", help="success rate and errors of a tracker on references")
    p.add_argument("policy", help="policy folder, packaged policy by name (policies/tracker, tracker) or a training run folder")
    p.add_argument(
        "--motions",
        nargs="+",
        default=["held_out"],
        help="'held_out' (every clip of the cache's D_R, the default), 'validation', 'locomotion' (60 held-out "
        "walks, runs and turns), a library .npz, or motion files and folders (any format 'data import' reads)",
    )
    p.add_argument("--groups", type=names_arg, help="with held_out/validation: only these groups, e.g. bandai-namco")
    p.add_argument(
        "--match", nargs="+", metavar="TEXT", help="only the clips whose names contain one of these, e.g. _run_ musical"
    )
    p.add_argument("--max-clips", type=int, help="evaluate on this many clips drawn at random across the library (after --match)")
    p.add_argument("--seed", type=int, default=0, help="the draw of --max-clips")
    p.add_argument("--json", help="write the full report (per clip) to this file")
    p.add_argument("--videos", help="folder for videos of the best and the worst episode")
    p.add_argument("--save-folder", help="folder for a recording of every episode (.npz; hsn-sim play plays one)")
    p.add_argument("--max-seconds", type=float, default=10.0, help="episode length limit (0: each reference to its end)")
    p.add_argument("--log-folder", default="runs", help="where evaluation libraries are built and kept")
    p.add_argument("--cache")
    p.set_defaults(func=cmd_eval_tracker)

    p = export.add_parser("tracker", help="copy a run's model and statistics into a self-describing policy folder")
    p.add_argument("run")
    p.add_argument("-o", "--output", required=True)
    p.add_argument(
        "--checkpoint",
        type=_checkpoint_arg,
        help="best: the evaluation's best; latest: the newest checkpoint; final: the model saved when training ended; "
        "a step count, e.g. 34000000: that checkpoint (default: best, or final when the run has no best model)",
    )
    p.add_argument(
        "--onnx", action="store_true", help="also write policy.onnx: observation normalisation and policy in one graph"
    )
    p.set_defaults(func=cmd_export_tracker)
