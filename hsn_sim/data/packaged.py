"""Motion that needs no download: the DeepMimic clips that the ``pybullet`` package ships (MIT licence),
read and retargeted by hsn_sim's own importer. They are the memory bank of ``hsn-sim demo`` and
``hsn-sim generate`` and the default library of ``hsn_sim/Track-v0`` when nothing is imported."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hsn_sim.motion import Motion

PACKAGED_CLIPS = {"walk": "humanoid3d_walk.txt", "run": "humanoid3d_run.txt"}  # the locomotion among them
# Extra heading change per gait cycle. Every 5 degrees rather than every 12: the controller then finds windows
# that bend as its goals need (with the packaged walk, 11 of 24 goals of six scenarios reached rather than 8).
PACKAGED_TURNS = np.radians(np.arange(-30.0, 31.0, 5.0))
PACKAGED_SECONDS = 12  # each looping cycle unrolled to this long


def packaged_folder() -> Path:
    try:
        import pybullet_data
    except ImportError:
        raise FileNotFoundError(
            "no imported dataset and no pybullet package for its built-in clips; run 'hsn-sim data import PATH'"
        ) from None
    return Path(pybullet_data.getDataPath()) / "data" / "motions"


def packaged_motions(contents=tuple(PACKAGED_CLIPS), turns=PACKAGED_TURNS, seconds: int = PACKAGED_SECONDS) -> list[Motion]:
    """Each looping cycle of ``contents`` unrolled to ``seconds`` while turning by a fixed angle per cycle
    (one motion per turn), so that they hold straight and curved walks and runs."""
    from hsn_sim.io.load import load_motion

    folder = packaged_folder()
    motions = []
    for content in contents:
        name = PACKAGED_CLIPS[content]
        cycle = load_motion(folder / name)
        for turn in turns:
            m = cycle.unrolled(seconds * int(cycle.fps), turn=float(turn))
            m.provenance.update(source=f"pybullet:{name}:turn{np.degrees(turn):+.0f}", content=f"deepmimic_{content}", style=None)
            motions.append(m)
    return motions
