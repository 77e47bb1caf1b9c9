"""``hsn-sim``: the command line. Each command parses its arguments and calls one library function."""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from hsn_sim import __version__
from hsn_sim.commands import demo, generator, tracker
from hsn_sim.commands.common import add_motion_source_args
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
        # clip paths start with the imported folder's name
        first = next((p for p in (root.parent / auto[0], root / auto[0]) if p.is_file()), Path(auto[0]))
        console.print(f"{len(auto)} files mapped from their joint names (no built-in map fits them)")
        if first.is_file():  # the table of the first (a file inside an archive: its command)
            from hsn_sim.automap import auto_joint_map, format_table
            from hsn_sim.io.load import read_source

            console.print(f"{first}: canonical joint <- source joint", markup=False)
            console.print(format_table(auto_joint_map(read_source(first))[1]), markup=False)
        else:
            console.print(f"the mapping chosen: hsn-sim data joints {first}")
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
    """What ``hsn-sim play`` shows, and its ghost: a recording of a simulation (the reference it tracked as the
    ghost), a saved ReferenceTrajectory, or any motion file retargeted with IK (its joint positions as the ghost)."""
    from hsn_sim.io.load import load_motion
    from hsn_sim.sim.recording import Recording, is_recording_file
    from hsn_sim.sim.reference import ReferenceTrajectory, is_reference_file

    if path.endswith(".npz") and is_recording_file(path):
        recording = Recording.load(path)
        return recording.simulated(), recording.reference_positions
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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hsn-sim", description="Hierarchical style-based motion synthesis in MuJoCo physics.")
    parser.add_argument("--version", action="version", version=f"hsn_sim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    data = sub.add_parser("data", help="motion-capture data: import, info, download, preview").add_subparsers(
        dest="data_command", required=True
    )
    p = data.add_parser("import", help="import a folder, file or archive of motion capture into the cache")
    p.add_argument("path", nargs="?", help=f"folder, file, .zip or .tar.* archive (default: ${DATA_ENV} or the user data folder)")
    add_motion_source_args(p)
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
    add_motion_source_args(p)
    p.set_defaults(func=cmd_data_joints)

    p = data.add_parser("preview", help="stick-figure strip of a motion file as a PNG")
    p.add_argument("file")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--frames", type=int, default=8)
    add_motion_source_args(p)
    p.set_defaults(func=cmd_data_preview)

    p = sub.add_parser("play", help="play a motion on the humanoid (viewer, or --video to render an mp4)")
    p.add_argument(
        "file", help="Motion, ReferenceTrajectory or recording of a simulation (.npz; demo --save), BVH, AMC or DeepMimic clip"
    )
    p.add_argument("--video", help="render offscreen to this mp4 instead of opening the viewer")
    p.add_argument(
        "--ghost",
        default="over",
        choices=["none", "over", "beside"],
        help="draw the source joints (of a recording: the reference tracked) as a skeleton (default: over)",
    )
    p.add_argument("--camera", default="track", help="track (follows the pelvis) or fixed")
    p.add_argument("--size", default="640x480", help="video size WxH, multiples of 16")
    p.add_argument("--quality", default="fast", choices=["fast", "high"], help="high: shadows, reflections, anti-aliasing (slow)")
    p.add_argument("--once", action="store_true", help="viewer: stop at the end instead of looping")
    p.add_argument("--save-reference", help="also save the retargeted ReferenceTrajectory (.npz)")
    add_motion_source_args(p)
    p.set_defaults(func=cmd_play)

    train = sub.add_parser("train", help="train models").add_subparsers(dest="train_command", required=True)
    evaluate = sub.add_parser("eval", help="evaluate models").add_subparsers(dest="eval_command", required=True)
    export = sub.add_parser("export", help="export trained models").add_subparsers(dest="export_command", required=True)
    tracker.add_parsers(train, evaluate, export)
    generator.add_parsers(sub, train, evaluate)
    demo.add_parser(sub)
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
