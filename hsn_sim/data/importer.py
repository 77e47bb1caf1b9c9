"""``hsn-sim data import``: motion-capture files, folders and archives into the dataset cache.

Every file's format is recognised by its content. Motion files (BVH, AMC, DeepMimic clips) are
read, retargeted onto the canonical skeleton and stored; files that carry meaning are used
(Bandai-Namco label JSON and ``cfg/*_label.txt`` name lists, DeepMimic characters, ASF
skeletons, CMU's ``cmu_trials.csv`` with the true frame rate of each trial); everything else is
listed as ignored. A motion file that fails to parse is reported and skipped.

Cache layout (one folder per import, under :func:`hsn_sim.paths.cache_dir`; written atomically, see
:mod:`hsn_sim.data.cache`)::

    <name>/positions.npy   (total frames, 21, 3) float32, every clip one after the other
    <name>/index.json      what was imported: clips (offset, frames, labels, split, positions hash), ignored, failed

An import that found no motion is refused and writes nothing. A clip whose motion another import of
the cache already holds (the same file imported again, e.g. from a subfolder) is skipped and reported.
Symbolic links to folders are followed once; broken links, link loops and FIFOs are listed, never opened.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import lzma
import os
import re
import tarfile
import time
import zipfile
import zlib
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path, PurePosixPath

import numpy as np

from hsn_sim import __version__
from hsn_sim.data.cache import CACHE_VERSION, check_cache_folder, check_name, import_lock, list_imports, publish, read_import
from hsn_sim.io.asfamc import read_amc, read_asf
from hsn_sim.io.bvh import read_bvh
from hsn_sim.io.deepmimic import _character_from_json, find_character, read_character, read_deepmimic
from hsn_sim.io.load import SOURCE_MAPS
from hsn_sim.io.source import MAX_FPS, MIN_FPS, MotionFileError, SourceMotion, sniff_format
from hsn_sim.motion import FPS
from hsn_sim.retarget import detect_joint_map, load_joint_map, retarget

HELD_OUT_FRACTION = 0.2
_GENERIC_FOLDERS = {"data", "motions", "motion", "bvh", "amc", "clips", "mocap"}
_ARCHIVE_SUFFIXES = (".tar.xz", ".tar.gz", ".tgz", ".tar.bz2", ".tar", ".zip")
MAX_FILE_BYTES = 128 * 2**20  # a motion file or archive member; the largest public clips are a few MB


@dataclass
class Entry:
    """One file of an import: its path relative to the import (archive members below the archive's
    name), its bytes, and its real path when it is a plain file on disk."""

    relpath: str
    data: bytes
    disk_path: Path | None = None


@dataclass
class ClipRecord:
    id: str
    path: str
    group: str
    format: str
    joint_map: str
    frames: int
    fps: float
    source_fps: float
    loop: bool
    split: str
    offset: int = 0
    content: str | None = None
    style: str | None = None
    description: str | None = None


@dataclass
class ImportReport:
    name: str
    root: str
    clips: list[ClipRecord] = field(default_factory=list)
    ignored: list[tuple[str, str]] = field(default_factory=list)  # (path, why)
    failed: list[tuple[str, str]] = field(default_factory=list)  # (path, error)
    warnings: list[str] = field(default_factory=list)
    seconds: float = 0.0


def strip_archive_suffix(name: str) -> str:
    for suffix in _ARCHIVE_SUFFIXES:
        if name.lower().endswith(suffix):
            return name[: -len(suffix)]
    return name


def _too_big(size: int) -> str:
    return f"{size / 2**20:.0f} MB: larger than the {MAX_FILE_BYTES // 2**20} MB a motion file may have; not read"


def _iter_archive(path: Path, prefix: str, on_error: Callable[[str, str], None]) -> Iterator[Entry]:
    """Members of a zip or tar archive in stored order; a member beyond MAX_FILE_BYTES is reported, not read
    (reading stops at the limit, whatever the member's header claims). A truncated or corrupt archive raises
    a MotionFileError after the members read so far were yielded."""
    try:
        if zipfile.is_zipfile(path):
            with zipfile.ZipFile(path) as zf:
                for info in zf.infolist():
                    if info.is_dir():
                        continue
                    with zf.open(info) as f:
                        data = f.read(MAX_FILE_BYTES + 1)
                    if len(data) > MAX_FILE_BYTES:
                        on_error(f"{prefix}/{info.filename}", _too_big(info.file_size))
                    else:
                        yield Entry(f"{prefix}/{info.filename}", data)
            return
        with tarfile.open(path, "r:*") as tf:
            for member in tf:
                if not member.isfile():
                    continue
                if member.size > MAX_FILE_BYTES:
                    on_error(f"{prefix}/{member.name}", _too_big(member.size))
                else:
                    yield Entry(f"{prefix}/{member.name}", tf.extractfile(member).read())
    except (tarfile.TarError, zipfile.BadZipFile, EOFError, lzma.LZMAError, zlib.error, OSError) as exc:
        why = " ".join(str(exc).split())  # tarfile lists each method it tried on its own line
        raise MotionFileError(path, f"truncated or corrupt archive ({type(exc).__name__}: {why})") from None


def list_files(root: Path, on_error: Callable[[str, str], None], on_ignore: Callable[[str, str], None]) -> list[Path]:
    """Regular files under a folder (sorted, recursively). Folder links are followed unless they lead back
    into a folder already walked; broken links, link loops, FIFOs, sockets and devices are reported."""
    files, seen = [], set()

    def rel(p: Path) -> str:
        return f"{root.name}/{p.relative_to(root).as_posix()}"

    def walk(folder: Path) -> None:
        real = folder.resolve()
        if real in seen:
            on_ignore(rel(folder), f"link to {real}, a folder already imported: not followed (a loop)")
            return
        seen.add(real)
        for p in sorted(folder.iterdir()):
            if p.is_symlink() and not p.exists():
                on_error(rel(p), "broken symbolic link or link loop: not read")
            elif p.is_dir():
                walk(p)
            elif p.is_file():
                files.append(p)
            else:
                on_ignore(rel(p), "not a regular file (FIFO, socket or device): not read")

    walk(root)
    return files


def iter_entries(root: Path, on_error: Callable[[str, str], None], files: list[Path] | None = None) -> Iterator[Entry]:
    """Files of a folder (``files``, or :func:`list_files`), a single file, or an archive; archives inside
    folders are opened too."""
    root = Path(root)
    if not root.exists():
        raise FileNotFoundError(f"{root}: no such file or folder")
    if root.is_file():
        files, base = [root], root.parent
        prefix = root.parent.name
    else:
        files, base = files if files is not None else list_files(root, on_error, on_error), root
        prefix = root.name
    for f in files:
        rel = f"{prefix}/{f.relative_to(base).as_posix()}"
        size = f.stat().st_size
        if size > MAX_FILE_BYTES and sniff_format(f.open("rb").read(1024)) not in ("zip", "tar"):
            if root.is_file():
                raise MotionFileError(f, _too_big(size))
            on_error(rel, _too_big(size))
            continue
        with f.open("rb") as fh:
            head = fh.read(1024)
        if sniff_format(head) in ("zip", "tar"):
            try:
                yield from _iter_archive(f, rel, on_error)
            except MotionFileError as exc:
                if root.is_file():
                    raise
                on_error(rel, str(exc))
        else:
            yield Entry(rel, f.read_bytes(), f)


def clip_group(relpath: str) -> str:
    """The dataset a clip belongs to: its folder's name, skipping generic names such as ``data``."""
    parts = [strip_archive_suffix(p) for p in PurePosixPath(relpath).parts[:-1]]
    for name in reversed(parts):
        if name.lower() not in _GENERIC_FOLDERS:
            return name
    return parts[-1] if parts else "clips"


def split_of(relpath: str, held_out: float = HELD_OUT_FRACTION) -> str:
    """'train' (D_T) or 'held_out' (D_R), by a hash of the clip's file stem, so the same take in two
    formats (CMU 02_01.bvh and 02_01.txt) lands on the same side, and a file never straddles both."""
    stem = PurePosixPath(relpath).stem
    digest = int(hashlib.sha1(stem.encode()).hexdigest()[:8], 16) / 0xFFFFFFFF
    return "held_out" if digest < held_out else "train"


@dataclass(frozen=True)
class ImportOptions:
    source: str = "auto"
    joint_map: str | None = None
    character: str | None = None
    fps_override: float | None = None

    def __post_init__(self):
        if self.fps_override is not None and not MIN_FPS <= self.fps_override <= MAX_FPS:
            raise ValueError(f"--fps {self.fps_override:g} is outside {MIN_FPS:g}-{MAX_FPS:g} fps")


def _choose_map(source: SourceMotion, options: ImportOptions):
    if options.joint_map:
        return load_joint_map(options.joint_map)
    return detect_joint_map(source, SOURCE_MAPS[options.source])


def _process_bvh(relpath: str, data: bytes, options: ImportOptions, fps: float | None):
    """Worker: BVH bytes -> (positions float32, record fields) or an error string."""
    try:
        src = read_bvh(relpath, fps=fps or options.fps_override, data=data)
        jm = _choose_map(src, options)
        motion = retarget(src, jm)
        return relpath, motion.positions.astype(np.float32), _fields(src, jm.name, motion.fps), None
    except (MotionFileError, ValueError, KeyError) as exc:
        return relpath, None, None, str(exc)


def _fields(src: SourceMotion, joint_map: str, fps: float) -> dict:
    return {"format": src.meta.get("format"), "joint_map": joint_map, "source_fps": src.fps, "loop": src.loop, "fps": fps}


def read_trials_csv(data: bytes) -> dict[str, tuple[float, str]]:
    """CMU's trial list: ``"NN_MM"`` -> (frame rate, description)."""
    out = {}
    for row in csv.DictReader(io.StringIO(data.decode("utf-8", errors="replace"))):
        try:
            key = f"{int(row['Subject']):02d}_{int(row['Trial #']):02d}"
            out[key] = (float(row["framerate"]), row.get("Motion Description", ""))
        except (KeyError, ValueError):
            continue
    return out


def _is_trials_csv(data: bytes) -> bool:
    first = data[:200].decode("utf-8", errors="replace").splitlines()[:1]
    return bool(first) and '"Subject"' in first[0] and "framerate" in first[0]


def _cmu_key(relpath: str) -> str | None:
    m = re.fullmatch(r"0*(\d+)_0*(\d+)", PurePosixPath(relpath).stem)
    return f"{int(m.group(1)):02d}_{int(m.group(2)):02d}" if m else None


class Importer:
    """Collects entries, processes them, and writes the cache."""

    def __init__(self, options: ImportOptions, workers: int = 1, progress=None):
        self.options = options
        self.workers = workers
        self.progress = progress
        self.positions: dict[str, np.ndarray] = {}
        self.fields: dict[str, dict] = {}
        self.report_failed: list[tuple[str, str]] = []
        self.ignored: list[tuple[str, str]] = []
        self.labels: dict[str, dict] = {}  # relpath of label json -> {"content": i, "style": j}
        self.name_lists: dict[str, list[str]] = {}  # relpath of cfg/*_label.txt -> names
        self.characters: dict[str, bytes] = {}
        self.skeletons: dict[str, bytes] = {}
        self.deferred: list[Entry] = []  # clips that need a character / skeleton / trial list
        self.trials: dict[str, tuple[float, str]] = {}
        self.unnamed: dict[str, list[str]] = {}  # missing cfg/*_label.txt -> label files whose indices it would name

    def fail(self, relpath: str, message: str) -> None:
        self.report_failed.append((relpath, message))

    def run(self, root: Path) -> None:
        files = list_files(root, self.fail, lambda path, why: self.ignored.append((path, why))) if root.is_dir() else None
        for csv_path in [f for f in files or [] if f.suffix == ".csv"]:  # trial lists first: CMU clips at their true rate
            data = csv_path.read_bytes()
            if _is_trials_csv(data):
                self.trials.update(read_trials_csv(data))
        entries = iter_entries(root, self.fail, files)
        pool = ProcessPoolExecutor(self.workers) if self.workers > 1 else None
        futures = []
        try:
            for entry in entries:
                kind = sniff_format(entry.data[:1024])
                if kind == "bvh":
                    key = _cmu_key(entry.relpath)
                    fps = self.trials[key][0] if key in self.trials else None
                    if pool is None:
                        self._store(*_process_bvh(entry.relpath, entry.data, self.options, fps))
                    else:
                        futures.append(pool.submit(_process_bvh, entry.relpath, entry.data, self.options, fps))
                        while len(futures) > 4 * self.workers:
                            self._store(*futures.pop(0).result())
                else:
                    self._classify(entry, kind)
                if self.progress:
                    self.progress(entry.relpath)
            for fut in futures:
                self._store(*fut.result())
        finally:
            if pool is not None:
                pool.shutdown()
        self._apply_trial_rates()
        for entry in self.deferred:
            self._process_deferred(entry)

    def _store(self, relpath, positions, fields, error) -> None:
        if error is not None:
            self.fail(relpath, error)
        else:
            self.positions[relpath] = positions
            self.fields[relpath] = fields

    def _classify(self, entry: Entry, kind: str | None) -> None:
        name = PurePosixPath(entry.relpath).name
        if kind in ("deepmimic", "amc"):
            self.deferred.append(entry)
        elif kind == "deepmimic-character":
            self.characters[entry.relpath] = entry.data
        elif kind == "asf":
            self.skeletons[entry.relpath] = entry.data
        elif kind == "labels":
            try:
                self.labels[entry.relpath] = json.loads(entry.data)
            except json.JSONDecodeError as exc:
                self.fail(entry.relpath, f"invalid label JSON: {exc}")
        elif name in ("content_label.txt", "style_label.txt"):
            self.name_lists[entry.relpath] = [ln.strip() for ln in entry.data.decode().splitlines() if ln.strip()]
        elif name.lower().endswith(".csv") and _is_trials_csv(entry.data):
            trials = read_trials_csv(entry.data)
            self.trials.update(trials)
            self.ignored.append((entry.relpath, f"CMU trial list: true frame rates of {len(trials)} trials (used)"))
        elif kind in ("zip", "tar"):
            self.ignored.append((entry.relpath, "archive inside an archive"))
        else:
            self.ignored.append((entry.relpath, "not motion data"))

    def _apply_trial_rates(self) -> None:
        """CMU clips read before a trial list that came later in an archive: refuse those whose true rate differs."""
        if not self.trials or self.options.fps_override:
            return
        for relpath, f in list(self.fields.items()):
            key = _cmu_key(relpath)
            if not f["joint_map"].startswith("cmu") or key not in self.trials:
                continue
            rate, description = self.trials[key]
            f["description"] = description
            if f["format"] == "bvh" and abs(rate - f["source_fps"]) > 0.5:
                self.fail(
                    relpath,
                    f"header says {f['source_fps']:g} fps, cmu_trials.csv says {rate:g}; re-import it with --fps {rate:g}",
                )
                del self.fields[relpath], self.positions[relpath]

    def _nearby(self, relpath: str, table: dict[str, bytes], pattern: str) -> bytes | None:
        folder = PurePosixPath(relpath).parent
        for where in (folder, folder.parent):
            hits = sorted(k for k in table if PurePosixPath(k).parent == where and re.fullmatch(pattern, PurePosixPath(k).name))
            if hits:
                return table[hits[0]]
        return None

    def _process_deferred(self, entry: Entry) -> None:
        kind = sniff_format(entry.data[:1024])
        try:
            if kind == "deepmimic":
                if self.options.character:
                    character = read_character(self.options.character)
                else:
                    text = self._nearby(entry.relpath, self.characters, r"humanoid3d.*\.txt")
                    if text is not None:
                        character = _character_from_json(entry.relpath + " (character)", text.decode())
                    elif entry.disk_path is not None:
                        character = read_character(find_character(entry.disk_path))
                    else:
                        raise MotionFileError(
                            entry.relpath, "no DeepMimic character (humanoid3d*.txt) beside it; give --character FILE"
                        )
                src = read_deepmimic(entry.relpath, character, data=entry.data)
            else:
                key = _cmu_key(entry.relpath)
                subject = key.split("_")[0] if key else None
                asf = self._nearby(entry.relpath, self.skeletons, rf"0*{int(subject)}\.asf" if subject else r".*\.asf")
                if asf is None and len(self.skeletons) == 1:
                    asf = next(iter(self.skeletons.values()))
                if asf is None:
                    raise MotionFileError(entry.relpath, "no ASF skeleton for this AMC file beside it")
                fps = self.options.fps_override or (self.trials.get(key, (120.0, ""))[0] if key else 120.0)
                src = read_amc(entry.relpath, read_asf(entry.relpath + " (skeleton)", data=asf), fps=fps, data=entry.data)
            jm = _choose_map(src, self.options)
            motion = retarget(src, jm)
        except (MotionFileError, ValueError, KeyError, FileNotFoundError) as exc:
            self.fail(entry.relpath, str(exc))
            return
        self.positions[entry.relpath] = motion.positions.astype(np.float32)
        self.fields[entry.relpath] = _fields(src, jm.name, motion.fps)
        key = _cmu_key(entry.relpath)
        if key in self.trials:
            self.fields[entry.relpath]["description"] = self.trials[key][1]

    def _labels_for(self, relpath: str) -> tuple[str | None, str | None]:
        label_path = str(PurePosixPath(relpath).with_suffix(".json"))
        label = self.labels.get(label_path)
        if not label:
            return None, None
        cfg = PurePosixPath(label_path).parent.parent / "cfg"
        out = []
        for key in ("content", "style"):
            names = self.name_lists.get(str(cfg / f"{key}_label.txt"))
            index = label.get(key)
            if names is None:  # one warning for all (see records), not one failure per file
                self.unnamed.setdefault(f"{cfg}/{key}_label.txt", []).append(label_path)
                out.append(None)
            elif not isinstance(index, int) or not 0 <= index < len(names):
                out.append(None)
                self.fail(label_path, f"{key} label {index!r} has no name in {cfg}/{key}_label.txt")
            else:
                out.append(names[index])
        return out[0], out[1]

    def records(self) -> list[ClipRecord]:
        records, offset = [], 0
        for relpath in sorted(self.positions):
            f = self.fields[relpath]
            content, style = self._labels_for(relpath)
            frames = len(self.positions[relpath])
            records.append(
                ClipRecord(
                    id=relpath,
                    path=relpath,
                    group=clip_group(relpath),
                    format=f["format"],
                    joint_map=f["joint_map"],
                    frames=frames,
                    fps=f["fps"],
                    source_fps=f["source_fps"],
                    loop=f["loop"],
                    split=split_of(relpath),
                    offset=offset,
                    content=content,
                    style=style,
                    description=f.get("description"),
                )
            )
            offset += frames
        used = set()
        for r in records:
            used.add(str(PurePosixPath(r.path).with_suffix(".json")))
        for path in self.labels:
            self.ignored.append((path, "Bandai-Namco labels (used)" if path in used else "label file without a motion"))
        for path in self.name_lists:
            self.ignored.append((path, "label names (used)"))
        for path in self.characters:
            self.ignored.append((path, "DeepMimic character (used)"))
        for path in self.skeletons:
            self.ignored.append((path, "ASF skeleton (used)"))
        return records

    def warnings(self) -> list[str]:
        return [
            f"{len(files)} label files (e.g. {files[0]}) give label indices but {names} is missing: "
            "their clips have no labels; import the dataset's cfg folder with them"
            for names, files in sorted(self.unnamed.items())
        ]


def _positions_hash(positions: np.ndarray) -> str:
    return hashlib.sha1(np.ascontiguousarray(positions, dtype=np.float32).tobytes()).hexdigest()


def _known_motions(cache: Path, skip: str) -> dict[str, str]:
    """Positions hash -> ``import/clip`` of every clip of the cache's other imports."""
    known = {}
    for name in list_imports(cache):
        if name == skip:
            continue
        try:
            index, positions, _ = read_import(cache, name)
        except ValueError:
            continue  # a broken import is reported by 'data info', it holds nothing to compare with
        for c in index["clips"]:
            digest = c.get("positions_sha1") or _positions_hash(positions[c["offset"] : c["offset"] + c["frames"]])
            known.setdefault(digest, f"{name}/{c['id']}")
    return known


def import_motions(
    root: str | Path,
    cache: str | Path,
    name: str | None = None,
    options: ImportOptions | None = None,
    workers: int | None = None,
    progress=None,
) -> ImportReport:
    """Import a folder, file or archive into ``cache/<name>`` and return what happened. Nothing is written
    unless at least one motion was imported; the previous import of that name stays readable throughout."""
    root = Path(root)
    cache = check_cache_folder(cache)
    options = options or ImportOptions()
    if options.source not in SOURCE_MAPS:
        raise ValueError(f"unknown source {options.source!r}; choose one of {', '.join(SOURCE_MAPS)}")
    if root.is_file():
        kind = sniff_format(root.open("rb").read(1024))
        if kind is None and not root.name.endswith(".csv"):
            raise MotionFileError(root, "neither a motion file (BVH, ASF/AMC, DeepMimic) nor an archive (.zip, .tar.*)")
    elif not root.exists():
        raise FileNotFoundError(f"{root}: no such file or folder")
    name = check_name(name if name is not None else strip_archive_suffix(root.resolve().name))
    with import_lock(cache):
        start = time.perf_counter()
        workers = workers if workers is not None else min(2, os.cpu_count() or 1)
        imp = Importer(options, workers=workers, progress=progress)
        imp.run(root)
        known = _known_motions(cache, skip=name)
        for relpath in sorted(imp.positions):
            digest = _positions_hash(imp.positions[relpath])
            if digest in known:
                imp.fail(relpath, f"the same motion as {known[digest]}, already in the cache: not imported twice")
                del imp.positions[relpath], imp.fields[relpath]
            else:
                imp.fields[relpath]["positions_sha1"] = digest
        report = ImportReport(name=name, root=str(root.resolve()))
        report.clips = imp.records()
        report.ignored, report.failed, report.warnings = imp.ignored, imp.report_failed, imp.warnings()
        if not report.clips:
            kept = f"; the import {name!r} already in the cache is kept" if name in list_imports(cache) else ""
            why = f"; first: {report.failed[0][0]}: {report.failed[0][1]}" if report.failed else ""
            raise ValueError(
                f"{root}: no motion imported ({len(report.failed)} files failed, {len(report.ignored)} others){why}; "
                f"nothing written{kept}"
            )
        positions = np.concatenate([imp.positions[c.path] for c in report.clips])
        report.seconds = time.perf_counter() - start
        index = {
            "cache_version": CACHE_VERSION,
            "hsn_sim_version": __version__,
            "name": name,
            "root": report.root,
            "fps": FPS,
            "options": asdict(options),
            "seconds": report.seconds,
            "clips": [{**asdict(c), "positions_sha1": imp.fields[c.path]["positions_sha1"]} for c in report.clips],
            "ignored": report.ignored,
            "failed": report.failed,
            "warnings": report.warnings,
        }
        publish(cache, name, positions, index)
    return report
