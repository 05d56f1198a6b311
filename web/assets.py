"""The page's own files (web/static: the live index, the player, their script and style,
and three.js vendored at a pinned version), read into memory once with their gzip, so a
request for them never touches the file system: a URL either is a key of `Assets.files`
or is not served.
"""

from __future__ import annotations

import base64
import gzip
import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

STATIC = Path(__file__).resolve().parent / "static"

TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".json": "application/json",
    ".png": "image/png",
    ".svg": "image/svg+xml",
    "": "text/plain; charset=utf-8",  # LICENSE, VERSION
}

PAGES = {"/": "index.html", "/player": "player.html"}  # the two pages, by their URLs

_INLINE_SCRIPT = re.compile(rb"<script type=\"importmap\">(.*?)</script>", re.S)


@dataclass(frozen=True)
class Asset:
    body: bytes
    gzipped: bytes
    content_type: str
    etag: str


def _asset(path: Path) -> Asset:
    body = path.read_bytes()
    etag = '"' + hashlib.sha256(body).hexdigest()[:20] + '"'
    return Asset(body, gzip.compress(body, 9, mtime=0), TYPES.get(path.suffix, TYPES[""]), etag)


class Assets:
    def __init__(self, folder: Path = STATIC) -> None:
        self.files: dict[str, Asset] = {}
        for path in sorted(folder.rglob("*")):
            if path.is_file() and not path.name.startswith("."):
                rel = path.relative_to(folder).as_posix()
                self.files["/static/" + rel] = _asset(path)
        for url, name in PAGES.items():
            self.files[url] = self.files["/static/" + name]
        # the import maps are the only inline scripts: allowed by their hashes, nothing else
        self.script_hashes = sorted(
            {
                "'sha256-" + base64.b64encode(hashlib.sha256(m.group(1)).digest()).decode() + "'"
                for name in PAGES.values()
                for m in _INLINE_SCRIPT.finditer((folder / name).read_bytes())
            }
        )

    def get(self, url: str) -> Asset | None:
        return self.files.get(url)

    @property
    def csp(self) -> str:
        """The pages' Content-Security-Policy: scripts, styles and data from this server only."""
        return (
            "default-src 'none'; script-src 'self' " + " ".join(self.script_hashes) + "; style-src 'self'; "
            "img-src 'self' data:; connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'"
        )
