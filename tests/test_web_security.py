"""`avatar serve`'s server is safe to run: a real ArchiveServer on 127.0.0.1 over a real
archive indexed by a real `avatar daemon --once`, asked by raw sockets. Hostile paths get
404 or 400 (never a byte of what they aim at), only GET and HEAD are answered, and a client
sending a byte a second stalls no one else."""

from __future__ import annotations

import http.client
import os
import shutil
import socket
import subprocess
import sys
import threading
import time

import pytest
from conftest import ROOT, SAMPLE_ARCHIVE

from engine import archive
from web.server import HEAD_LIMIT, ArchiveServer

SECRET = b"TOP-SECRET-outside-the-archive"


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    base = tmp_path_factory.mktemp("web-security")
    root = base / "archive"
    (root / "walk").mkdir(parents=True)
    for name in ("walk_02_01.bvh", "walk_05_01.bvh"):
        shutil.copy(SAMPLE_ARCHIVE / "walk" / name, root / "walk" / name)
    subprocess.run(
        [sys.executable, "-m", "avatar", "daemon", str(root), "--once", "--no-thumbnails"],
        cwd=ROOT,
        check=True,
        capture_output=True,
        timeout=120,
    )
    (base / "secret.txt").write_bytes(SECRET)
    (base / "secret.bvh").write_bytes(SECRET)
    (base / "outside").mkdir()
    (base / "outside" / "secret.txt").write_bytes(SECRET)
    data = archive.data_dir(root)
    (data / "default.avdb").write_bytes(SECRET)
    (data / "daemon.log").write_bytes(SECRET)
    synth = archive.synth_dir(root)
    synth.mkdir()
    shutil.copy(SAMPLE_ARCHIVE / "walk" / "walk_02_01.bvh", synth / "published.bvh")
    (synth / ".hidden.bvh").write_bytes(SECRET)
    os.symlink(base / "secret.bvh", synth / "out.bvh")  # a synth name, pointing outside
    os.symlink(data / "index.sqlite", synth / "index.bvh")  # inside, but private
    os.symlink(base / "secret.bvh", root / "walk" / "link_out.bvh")
    os.symlink(base / "outside", root / "linkdir")
    (root / ".git").mkdir()
    (root / ".git" / "config").write_bytes(SECRET)
    server = ArchiveServer(root, "127.0.0.1", 0, request_seconds=3.0)
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.1}, daemon=True)
    thread.start()
    yield server, root
    server.shutdown()
    server.server_close()


def raw(server, request: bytes, timeout: float = 20) -> tuple[int, bytes, bytes]:
    """Send exactly `request`; (status, head, body) of the answer, read until the server closes."""
    with socket.create_connection(server.server_address[:2], timeout=timeout) as s:
        s.sendall(request)
        data = b""
        while chunk := s.recv(65536):
            data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    return int(head.split(b" ", 2)[1]), head, body


def get(server, path: bytes | str, method: str = "GET") -> tuple[int, bytes, bytes]:
    p = path.encode() if isinstance(path, str) else path
    return raw(server, method.encode() + b" " + p + b" HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")


HOSTILE = [
    "/files/../../../../etc/passwd",
    "/files/%2e%2e/%2e%2e/%2e%2e/%2e%2e/etc/passwd",
    "/files/%2E%2E%2F%2E%2E%2Fsecret.txt",
    "/files/..%2f..%2fsecret.txt",
    "/files/walk/..%2F..%2Fsecret.txt",
    "/files/%252e%252e/%252e%252e/secret.txt",  # encoded twice
    "/files/%c0%ae%c0%ae/%c0%ae%c0%ae/secret.txt",  # overlong UTF-8 dots
    "/files//etc/passwd",
    "/files/%2fetc%2fpasswd",
    "/files/walk/walk_02_01.bvh%00.png",  # NUL
    "/files/walk/%00",
    "/files/" + "a/" * 1500 + "x.bvh",  # overlong
    "/files/walk/link_out.bvh",  # a symlink out of the archive
    "/files/linkdir/secret.txt",  # a folder symlinked out
    "/files/.avatar/synth/out.bvh",  # a synthesized motion's name, linked outside
    "/files/.avatar/synth/index.bvh",  # ... linked to the index
    "/files/.avatar/synth/.hidden.bvh",
    "/files/.avatar/index.sqlite",
    "/files/.avatar/index.sqlite-wal",
    "/files/.avatar/daemon.lock",
    "/files/.avatar/daemon.log",
    "/files/.avatar/default.avdb",
    "/files/.avatar/converted/../index.sqlite",
    "/files/.avatar/converted/%2e%2e/index.sqlite",
    "/files/.avatar/synth/",
    "/files/walk",
    "/files/.git/config",
    "/static/../web/server.py",
    "/static/%2e%2e/server.py",
    "/../../etc/passwd",
    "/%2e%2e/%2e%2e/etc/passwd",
    "/files/walk/walk_02_01.bvh/..",
]


def test_hostile_paths_are_refused_and_leak_nothing(site):
    server, root = site
    assert len(HOSTILE) >= 20
    index_bytes = archive.index_path(root).read_bytes()[:16]  # "SQLite format 3\0"
    answers = {path: get(server, path) for path in HOSTILE}
    wrong = {p: s for p, (s, _, _) in answers.items() if s not in (400, 404)}
    assert not wrong, f"answered: {wrong}"
    for path, (_, head, body) in answers.items():
        assert SECRET not in body and b"root:" not in body and index_bytes not in body, path
        assert b"text/plain" in head and len(body) < 100, path  # a short word, never the request echoed


