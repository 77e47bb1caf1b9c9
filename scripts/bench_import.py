"""Benchmark: import a dataset (default: bandai-namco-2.tar.xz from $HSN_SIM_DATA) into a fresh cache.

Prints wall time, files, frames, MB read and the rates. Usage:
    python scripts/bench_import.py [PATH] [--workers N]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from hsn_sim.data.importer import import_motions
from hsn_sim.paths import data_dir


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("path", nargs="?", default=str(data_dir() / "bandai-namco-2.tar.xz"))
    parser.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    args = parser.parse_args()
    path = Path(args.path)
    size = path.stat().st_size if path.is_file() else sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    with tempfile.TemporaryDirectory() as cache:
        start = time.perf_counter()
        report = import_motions(path, cache, workers=args.workers)
        seconds = time.perf_counter() - start
    frames = sum(c.frames for c in report.clips)
    print(f"{path}: {len(report.clips)} motion files, {frames} frames (30 fps), {len(report.failed)} failed")
    print(
        f"wall time {seconds:.1f} s with {args.workers} workers; {size / 1e6 / seconds:.1f} MB/s of input, {frames / seconds:.0f} frames/s"
    )


if __name__ == "__main__":
    main()
