"""Benchmark: import a dataset (default: bandai-namco-2.tar.xz from $HSN_SIM_DATA) into a fresh cache.

Prints wall time, files, frames, MB read and the rates, beside a reference measured in the same run:
reading every member of the archive (decompression alone, one core). Usage:
    python scripts/bench_import.py [PATH] [--workers N] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import tarfile
import tempfile
import time
from pathlib import Path

from hsn_sim.data.importer import import_motions
from hsn_sim.paths import data_dir


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("path", nargs="?", default=str(data_dir() / "bandai-namco-2.tar.xz"))
    parser.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument("--json")
    args = parser.parse_args()
    path = Path(args.path)
    size = path.stat().st_size if path.is_file() else sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    with tempfile.TemporaryDirectory() as cache:
        start = time.perf_counter()
        report = import_motions(path, cache, workers=args.workers)
        seconds = time.perf_counter() - start
    frames = sum(c.frames for c in report.clips)
    reference = None
    if path.is_file() and tarfile.is_tarfile(path):
        start = time.perf_counter()
        with tarfile.open(path) as archive:
            for member in archive:
                if member.isfile():
                    archive.extractfile(member).read()
        reference = time.perf_counter() - start
    figures = {
        "input": path.name,  # the file measured (its folder is the machine's)
        "motion_files": len(report.clips),
        "frames": frames,
        "failed": len(report.failed),
        "workers": args.workers,
        "seconds": seconds,
        "mb_per_s": size / 1e6 / seconds,
        "frames_per_s": frames / seconds,
        "decompress_only_seconds": reference,
        "import_over_decompress": seconds / reference if reference else None,
    }
    print(f"{path}: {len(report.clips)} motion files, {frames} frames (30 fps), {len(report.failed)} failed")
    print(
        f"wall time {seconds:.1f} s with {args.workers} workers; {figures['mb_per_s']:.1f} MB/s of input, {frames / seconds:.0f} frames/s"
    )
    if reference:
        print(f"reading the archive alone: {reference:.1f} s (import takes {seconds / reference:.1f}x that)")
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=1))


if __name__ == "__main__":
    main()