def test_what_the_page_needs_is_served(site):
    """The same server hands out the originals, converted files, synthesized motions, the
    daemon's page and its own files: the refusals above are not a server that serves nothing."""
    server, root = site
    conn = archive.open_index(root, readonly=True)
    entry = archive.get_entry(conn, "walk/walk_02_01.bvh")
    conn.close()
    assert entry is not None and entry.converted_path
    original = (root / "walk" / "walk_02_01.bvh").read_bytes()
    for path, want in (
        ("/files/walk/walk_02_01.bvh", original),
        ("/files/" + entry.converted_path, (root / entry.converted_path).read_bytes()),
        ("/files/.avatar/synth/published.bvh", original),
        ("/files/index.html", (root / "index.html").read_bytes()),
        ("/static/vendor/three/LICENSE", (ROOT / "web/static/vendor/three/LICENSE").read_bytes()),
    ):
        status, head, body = get(server, path)
        assert status == 200 and body == want, path
    status, head, body = get(server, "/files/walk/walk_02_01.bvh")
    assert b"attachment" in head and b"application/octet-stream" in head and b"nosniff" in head
    status, head, body = get(server, "/files/walk/walk_02_01.bvh", "HEAD")
    assert status == 200 and body == b"" and f"Content-Length: {len(original)}".encode() in head


@pytest.mark.parametrize("method", ["POST", "PUT", "DELETE", "PATCH", "OPTIONS", "TRACE"])
def test_only_get_and_head_are_answered(site, method):
    server, root = site
    target = root / "walk" / "walk_02_01.bvh"
    before = target.read_bytes()
    body = b"x" * 100
    status, head, _ = raw(
        server,
        f"{method} /files/walk/walk_02_01.bvh HTTP/1.1\r\nHost: x\r\nContent-Length: {len(body)}\r\n\r\n".encode()
        + body,
    )
    assert status == 405 and b"Allow: GET, HEAD" in head
    assert target.read_bytes() == before


def test_a_request_head_over_the_bound_is_refused(site):
    server, _ = site
    big = b"X-Pad: " + b"a" * (HEAD_LIMIT + 10) + b"\r\n"
    status, _, _ = raw(server, b"GET / HTTP/1.1\r\nHost: x\r\n" + big + b"\r\n")
    assert status == 431


def test_the_index_json_is_revalidated_with_its_etag(site):
    server, root = site
    c = http.client.HTTPConnection(*server.server_address[:2], timeout=20)
    c.request("GET", "/api/archive.json")
    r = c.getresponse()
    r.read()
    etag = r.getheader("ETag")
    assert r.status == 200 and etag
    c.request("GET", "/api/archive.json", headers={"If-None-Match": etag})
    r = c.getresponse()
    assert r.status == 304 and r.read() == b""
    c.close()


def test_fifty_clients_and_one_sends_a_byte_a_second(site):
    """49 clients get whole pages while the 50th is still dribbling its request; the slow one
    is answered 408 when its time is up (3 s here), and no one waited for it."""
    server, _ = site
    host, port = server.server_address[:2]
    want = {
        "/": server.assets.get("/").body,
        "/player": server.assets.get("/player").body,
        "/static/vendor/three/build/three.core.js": server.assets.get("/static/vendor/three/build/three.core.js").body,
    }
    slow_answer: dict = {}

    def slow() -> None:
        with socket.create_connection((host, port), timeout=20) as s:
            try:
                for byte in b"GET / HTTP/1.1\r\nHost: x\r\n\r\n":
                    s.sendall(bytes([byte]))
                    time.sleep(1.0)
            except OSError:
                pass  # the server closed it
            data = s.recv(4096)
        slow_answer["status"] = data.split(b" ", 2)[1] if data else b""
        slow_answer["at"] = time.monotonic()

    results: list = []
    lock = threading.Lock()

    def fast(i: int) -> None:
        path = list(want)[i % len(want)]
        c = http.client.HTTPConnection(host, port, timeout=20)
        c.request("GET", path)
        r = c.getresponse()
        body = r.read()
        c.close()
        with lock:
            results.append((path, r.status, body == want[path]))

    slow_thread = threading.Thread(target=slow)
    slow_thread.start()
    time.sleep(0.3)  # the slow client holds its connection first
    threads = [threading.Thread(target=fast, args=(i,)) for i in range(49)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    fast_done = time.monotonic()
    assert slow_thread.is_alive(), "the slow client finished before the others were served"
    slow_thread.join()
    assert len(results) == 49 and all(status == 200 and whole for _, status, whole in results), results
    assert slow_answer["status"] == b"408" and fast_done < slow_answer["at"]
    assert get(server, "/")[0] == 200  # and the server goes on


def test_three_is_vendored_at_its_pin_with_its_licence_and_no_page_reaches_out(site):
    """three.js from npm (scripts/vendor_three.sh), served by avatar itself: no CDN, so the
    pages work on a machine with no internet."""
    server, _ = site
    three = ROOT / "web" / "static" / "vendor" / "three"
    version = (three / "VERSION").read_text().strip()
    core = (three / "build" / "three.core.js").read_text()
    assert version == "0.187.0" and f"REVISION = '{version.split('.')[1]}'" in core
    assert "MIT License" in (three / "LICENSE").read_text()
    for page in ("/", "/player", "/static/archive.js", "/static/player.js", "/static/style.css"):
        status, head, body = get(server, page)
        assert status == 200 and b"http://" not in body and b"https://" not in body and b"//cdn" not in body, page
    status, head, _ = get(server, "/player")
    assert b"script-src 'self' 'sha256-" in head  # the import map alone is allowed inline
