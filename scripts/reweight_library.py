"""Change how often a tracker library's clips are sampled: multiply the weights of the clips whose names
contain a pattern, e.g. to train more on a content that fails. Weights are per clip and set the
sampler's weight-proportional part of the episode starts (``uniform_share``, 30 % by default); the
rest follows the 1 s bins' failure rates whatever the weights (with the task's ``sampling:
weight_failures: true``, failure rate x weight, so that the weights steer all the starts), except
that a clip of weight 0 is never started. The share printed is of the weights, not of the starts.

    python scripts/reweight_library.py LIB.npz -o OUT.npz --scale _run_=4 --scale _walk-back_=3
"""

from __future__ import annotations

import argparse
import sys

from hsn_sim.envs.library import MotionLibrary


def scale_arg(text: str) -> tuple[str, float]:
    pattern, sep, factor = text.rpartition("=")
    if not sep or not pattern:
        raise argparse.ArgumentTypeError(f"{text!r}: give PATTERN=FACTOR")
    try:
        return pattern, float(factor)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: {factor!r} is not a number") from None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("library")
    parser.add_argument("-o", "--output", required=True)
    parser.add_argument("--scale", type=scale_arg, action="append", required=True, metavar="PATTERN=FACTOR")
    args = parser.parse_args(argv)
    library = MotionLibrary.load(args.library)
    out = library.reweighted(dict(args.scale))
    before, after = library.weights / library.weights.sum(), out.weights / out.weights.sum()
    for pattern, factor in args.scale:
        hits = library.named(pattern)
        print(f"{pattern!r} x{factor:g}: {hits.sum()} clips, weight share {before[hits].sum():.3f} -> {after[hits].sum():.3f}")
    out.save(args.output)
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
