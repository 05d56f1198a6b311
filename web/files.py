"""Which archive file a URL names, if any: the one place that turns a request path into a
file to open. Everything else is refused, as 400 (a malformed path) or 404 (no such file
to serve), without saying which rule refused it.

A path under /files/ is percent-decoded to bytes (so `%2e%2e` is `..`), split on `/`, and
refused when it has an empty, `.` or `..` segment, a NUL or a control byte, or is too long.
What is left must be on the allow-list the caller gives (the index's originals, converted
files and thumbnails, the published page) or be a synthesized motion directly in
ARCHIVE/.avatar/synth/; its real location (symlinks resolved) must still be inside the
archive, and it must be a regular file. The SQLite index, the lock, logs, databases and
anything else under .avatar/ are never on the list.
"""

from __future__ import annotations

import os
import stat
import urllib.parse
from collections.abc import Container
from dataclasses import dataclass

from engine import archive

MAX_PATH_BYTES = 1024  # a decoded path longer than this is refused (400)
FILES_PREFIX = "/files/"


class Refused(Exception):
    """The request names nothing this server serves: `status` is 400 or 404."""

    def __init__(self, status: int, why: str) -> None:
        super().__init__(why)
        self.status = status


@dataclass(frozen=True)
class Found:
    path: bytes  # absolute, real (symlinks resolved)
    relative: bytes  # the archive-relative name asked for
    size: int
    mtime_ns: int


def decode_path(url_path: str) -> bytes:
    """The bytes a URL path names, refusing what no file name of ours can be (400)."""
    if len(url_path) > 3 * MAX_PATH_BYTES:
        raise Refused(400, "path too long")
    raw = urllib.parse.unquote_to_bytes(url_path)
    if len(raw) > MAX_PATH_BYTES:
        raise Refused(400, "path too long")
    if any(b < 0x20 or b == 0x7F for b in raw):
        raise Refused(400, "control byte in path")
    return raw


def split_relative(raw: bytes) -> bytes:
    """`a/b.bvh` from the decoded part after /files/: no empty, `.` or `..` segment (404)."""
    parts = raw.split(b"/")
    if any(p in (b"", b".", b"..") for p in parts):
        raise Refused(404, "not a plain relative path")
    return b"/".join(parts)


def _synth_name(rel: bytes) -> bool:
    prefix = (archive.DATA_DIR + "/" + archive.SYNTH_DIR + "/").encode()
    if not rel.startswith(prefix):
        return False
    name = rel[len(prefix) :]
    try:
        return archive.is_synth_name(name.decode("utf-8"))
    except UnicodeDecodeError:
        return False


def resolve(root_real: bytes, url_path: str, allowed: Container[bytes]) -> Found:
    """The file that `url_path` (starting with /files/, still percent-encoded) names.

    `root_real` is the archive's real path (os.path.realpath, as bytes); `allowed` holds the
    archive-relative names that may be served (synth files are allowed by their folder)."""
    if not url_path.startswith(FILES_PREFIX):
        raise Refused(404, "not under /files/")
    rel = split_relative(decode_path(url_path[len(FILES_PREFIX) :]))
    if rel not in allowed and not _synth_name(rel):
        raise Refused(404, "not a file the archive publishes")
    real = os.path.realpath(os.path.join(root_real, rel))
    if not real.startswith(root_real.rstrip(b"/") + b"/"):
        raise Refused(404, "outside the archive")
    inside = real[len(root_real.rstrip(b"/")) + 1 :]
    if inside.split(b"/", 1)[0] == archive.DATA_DIR.encode() and not _private_ok(inside):
        raise Refused(404, "the archive's private files")
    try:
        st = os.stat(real)
    except OSError:
        raise Refused(404, "no such file") from None
    if not stat.S_ISREG(st.st_mode):
        raise Refused(404, "not a regular file")
    return Found(real, rel, st.st_size, st.st_mtime_ns)


_PUBLIC_DATA = (b"converted", b"thumbs", archive.SYNTH_DIR.encode())


def _private_ok(inside: bytes) -> bool:
    """A link's target inside .avatar/ must still be one of its public folders."""
    parts = inside.split(b"/")
    return len(parts) == 3 and parts[1] in _PUBLIC_DATA
