"""What several commands share: argument types, the device check, motions from files or dataset windows."""

from __future__ import annotations

import argparse
from pathlib import Path

from hsn_sim.paths import cache_dir


def goal_arg(text: str):
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"goal {text!r} is not X,Y (metres on the ground)") from None
    return x, y


def names_arg(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def offsets_arg(text: str) -> list[int]:
    try:
        return [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of frame offsets such as 10,20") from None


def widths_arg(text: str) -> list[int]:
    try:
        widths = [int(v) for v in text.split(",")]
    except ValueError:
        widths = []
    if not widths or min(widths) < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of layer widths such as 1024,512")
    return widths


def check_device(device: str) -> None:
    import torch

    if device == "cuda" and not torch.cuda.is_available():
        raise RuntimeError(f"--device cuda, but this torch {torch.__version__} sees no CUDA GPU; use --device cpu")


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


def add_motion_source_args(p) -> None:
    p.add_argument(
        "--source", default="auto", choices=["auto", "bandai", "cmu", "deepmimic"], help="skeleton family (default: recognised)"
    )
    p.add_argument("--joint-map", help="JSON joint map for a skeleton without a built-in map")
    p.add_argument("--character", help="DeepMimic character file (humanoid3d*.txt or pybullet's humanoid.urdf)")
    p.add_argument("--fps", type=float, help="frame rate of the source, overriding its header")
