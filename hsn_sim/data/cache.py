"""The dataset cache on disk, written so that no reader ever sees half an import.

Layout::

    <cache>/<name>                    link to .store/<name>.<version> (an older hsn_sim wrote a plain folder; read alike)
    <cache>/.store/<name>.<version>/  positions.npy (frames, 21, 3) float32 and index.json
    <cache>/.lock                     held by the import writing into this cache

An import takes the lock (a second one is refused at once), writes both files into
``.store/<name>.<version>.tmp``, renames that folder, and then renames a new link over ``<name>``;
both renames are atomic, so a crash at any point leaves the previous import as it was. Older versions
are then deleted by unlinking their files: a reader that memory-mapped one keeps its pages (a file
rewritten in place would kill it with SIGBUS). A reader resolves the link once and reads both files
from the folder it names; it checks the array against the index before anyone indexes it.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

CACHE_VERSION = 1
JOINTS = 21
STORE = ".store"
LOCK = ".lock"
CLIP_KEYS = ("id", "group", "split", "frames", "fps", "loop", "offset", "format", "joint_map", "source_fps")


class ImportBusyError(RuntimeError):
    """Another import holds the cache's lock."""


def check_cache_folder(cache: str | Path) -> Path:
    cache = Path(cache)
    if cache.exists() and not cache.is_dir():
        raise NotADirectoryError(f"{cache}: is a file, not a cache folder; give --cache a folder")
    return cache


def check_name(name: str) -> str:
    """An import name is one plain folder name: it can only ever write inside the cache."""
    if not name or name in (".", "..") or name.startswith(".") or any(c in name for c in "/\\\0") or len(name) > 200:
        raise ValueError(
            f"import name {name!r} is not a plain folder name (no '/', '\\', leading '.', at most 200 characters); "
            "choose another with --name"
        )
    return name


@contextlib.contextmanager
def import_lock(cache: Path) -> Iterator[None]:
    """Hold the cache's lock for an import; refuse at once when another process holds it."""
    cache = check_cache_folder(cache)
    cache.mkdir(parents=True, exist_ok=True)
    with open(cache / LOCK, "a+") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            holder = f.read().strip() or "unknown"
            raise ImportBusyError(
                f"{cache}: another import is running into this cache (process {holder}); wait for it to finish"
            ) from None
        f.seek(0)
        f.truncate()
        f.write(str(os.getpid()))
        f.flush()
        try:
            _recover(cache)
            yield
        finally:
            f.seek(0)
            f.truncate()
            fcntl.flock(f, fcntl.LOCK_UN)


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def publish(cache: Path, name: str, positions: np.ndarray, index: dict) -> Path:
    """Write an import and make it the one named ``name`` in one atomic step (call under :func:`import_lock`)."""
    check_name(name)
    verify(index, positions, f"import {name!r}")
    store = cache / STORE
    store.mkdir(parents=True, exist_ok=True)
    version = f"{name}.{time.time_ns():x}"
    tmp = store / f"{version}.tmp"
    tmp.mkdir()
    np.save(tmp / "positions.npy", np.ascontiguousarray(positions, dtype=np.float32))
    (tmp / "index.json").write_text(json.dumps(index, indent=1, allow_nan=False))
    for f in ("positions.npy", "index.json", "."):
        _fsync(tmp / f)
    os.rename(tmp, store / version)
    link = cache / name
    if link.is_dir() and not link.is_symlink():  # an older hsn_sim's plain folder: moved aside into the store
        os.rename(link, store / f"{name}.0-plain")
    tmp_link = cache / f".{name}.link"
    with contextlib.suppress(FileNotFoundError):
        tmp_link.unlink()
    os.symlink(Path(STORE) / version, tmp_link)
    os.replace(tmp_link, link)
    _fsync(cache)
    _remove_old_versions(cache, name, keep=version)
    return store / version


def _versions(cache: Path) -> dict[str, list[str]]:
    """Finished version folders of the store by import name (oldest first)."""
    out: dict[str, list[str]] = {}
    store = cache / STORE
    for p in sorted(store.iterdir()) if store.is_dir() else []:
        if p.is_dir() and not p.name.endswith(".tmp"):
            out.setdefault(p.name.rsplit(".", 1)[0], []).append(p.name)
    return out


def _current(cache: Path, name: str) -> str | None:
    link = cache / name
    return Path(os.readlink(link)).name if link.is_symlink() else None


