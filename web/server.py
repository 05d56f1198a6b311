"""The read-only HTTP server of an archive: the stdlib's ThreadingHTTPServer.

    /                      the live index (web/static/index.html, archive.js)
    /player?src=/files/..  the 3D player (three.js + BVHLoader + OrbitControls, vendored)
    /static/...            the pages' files, from memory (web.assets)
    /api/archive.json      the index and the synthesized motions (web.catalog; ETag, gzip)
    /api/style.json        the terminal renderer's colours (engine.render.spec.Style)
    /files/<path>          an original, converted BVH, thumbnail, synthesized motion, or the
                           daemon's static index.html (web.files decides; all else 404)

Only GET and HEAD are answered (anything else: 405). Each connection has a thread; a
request's head (request line and headers) must arrive whole within `request_seconds`
and fit in HEAD_LIMIT bytes, or the connection is answered 408/431 and closed, so a client
sending a byte a second holds one thread for at most that long and no other client waits
for it. At most MAX_CONNECTIONS are served at once; more are answered 503 at once.
"""

from __future__ import annotations

import io
import os
import re
import socket
import sys
import threading
import time
import urllib.parse
from email.utils import formatdate
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

from . import files
from .assets import Assets
from .catalog import Catalog, style_json

HEAD_LIMIT = 16 * 1024
REQUEST_SECONDS = 10.0  # the whole head of a request, from its first byte or the last response
IO_SECONDS = 10.0  # a send that makes no progress for this long ends the connection
MAX_CONNECTIONS = 256
CHUNK = 64 * 1024

_HEAD_END = re.compile(rb"\r?\n\r?\n")

DOWNLOAD_TYPES = {".png": "image/png", ".html": "text/html; charset=utf-8"}
STATIC_PAGE_CSP = "default-src 'none'; style-src 'unsafe-inline'; img-src 'self'; base-uri 'none'; form-action 'none'"


class _TooSlow(Exception):
    pass


class _TooLarge(Exception):
    pass


class ArchiveServer(ThreadingHTTPServer):
    daemon_threads = True
    block_on_close = False
    allow_reuse_address = True

    def __init__(
        self,
        archive_root: str | os.PathLike,
        host: str = "127.0.0.1",
        port: int = 8000,
        *,
        request_seconds: float = REQUEST_SECONDS,
        max_connections: int = MAX_CONNECTIONS,
        verbose: bool = False,
        log=None,
    ) -> None:
        self.root = Path(archive_root)
        self.root_real = os.path.realpath(os.fsencode(self.root))
        self.catalog = Catalog(self.root)
        self.assets = Assets()
        self.style = style_json()
        self.request_seconds = request_seconds
        self.verbose = verbose
        self.log = log or sys.stderr
        self._slots = threading.BoundedSemaphore(max_connections)
        self._held: set = set()  # the requests holding a slot (freed once, whichever side frees it)
        self._held_lock = threading.Lock()
        if ":" in host:  # an IPv6 address, e.g. ::1
            self.address_family = socket.AF_INET6
        super().__init__((host, port), Handler)

    @property
    def url(self) -> str:
        host, port = str(self.server_address[0]), int(self.server_address[1])
        shown = {"0.0.0.0": "127.0.0.1", "": "127.0.0.1", "::": "::1"}.get(host, host)
        return f"http://[{shown}]:{port}/" if ":" in shown else f"http://{shown}:{port}/"

    def process_request(self, request, client_address) -> None:
        if not self._slots.acquire(blocking=False):
            try:
                request.sendall(b"HTTP/1.1 503 Service Unavailable\r\nContent-Length: 0\r\nConnection: close\r\n\r\n")
            except OSError:
                pass
            self.shutdown_request(request)
            return
        with self._held_lock:
            self._held.add(request)
        try:
            super().process_request(request, client_address)
        except BaseException:  # e.g. Ctrl-C while the thread starts: it may have started and freed it
            self._free(request)
            raise

    def process_request_thread(self, request, client_address) -> None:
        try:
            super().process_request_thread(request, client_address)
        finally:
            self._free(request)

    def _free(self, request) -> None:
        """Give back the slot `request` holds, once."""
        with self._held_lock:
            if request not in self._held:
                return
            self._held.discard(request)
        self._slots.release()


