"""Load any motion file the project understands as a canonical Motion."""

from __future__ import annotations

from pathlib import Path

from hsn_sim.io.asfamc import read_amc, read_asf
from hsn_sim.io.bvh import read_bvh
from hsn_sim.io.deepmimic import read_deepmimic
from hsn_sim.io.source import MotionFileError, SourceMotion, sniff_format
from hsn_sim.motion import Motion
from hsn_sim.retarget import BUILTIN_MAPS, detect_joint_map, load_joint_map, retarget

SOURCE_MAPS = {"auto": BUILTIN_MAPS, "bandai": ("bandai",), "cmu": ("cmu", "cmu-3dsmax", "cmu-asf"), "deepmimic": ("deepmimic",)}


def read_source(
    path: str | Path, *, fps: float | None = None, character: str | Path | None = None, skeleton: str | Path | None = None
) -> SourceMotion:
    """Read a BVH, AMC (with its ASF: ``skeleton``, or ``NN.asf`` / the only ``.asf`` beside it) or DeepMimic clip."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    with path.open("rb") as f:
        kind = sniff_format(f.read(1024))
    if kind == "bvh":
        return read_bvh(path, fps=fps)
    if kind == "deepmimic":
        return read_deepmimic(path, character)
    if kind == "amc":
        if skeleton is None:
            subject = path.stem.split("_")[0]
            candidates = [path.parent / f"{subject}.asf"] + sorted(path.parent.glob("*.asf"))
            found = [c for c in candidates if c.is_file()]
            if not found:
                raise MotionFileError(path, "no ASF skeleton beside this AMC file; give one with --skeleton FILE")
            skeleton = found[0]
        return read_amc(path, read_asf(skeleton), fps=fps or 120.0)
    raise MotionFileError(
        path, f"not a motion file hsn_sim reads (recognised as {kind or 'unknown'}); expected BVH, AMC or a DeepMimic clip"
    )


def load_motion(
    path: str | Path,
    *,
    source: str = "auto",
    joint_map: str | Path | None = None,
    fps: float | None = None,
    character: str | Path | None = None,
    skeleton: str | Path | None = None,
) -> Motion:
    """A Motion from a ``.npz`` saved by hsn_sim, or any readable motion file retargeted onto the canonical skeleton."""
    path = Path(path)
    if path.suffix == ".npz":
        return Motion.load(path)
    if source not in SOURCE_MAPS:
        raise ValueError(f"unknown source {source!r}; choose one of {', '.join(SOURCE_MAPS)}")
    src = read_source(path, fps=fps, character=character, skeleton=skeleton)
    jm = load_joint_map(joint_map) if joint_map else detect_joint_map(src, SOURCE_MAPS[source])
    return retarget(src, jm)