def _remove_old_versions(cache: Path, name: str, keep: str) -> None:
    for v in _versions(cache).get(name, []):
        if v != keep:
            shutil.rmtree(cache / STORE / v, ignore_errors=True)


def _recover(cache: Path) -> None:
    """After a crash: drop half-written folders and versions no link names; a name whose link is missing
    (a crash while an older plain folder was moved aside) gets its newest finished version back."""
    store = cache / STORE
    if not store.is_dir():
        return
    for p in store.glob("*.tmp"):
        shutil.rmtree(p, ignore_errors=True)
    for name, versions in _versions(cache).items():
        current = _current(cache, name)
        if current is None and not (cache / name).exists():
            os.symlink(Path(STORE) / versions[-1], cache / name)
            current = versions[-1]
        _remove_old_versions(cache, name, keep=current or "")


def list_imports(cache: str | Path) -> list[str]:
    cache = check_cache_folder(cache)
    if not cache.is_dir():
        return []
    return sorted(
        p.name
        for p in cache.iterdir()
        if not p.name.startswith(".") and (p / "index.json").is_file() and (p / "positions.npy").is_file()
    )


def read_index(folder: Path) -> dict:
    path = folder / "index.json"
    try:
        index = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: unreadable import index ({exc}); re-run 'hsn-sim data import'") from None
    if not isinstance(index, dict) or index.get("cache_version") != CACHE_VERSION:
        got = index.get("cache_version") if isinstance(index, dict) else None
        raise ValueError(f"{path}: cache version {got}, this hsn_sim needs {CACHE_VERSION}; re-run 'hsn-sim data import'")
    return index


def read_import(cache: Path, name: str, finite: bool = False) -> tuple[dict, np.ndarray, Path]:
    """Index, memory-mapped positions and folder of one import, checked against each other (see :func:`verify`)."""
    for attempt in range(3):
        folder = (cache / name).resolve()  # once: both files from the same version
        try:
            index = read_index(folder)
            path = folder / "positions.npy"
            try:
                positions = np.load(path, mmap_mode="r")
            except (ValueError, OSError, EOFError) as exc:
                if isinstance(exc, FileNotFoundError):
                    raise
                raise ValueError(f"{path}: unreadable positions ({exc}); re-run 'hsn-sim data import'") from None
        except (FileNotFoundError, ValueError):
            if attempt < 2 and (cache / name).resolve() != folder:  # replaced meanwhile by a new import
                continue
            if not (folder / "positions.npy").is_file():
                raise ValueError(f"{folder / 'positions.npy'}: missing; re-run 'hsn-sim data import'") from None
            raise
        verify(index, positions, str(folder), finite=finite)
        return index, positions, folder
    raise AssertionError("unreachable")


def verify(index: dict, positions: np.ndarray, where: str, finite: bool = False) -> None:
    """The array holds exactly the frames the index lists, clip after clip (``finite``: and no NaN or inf)."""
    clips = index.get("clips")
    if not isinstance(clips, list):
        raise ValueError(f"{where}: index without a clip list; re-run 'hsn-sim data import'")
    for k, c in enumerate(clips):
        missing = [key for key in CLIP_KEYS if not isinstance(c, dict) or key not in c]
        if missing:
            raise ValueError(f"{where}: clip {k} of the index lacks {', '.join(missing)}; re-run 'hsn-sim data import'")
    if positions.ndim != 3 or positions.shape[1:] != (JOINTS, 3) or positions.dtype != np.float32:
        raise ValueError(f"{where}: positions are {positions.dtype} {positions.shape}, expected float32 (frames, {JOINTS}, 3)")
    offset = 0
    for c in clips:
        if c["offset"] != offset or not (isinstance(c["frames"], int) and c["frames"] > 0):
            raise ValueError(f"{where}: clip {c['id']!r} at frame {c['offset']} ({c['frames']} frames), expected at {offset}")
        offset += c["frames"]
    if offset != len(positions):
        raise ValueError(
            f"{where}: the index lists {offset} frames, positions.npy holds {len(positions)}; re-run 'hsn-sim data import'"
        )
    if finite:
        for start in range(0, len(positions), 1 << 16):
            bad = ~np.isfinite(positions[start : start + (1 << 16)]).all(axis=(1, 2))
            if bad.any():
                frame = start + int(np.argmax(bad))
                clip = next(c for c in clips if c["offset"] <= frame < c["offset"] + c["frames"])
                raise ValueError(f"{where}: non-finite position at frame {frame - clip['offset']} of clip {clip['id']!r}")
