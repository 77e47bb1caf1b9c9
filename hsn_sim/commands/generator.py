"""The generator's commands: ``hsn-sim train style|interp``, ``generate``, ``style`` and ``eval style|interp``."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from hsn_sim.commands.common import check_device, goal_arg, load_motion_or_window
from hsn_sim.paths import CACHE_ENV, cache_dir


def cmd_train_style(args) -> int:
    check_device(args.device)
    from hsn_sim.generator.style import StyleNetConfig
    from hsn_sim.generator.train_style import StyleTrainConfig, train_style

    config = StyleTrainConfig(
        cache=str(Path(args.data) if args.data else cache_dir()),
        epochs=args.epochs,
        fraction=args.fraction,
        learning_rate=args.learning_rate,
        lr_decay=args.lr_decay,
        transfer_loss=not args.no_transfer_loss,
        foot_weight=args.foot_weight,
        mode_seeking_weight=args.mode_seeking_weight,
        mode_seeking_bound=args.mode_seeking_bound,
        mode_seeking_space=args.mode_seeking_space,
        style_regression_weight=args.style_regression_weight,
        bone_weight=args.bone_weight,
        snapshot_every=args.snapshot_every,
        content_adversary=args.content_adversary,
        style_adversary=args.style_adversary,
        discriminator_weight=args.discriminator_weight,
        discriminator_labels=args.discriminator_labels,
        init_model=args.init_model,
        ema_decay=args.ema_decay,
        seed=args.seed,
        device=args.device,
        log_folder=args.log_folder,
    )
    given = {
        "content_route": args.content_route,
        "style_pool": args.style_pool,
        "content_pool": args.content_pool,
        "output_smoothing": args.output_smoothing,
        "style_modulation": args.style_modulation,
        "content_norm": args.content_norm,
        "ground_output": args.ground_output,
    }
    net_config = StyleNetConfig(**{k: v for k, v in given.items() if v is not None})
    run = train_style(config, resume=args.resume, net_config=net_config)
    print(f"run folder: {run}; model: {run / 'model.pt'}")
    return 0


def cmd_train_interp(args) -> int:
    check_device(args.device)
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


def cmd_generate(args) -> int:
    import torch

    from hsn_sim.generator.hierarchical import HierarchicalGenerator
    from hsn_sim.generator.interp import InterpModel, default_interp_model
    from hsn_sim.generator.search import cache_bank
    from hsn_sim.generator.style import StyleModel, default_style_model

    torch.set_num_threads(1)
    if not args.goal and args.segments is None:
        raise ValueError("give --goal X,Y (one or more) or --segments L")
    if args.goal:
        from hsn_sim.controller import check_goal_list

        check_goal_list(np.zeros(2), np.array(args.goal), None)  # the demo's rule: each goal within reach of the last
    check_device(args.device)
    cache = Path(args.cache) if args.cache else cache_dir()
    bank = cache_bank(cache, args.bank_split)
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


def _training_run_options(p, kind: str) -> None:
    """The options every generator training takes: seed, device, resuming and where its runs go."""
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    p.add_argument("--resume", help="run folder to continue from its last epoch")
    p.add_argument("--log-folder", default="runs", help=f"runs go to LOG_FOLDER/{kind}/run_N")


def add_parsers(sub, train, evaluate) -> None:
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
    p.add_argument(
        "--style-pool",
        choices=["mean", "frame"],
        help="style code the decoder reads: the clip's mean (default) or each frame's (the paper's)",
    )
    p.add_argument(
        "--content-pool", type=int, help="frames per block of the pooled content code (default 4; 1: per frame, the paper's)"
    )
    p.add_argument(
        "--output-smoothing",
        type=float,
        help="frames (Gaussian sigma) of the decoder's output low-pass (default 1; 0: none, the paper's)",
    )
    p.add_argument(
        "--foot-weight", type=float, default=0.0, help="weight of the foot-contact term L_foot (0: the paper's losses)"
    )
    p.add_argument(
        "--mode-seeking-weight",
        type=float,
        default=0.0,
        help="weight of the mode-seeking term L_ms between transfers of one content in two styles (0: none)",
    )
    p.add_argument(
        "--mode-seeking-bound",
        type=float,
        default=None,
        help="clip L_ms's ratio of output to style-code distance at this value, where its pull stops (default: not clipped)",
    )
    p.add_argument(
        "--mode-seeking-space",
        choices=["features", "positions", "posture", "style"],
        default="features",
        help="what L_ms compares of the two outputs: normalised features (default), root-relative joint positions "
        "(tenths of a metre), their mean and spread over the clip, or the outputs' mean style codes read by the fixed "
        "style encoder",
    )
    p.add_argument(
        "--style-regression-weight",
        type=float,
        default=0.0,
        help="weight of L_sr: the transfer output's mean style code (fixed style encoder) against its source's (0: none)",
    )
    p.add_argument(
        "--bone-weight",
        type=float,
        default=0.0,
        help="weight of L_bone: the outputs' bone lengths against the canonical skeleton's, in tenths of a metre (0: none)",
    )
    p.add_argument("--learning-rate", type=float, default=5e-4)
    p.add_argument("--lr-decay", type=float, default=0.97, help="learning rate factor per epoch")
    p.add_argument("--snapshot-every", type=int, default=0, help="keep the model as epoch_N.pt every N epochs")
    p.add_argument(
        "--style-modulation",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="the clip's mean style code also scales and shifts the decoder's layers (default: no, the paper's)",
    )
    p.add_argument(
        "--ground-output",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="the trained model's transfer() stands its output on the content's ground height (default: no; training is unchanged)",
    )
    p.add_argument(
        "--content-norm",
        choices=["instance", "none"],
        help="the content code's normalisation over time: instance (default) or none (its means and spreads kept)",
    )
    p.add_argument(
        "--content-adversary",
        type=float,
        default=0.0,
        help="gradient-reversal weight of a style adversary on the content code (uses D_T style labels; 0: none)",
    )
    p.add_argument(
        "--style-adversary",
        type=float,
        default=0.0,
        help="gradient-reversal weight of a content adversary on the style code (uses D_T content labels; 0: none)",
    )
    p.add_argument(
        "--discriminator-weight",
        type=float,
        default=0.0,
        help="weight of a style-label-conditioned real/fake discriminator on transfer outputs (D_T labels; 0: none)",
    )
    p.add_argument(
        "--discriminator-labels",
        choices=["style", "style-content", "style+content"],
        default="style",
        help="the discriminator's outputs: one per style (default), per style and content pair, or per style and per content",
    )
    p.add_argument("--init-model", help="start from this style model's weights and feature statistics")
    p.add_argument(
        "--ema-decay",
        type=float,
        default=0.0,
        help="save a moving average of the weights, this decay per step (e.g. 0.995; default 0: the last step's)",
    )
    _training_run_options(p, "style")
    p.set_defaults(func=cmd_train_style)

    p = train.add_parser("interp", help="the transition interpolator on the cache's training clips")
    p.add_argument("--data", help=f"dataset cache (default: ${CACHE_ENV} or the user cache folder)")
    p.add_argument("--epochs", type=int, default=12)
    p.add_argument("--parameterisation", default="bones", choices=["bones", "positions"], help="positions: the ablation")
    p.add_argument("--frames", type=int, default=40, help="transition length N (frames, both end states included)")
    p.add_argument("--no-adversarial", action="store_true", help="ablation: train with L_pos only")
    _training_run_options(p, "interp")
    p.set_defaults(func=cmd_train_interp)

    p = sub.add_parser("generate", help="long motion through ground goals or random sub-goals (the full generator)")
    p.add_argument("--goal", type=goal_arg, action="append", help="X,Y ground goal in metres; repeat for several")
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