class Handler(BaseHTTPRequestHandler):
    server: ArchiveServer
    protocol_version = "HTTP/1.1"
    server_version = "avatar-serve"
    sys_version = ""
    timeout = IO_SECONDS

    def setup(self) -> None:
        super().setup()
        # headers and body go out in separate writes: without this, Nagle's algorithm and the
        # client's delayed ACK hold every body back 40 ms
        self.connection.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._pending = b""

    # ---- reading a request: the whole head within a deadline, bounded in size ---------------
    def _read_head(self) -> bytes | None:
        buf, self._pending = self._pending, b""
        deadline = time.monotonic() + self.server.request_seconds
        while (m := _HEAD_END.search(buf)) is None:
            if len(buf) > HEAD_LIMIT:
                raise _TooLarge()
            left = deadline - time.monotonic()
            if left <= 0:
                if buf:
                    raise _TooSlow()
                return None  # an idle keep-alive connection: close it quietly
            self.connection.settimeout(left)
            try:
                chunk = self.connection.recv(4096)
            except TimeoutError:
                if buf:
                    raise _TooSlow() from None
                return None
            if not chunk:
                return None
            buf += chunk
        if m.end() > HEAD_LIMIT:
            raise _TooLarge()
        self._pending = buf[m.end() :]
        self.connection.settimeout(IO_SECONDS)
        return buf[: m.end()]

    def handle_one_request(self) -> None:
        self.close_connection = True
        self.command = self.request_version = self.requestline = ""
        try:
            try:
                head = self._read_head()
            except _TooSlow:
                self.send_error(HTTPStatus.REQUEST_TIMEOUT)
                return
            except _TooLarge:
                self.send_error(HTTPStatus.REQUEST_HEADER_FIELDS_TOO_LARGE)
                return
            except OSError:
                return
            if head is None:
                return
            self.rfile = io.BytesIO(head)
            self.raw_requestline = self.rfile.readline(HEAD_LIMIT + 1)
            if not self.parse_request():
                return
            if self.headers.get("Content-Length", "0").strip() not in ("", "0") or "Transfer-Encoding" in self.headers:
                self.close_connection = True  # a body we do not read: end the connection after answering
            if self.command == "GET":
                self.answer(head_only=False)
            elif self.command == "HEAD":
                self.answer(head_only=True)
            else:
                self.close_connection = True
                self.send_error(HTTPStatus.METHOD_NOT_ALLOWED)
            self.wfile.flush()
        except (TimeoutError, BrokenPipeError, ConnectionResetError):
            self.close_connection = True

    # ---- answers ---------------------------------------------------------------------------
    def _common_headers(self) -> None:
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Referrer-Policy", "no-referrer")
        self.send_header("Cross-Origin-Resource-Policy", "same-origin")
        if self.close_connection:
            self.send_header("Connection", "close")

    def send_error(self, code: int, message: str | None = None, explain: str | None = None) -> None:
        """A short text answer (never the request's text), with the same safety headers."""
        try:
            phrase = HTTPStatus(code).phrase
        except ValueError:
            phrase = ""
        body = f"{code} {phrase}\n".encode()
        if code >= 400 and code not in (404,):
            self.close_connection = True
        self.send_response(code, phrase)
        if code == HTTPStatus.METHOD_NOT_ALLOWED:
            self.send_header("Allow", "GET, HEAD")
        self.send_header("Content-Type", "text/plain; charset=utf-8")
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self._common_headers()
        self.end_headers()
        if self.command != "HEAD" and code >= 200 and code not in (204, 304):
            self.wfile.write(body)

    def _not_modified(self, etag: str, cache: str) -> bool:
        """Answer 304 when the client holds this version (If-None-Match); True if it did."""
        if self.headers.get("If-None-Match") != etag:
            return False
        self.send_response(HTTPStatus.NOT_MODIFIED)
        self.send_header("ETag", etag)
        self.send_header("Cache-Control", cache)
        self._common_headers()
        self.end_headers()
        return True

    def _send_bytes(self, body: bytes, gzipped: bytes | None, content_type: str, etag: str, cache: str, *, head_only):
        if self._not_modified(etag, cache):
            return
        use_gzip = gzipped is not None and "gzip" in self.headers.get("Accept-Encoding", "")
        data = gzipped if use_gzip and gzipped is not None else body
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(data)))
        self.send_header("ETag", etag)
        self.send_header("Cache-Control", cache)
        if gzipped is not None:
            self.send_header("Vary", "Accept-Encoding")
        if use_gzip:
            self.send_header("Content-Encoding", "gzip")
        if content_type.startswith("text/html"):
            self.send_header("Content-Security-Policy", self.server.assets.csp)
        self._common_headers()
        self.end_headers()
        if not head_only:
            self.wfile.write(data)

    def answer(self, head_only: bool) -> None:
        target = self.path
        if len(target) > 3 * files.MAX_PATH_BYTES + 1024:
            self.send_error(HTTPStatus.BAD_REQUEST)
            return
        url_path, _, _query = target.partition("?")
        url_path = url_path.partition("#")[0]
        if not url_path.startswith("/"):
            self.send_error(HTTPStatus.BAD_REQUEST)
            return
        if url_path.startswith(files.FILES_PREFIX):
            self._send_file(url_path, head_only)
            return
        if url_path == "/api/archive.json":
            snap = self.server.catalog.current()
            self._send_bytes(snap.body, snap.gzipped, "application/json", snap.etag, "no-cache", head_only=head_only)
            return
        if url_path == "/api/style.json":
            self._send_bytes(self.server.style, None, "application/json", '"style"', "no-cache", head_only=head_only)
            return
        asset = self.server.assets.get(url_path)
        if asset is None:
            self.send_error(HTTPStatus.NOT_FOUND)
            return
        cache = "no-cache" if url_path in ("/", "/player") else "max-age=300"
        self._send_bytes(asset.body, asset.gzipped, asset.content_type, asset.etag, cache, head_only=head_only)

    def _send_file(self, url_path: str, head_only: bool) -> None:
        try:
            found = files.resolve(self.server.root_real, url_path, self.server.catalog.current().allowed)
            fh = open(found.path, "rb")  # noqa: SIM115 - closed below, after the headers
        except files.Refused as exc:
            self.send_error(exc.status)
            return
        except OSError:
            self.send_error(HTTPStatus.NOT_FOUND)
            return
        with fh:
            st = os.fstat(fh.fileno())
            etag = f'"{st.st_size:x}-{st.st_mtime_ns:x}"'
            if self._not_modified(etag, "no-cache"):
                return
            suffix = os.path.splitext(found.relative)[1].decode("ascii", "replace").lower()
            content_type = DOWNLOAD_TYPES.get(suffix, "application/octet-stream")
            self.send_response(HTTPStatus.OK)
            self.send_header("Content-Type", content_type)
            self.send_header("Content-Length", str(st.st_size))
            self.send_header("ETag", etag)
            self.send_header("Last-Modified", formatdate(st.st_mtime, usegmt=True))
            self.send_header("Cache-Control", "no-cache")
            if content_type == "application/octet-stream":
                name = urllib.parse.quote(os.path.basename(found.relative), safe="")
                self.send_header("Content-Disposition", f"attachment; filename*=UTF-8''{name}")
            if suffix == ".html":
                self.send_header("Content-Security-Policy", STATIC_PAGE_CSP)
            self._common_headers()
            self.end_headers()
            if head_only:
                return
            left = st.st_size
            while left > 0:
                chunk = fh.read(min(CHUNK, left))
                if not chunk:
                    break
                self.wfile.write(chunk)
                left -= len(chunk)

    def log_request(self, code="-", size="-") -> None:
        code_value = code.value if isinstance(code, HTTPStatus) else code
        if self.server.verbose or (isinstance(code_value, int) and code_value >= 400):
            self.log_message('"%s" %s', self.requestline[:200], str(code_value))

    def log_message(self, format, *args) -> None:
        message = (format % args).translate(self._control_char_table)  # type: ignore[attr-defined]
        print(f"{self.address_string()} {message}", file=self.server.log, flush=True)
