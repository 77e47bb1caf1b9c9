"""Build the shipped tracker's training and validation libraries from the imported data, step by step.

The recipe of ``policies/tracker``'s libraries in one place: the real and standing clips of the training
split, the generated walks, the controller-kind references, the reweighting, the restyled references,
the packaged walks. Each step writes one file into --folder and is skipped when that file exists, so
an interrupted build goes on where it stopped; every command is printed before it runs. The last
step's file is the training library, ``validation.npz`` the validation library:

    python scripts/tracker_library.py --folder ~/hsn_runs/libraries        # about 15 minutes
    hsn-sim train tracker --resume policies/tracker --motions ~/hsn_runs/libraries/train_packaged.npz \\
        --eval-motions ~/hsn_runs/libraries/validation.npz

Generated references depend on the pretrained generator, style model and IK of the checkout
(``RETARGET_VERSION``), so a rebuild with other versions gives other clips under the same names.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

from hsn_sim.paths import cache_dir

SCRIPTS = Path(__file__).resolve().parent
GENERATE = [sys.executable, str(SCRIPTS / "generated_library.py")]
REWEIGHT = [sys.executable, str(SCRIPTS / "reweight_library.py")]

# (output file, the step's command: command() adds the previous step's file, the output and the cache); None: built in-process
STEPS: list[tuple[str, list[str] | None]] = [
    ("validation.npz", None),
    ("real_train.npz", None),  # D_T less validation, 120 standing clips, the model's keyframe
    ("walks.npz", GENERATE + "--per-style 12 --set train --share 0.25 --seed 0".split()),
    ("controller.npz", GENERATE + "--per-style 40 --set train --controller --share 0.5 --seed 11".split()),
    ("runs4.npz", REWEIGHT + "--scale _run_=4 --scale _walk-back_=3 --scale _dash_=3".split()),
    ("restyled.npz", GENERATE + "--per-style 16 --restyle --controller --set train --share 0.25 --seed 22".split()),
    ("keyframe5.npz", REWEIGHT + ["--scale", "standing:keyframe=5"]),
    # bounded by the 5 packaged walks' own velocity changes, with a margin: their 99th percentile is nearly their maximum
    ("train_packaged.npz", GENERATE + "--packaged --controller --sequences 40 --share 0.02 --jump-margin 1.1 --seed 33".split()),
]


def command(step: list[str], previous: Path, out: Path, cache: str) -> list[str]:
    """The step's command line: a reweighting reads the previous file, a generation merges into it."""
    if step[:2] == REWEIGHT:
        return REWEIGHT + [str(previous), "-o", str(out)] + step[2:]
    return step + ["--merge", str(previous), "-o", str(out), "--cache", cache]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--folder", required=True, help="where the libraries go (outside the repository)")
    parser.add_argument("--cache", default=str(cache_dir()), help="the imported data")
    args = parser.parse_args(argv)
    folder = Path(args.folder).expanduser()
    folder.mkdir(parents=True, exist_ok=True)
    previous = None
    for name, step in STEPS:
        out = folder / name
        if out.is_file():
            print(f"{out}: exists, kept", flush=True)
        else:
            start = time.perf_counter()
            tmp = out.with_name(out.stem + ".partial.npz")  # a step cut off leaves no file that looks done
            if step is None:
                from hsn_sim.rl.libraries import build_tracker_library

                which = "validation" if name == "validation.npz" else "train"
                print(f"build_tracker_library({args.cache!r}, {which!r}, standing={120 if which == 'train' else 0})")
                build_tracker_library(args.cache, which, tmp, standing=120 if which == "train" else 0)
            else:
                line = command(step, previous, tmp, args.cache)
                print(" ".join(line), flush=True)
                subprocess.run(line, check=True)
            tmp.rename(out)
            print(f"{out}: {time.perf_counter() - start:.0f} s", flush=True)
        previous = out if name != "validation.npz" else None
    print(f"training library {previous}, validation library {folder / 'validation.npz'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
