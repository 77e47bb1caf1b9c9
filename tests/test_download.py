"""The downloader against a local HTTP server that honours Range requests."""

from __future__ import annotations

import hashlib
import http.server
import io
import threading
import zipfile

import pytest

from hsn_sim.data.download import DownloadError, Resource, download


def make_archive() -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("set/readme.txt", "x" * 5000)
        zf.writestr("set/data.bin", bytes(range(256)) * 40)
    return buf.getvalue()


class _Handler(http.server.BaseHTTPRequestHandler):
    payload = b""
    ranges: list[str | None] = []

    def do_GET(self):  # noqa: N802 (http.server API)
        rng = self.headers.get("Range")
        type(self).ranges.append(rng)
        body, status = self.payload, 200
        if rng:
            start = int(rng.split("=")[1].split("-")[0])
            body, status = self.payload[start:], 206
        self.send_response(status)
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *args):
        pass


@pytest.fixture
def server():
    _Handler.payload = make_archive()
    _Handler.ranges = []
    httpd = http.server.HTTPServer(("127.0.0.1", 0), _Handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}", _Handler
    httpd.shutdown()


def test_download_checks_size_and_checksum(server, tmp_path):
    url, handler = server
    sha = hashlib.sha256(handler.payload).hexdigest()
    path = download(Resource(f"{url}/set.zip", size=len(handler.payload), sha256=sha), tmp_path)
    assert path.read_bytes() == handler.payload and zipfile.is_zipfile(path)
    assert not (tmp_path / "set.zip.part").exists()
    assert download(Resource(f"{url}/set.zip", sha256=sha), tmp_path) == path  # already there: nothing fetched
    assert handler.ranges == [None]


def test_download_resumes_a_partial_file(server, tmp_path):
    url, handler = server
    (tmp_path / "set.zip.part").write_bytes(handler.payload[:1000])
    path = download(Resource(f"{url}/set.zip", sha256=hashlib.sha256(handler.payload).hexdigest()), tmp_path)
    assert handler.ranges == ["bytes=1000-"]
    assert path.read_bytes() == handler.payload


def test_wrong_checksum_and_size_are_refused(server, tmp_path):
    url, handler = server
    with pytest.raises(DownloadError, match="does not match the known"):
        download(Resource(f"{url}/set.zip", sha256="0" * 64), tmp_path)
    assert not (tmp_path / "set.zip").exists() and not (tmp_path / "set.zip.part").exists()
    with pytest.raises(DownloadError, match=f"server announces {len(handler.payload)} bytes, expected 12"):
        download(Resource(f"{url}/set.zip", size=12), tmp_path)


def test_unreachable_server_says_how_to_continue(tmp_path):
    with pytest.raises(DownloadError, match="run the command again"):
        download(Resource("http://127.0.0.1:9/set.zip"), tmp_path, timeout=2)
