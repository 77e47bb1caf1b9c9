"""``hsn-sim data download``: fetch the public motion-capture datasets, resumably, with checks.

The known locations can be replaced with ``--url`` (mirrors, other CMU archives). A partial
download is kept as ``<file>.part`` and continued with an HTTP Range request; the finished file
is checked against the size the server announced and, where one is known, its SHA-256.
"""

from __future__ import annotations

import hashlib
import shutil
import urllib.error
import urllib.request
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlparse


@dataclass(frozen=True)
class Resource:
    url: str
    size: int | None = None
    sha256: str | None = None

    @property
    def filename(self) -> str:
        return Path(urlparse(self.url).path).name or "download"


# Public locations (see the data notice in DATA_LICENSES.md for the terms of each).
DATASETS: dict[str, list[Resource]] = {
    "bandai": [
        Resource("https://github.com/BandaiNamcoResearchInc/Bandai-Namco-Research-Motiondataset/archive/refs/heads/main.zip")
    ],
    "cmu": [Resource("http://mocap.cs.cmu.edu/allasfamc.zip")],
}

# Checksums known for files of these datasets, by file name (whatever URL they come from).
KNOWN_FILES: dict[str, tuple[int, str]] = {
    "cmuconvert-mb2-01-09.zip": (33_755_687, "8822d96dac5694cb5df35e017fa7df174a051249d48d70d6732a7b68953016d9"),
}


class DownloadError(RuntimeError):
    pass


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def download(resource: Resource, dest: str | Path, progress=None, timeout: float = 60.0) -> Path:
    """Download one file into ``dest``, continuing a ``.part`` file left by an earlier try."""
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    final = dest / resource.filename
    size, sha = resource.size, resource.sha256
    if resource.filename in KNOWN_FILES:
        size, sha = size or KNOWN_FILES[resource.filename][0], sha or KNOWN_FILES[resource.filename][1]
    if final.is_file() and (size is None or final.stat().st_size == size) and (sha is None or sha256_of(final) == sha):
        return final
    part = dest / (resource.filename + ".part")
    have = part.stat().st_size if part.is_file() else 0
    request = urllib.request.Request(resource.url, headers={"Range": f"bytes={have}-"} if have else {})
    try:
        response = urllib.request.urlopen(request, timeout=timeout)
    except urllib.error.HTTPError as exc:
        if exc.code == 416 and have and size == have:  # already complete
            response = None
        else:
            raise DownloadError(f"{resource.url}: HTTP {exc.code} {exc.reason}") from None
    except (urllib.error.URLError, OSError) as exc:
        raise DownloadError(f"{resource.url}: {exc}; run the command again to continue ({have} bytes kept in {part})") from None
    if response is not None:
        with response:
            resumed = response.status == 206
            length = response.headers.get("Content-Length")
            total = (have if resumed else 0) + int(length) if length is not None else None
            if size is not None and total is not None and total != size:
                raise DownloadError(f"{resource.url}: server announces {total} bytes, expected {size}")
            size = size or total
            with part.open("ab" if resumed else "wb") as out:
                done = have if resumed else 0
                try:
                    for block in iter(lambda: response.read(1 << 16), b""):
                        out.write(block)
                        done += len(block)
                        if progress:
                            progress(done, size)
                except (OSError, urllib.error.URLError) as exc:
                    raise DownloadError(
                        f"{resource.url}: interrupted at {done} bytes ({exc}); run the command again to continue"
                    ) from None
    got = part.stat().st_size
    if size is not None and got != size:
        raise DownloadError(f"{resource.url}: got {got} bytes, expected {size}; run the command again to continue")
    if sha is not None:
        digest = sha256_of(part)
        if digest != sha:
            part.unlink()
            raise DownloadError(f"{resource.url}: SHA-256 {digest} does not match the known {sha}; the partial file was removed")
    shutil.move(part, final)
    return final
