"""What the live page shows, as JSON: the index's entries and the synthesized motions.

`Catalog.current()` returns a `Snapshot`: the JSON (and its gzip), an ETag, and the set of
archive-relative names the server may hand out (web.files). It is rebuilt only when the
index's generation, the synth folder or the daemon's state moves, and checked at most
every `check_every` seconds however many clients poll: a poll that finds nothing new costs
the server one indexed lookup, one folder listing and one flock probe, shared by all.

Names are text for the page's `textContent` (control characters escaped by
engine.text.printable); every link is percent-quoted from the exact bytes of the name.
"""

from __future__ import annotations

import gzip
import hashlib
import json
import os
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from engine import archive
from engine.archive import Entry
from engine.bvh.amc import asf_for_amc
from engine.render.spec import Style
from engine.text import printable

FILES = "/files/"


@dataclass(frozen=True)
class Snapshot:
    body: bytes  # the JSON
    gzipped: bytes
    etag: str
    allowed: frozenset[bytes] = field(default_factory=frozenset)  # archive-relative names to serve


def _text(value) -> str | None:
    return None if value is None else printable(str(value))


def _link(rel: bytes | None) -> str | None:
    return None if rel is None else FILES + archive.url_of(rel)


def _skeleton_of(entry: Entry) -> bytes | None:
    """An AMC's ASF (the name CMU's convention gives it), relative to the archive."""
    if not entry.path_bytes.lower().endswith(b".amc"):
        return None
    asf = asf_for_amc(os.fsdecode(entry.path_bytes))
    return os.fsencode(asf)


def _row(entry: Entry) -> tuple[dict, list[bytes]]:
    converted = os.fsencode(entry.converted_path) if entry.converted_path else None
    thumb = os.fsencode(entry.thumbnail_path) if entry.thumbnail_path else None
    skeleton = _skeleton_of(entry)
    name = entry.path.rsplit("/", 1)[-1]
    playable = converted or (entry.path_bytes if entry.path_bytes.lower().endswith(b".bvh") else None)
    row = dict(
        path=_text(entry.path),
        name=_text(name),
        category=_text(entry.category),
        status=entry.status,
        error=_text(entry.error),
        duplicate_of=_text(entry.duplicate_of),
        convention=_text(entry.convention),
        joints=entry.joints,
        frames=entry.frames,
        fps=entry.fps,
        duration=entry.duration,
        warnings=[printable(w) for w in entry.warnings],
        updated_at=entry.updated_at,
        original=_link(entry.path_bytes),
        converted=_link(converted),
        thumbnail=_link(thumb),
        skeleton=_link(skeleton),
        play=_link(playable) if entry.status in ("ok", "duplicate") else None,
    )
    return row, [r for r in (entry.path_bytes, converted, thumb, skeleton) if r is not None]


def _synth_files(root: Path) -> list[tuple[str, int, int]]:
    folder = archive.synth_dir(root)
    found = []
    try:
        with os.scandir(folder) as it:
            for e in it:
                if archive.is_synth_name(e.name) and e.is_file(follow_symlinks=False):
                    st = e.stat(follow_symlinks=False)
                    found.append((e.name, st.st_size, st.st_mtime_ns))
    except OSError:
        pass
    return sorted(found)


def style_json() -> bytes:
    """The terminal renderer's colours and sizes (engine.render.spec.Style), for the player."""
    return json.dumps(asdict(Style())).encode()


class Catalog:
    def __init__(self, root: str | os.PathLike, check_every: float = 0.25) -> None:
        self.root = Path(root)
        self.check_every = check_every
        self._lock = threading.Lock()
        self._state: tuple | None = None
        self._snapshot: Snapshot | None = None
        self._checked = 0.0

    def _generation(self) -> int | None:
        try:
            conn = archive.open_index(self.root, readonly=True)
        except archive.ArchiveError:
            return None
        try:
            return archive.generation(conn)
        finally:
            conn.close()

    def current(self) -> Snapshot:
        with self._lock:
            now = time.monotonic()
            if self._snapshot is not None and now - self._checked < self.check_every:
                return self._snapshot
            self._checked = now
            state = (self._generation(), tuple(_synth_files(self.root)), archive.daemon_running(self.root))
            if self._snapshot is None or state != self._state:
                self._snapshot = self._build(state)
                self._state = state
            return self._snapshot

    def _build(self, state: tuple) -> Snapshot:
        generation, synth, daemon = state
        entries: list[Entry] = []
        if generation is not None:
            try:
                conn = archive.open_index(self.root, readonly=True)
                try:
                    entries = archive.list_entries(conn)
                    generation = archive.generation(conn)
                finally:
                    conn.close()
            except archive.ArchiveError:
                entries = []
        rows, allowed = [], {b"index.html"}
        for e in entries:
            row, names = _row(e)
            rows.append(row)
            allowed.update(names)
        prefix = f"{archive.DATA_DIR}/{archive.SYNTH_DIR}/".encode()
        synth_rows = [
            dict(
                name=printable(name),
                size=size,
                mtime=mtime_ns / 1e9,
                url=_link(prefix + os.fsencode(name)),
            )
            for name, size, mtime_ns in synth
        ]
        counts = dict.fromkeys(archive.STATUSES, 0)
        for e in entries:
            counts[e.status] = counts.get(e.status, 0) + 1
        doc = dict(
            title=printable(os.path.basename(os.path.abspath(self.root))),
            generation=generation,
            indexed=generation is not None,
            daemon=daemon,
            counts=counts,
            clips=rows,
            synth=synth_rows,
            static_page=_link(b"index.html") if (self.root / "index.html").is_file() else None,
        )
        body = json.dumps(doc, separators=(",", ":")).encode()
        etag = '"' + hashlib.sha256(body).hexdigest()[:20] + '"'
        return Snapshot(body, gzip.compress(body, 6, mtime=0), etag, frozenset(allowed))
