"""The archive's index: one SQLite file, ARCHIVE/.avatar/index.sqlite, in WAL mode.

The daemon is the one writer; the TUI and `avatar archive ls` read. Everything the
daemon generates lives in ARCHIVE/.avatar/ (never mistaken for an original, never
re-triggering ingest) plus ARCHIVE/index.html. See docs/archive.md.

Paths are keyed by their exact bytes relative to the archive (`path_bytes`, POSIX
separators), so names that are not UTF-8 round-trip; `path` is the same name as text
(undecodable bytes shown as \\xNN). `generation(conn)` changes whenever any entry changes:
poll it to refresh a view cheaply. `daemon_running(root)` tells whether a daemon holds
the archive's lock file. Standard library only.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import sqlite3
import time
import urllib.parse
from collections.abc import Iterator
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

from engine.errors import AvatarError

SCHEMA_VERSION = 1
DATA_DIR = ".avatar"
INDEX_NAME = "index.sqlite"
LOCK_NAME = "daemon.lock"
UNCATEGORIZED = "uncategorized"
STATUSES = ("ok", "error", "pending", "duplicate")
BUSY_TIMEOUT_MS = 10_000

_SCHEMA = f"""
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value INTEGER NOT NULL);
INSERT OR IGNORE INTO meta (key, value) VALUES ('schema', {SCHEMA_VERSION}), ('generation', 0);
CREATE TABLE IF NOT EXISTS entries (
    path_bytes     BLOB PRIMARY KEY,
    path           TEXT NOT NULL,
    category       TEXT NOT NULL,
    status         TEXT NOT NULL CHECK (status IN ('ok', 'error', 'pending', 'duplicate')),
    error          TEXT,
    sha256         TEXT,
    size           INTEGER,
    mtime_ns       INTEGER,
    frames         INTEGER,
    joints         INTEGER,
    fps            REAL,
    duration       REAL,
    convention     TEXT,
    converted_path TEXT,
    thumbnail_path TEXT,
    duplicate_of   TEXT,
    warnings       TEXT NOT NULL DEFAULT '[]',
    ingest_seconds REAL,
    created_at     REAL NOT NULL,
    updated_at     REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS sidecars (
    path_bytes     BLOB PRIMARY KEY,
    clip_bytes     BLOB NOT NULL,
    size           INTEGER,
    mtime_ns       INTEGER,
    labels         TEXT NOT NULL DEFAULT '[]',
    error          TEXT
);
CREATE INDEX IF NOT EXISTS entries_sha256 ON entries (sha256);
CREATE INDEX IF NOT EXISTS entries_category ON entries (category, path);
CREATE TRIGGER IF NOT EXISTS entries_gen_insert AFTER INSERT ON entries
    BEGIN UPDATE meta SET value = value + 1 WHERE key = 'generation'; END;
CREATE TRIGGER IF NOT EXISTS entries_gen_update AFTER UPDATE ON entries
    BEGIN UPDATE meta SET value = value + 1 WHERE key = 'generation'; END;
CREATE TRIGGER IF NOT EXISTS entries_gen_delete AFTER DELETE ON entries
    BEGIN UPDATE meta SET value = value + 1 WHERE key = 'generation'; END;
"""


class ArchiveError(AvatarError, RuntimeError):
    """The index cannot be opened or used (missing, newer schema, locked by a daemon)."""


class IndexCorrupt(ArchiveError):
    """The index file is not a readable SQLite database (it can be rebuilt from the originals)."""


@dataclass(frozen=True)
class Entry:
    """One original file of the archive. Paths are relative to the archive root."""

    path: str  # display text of the relative path (undecodable bytes as \xNN)
    category: str  # first folder, or "uncategorized" for top-level files
    status: str  # ok | error | pending | duplicate
    error: str | None = None  # None when ok; for errors "file:line: message"
    frames: int | None = None
    joints: int | None = None  # joint count of the source skeleton
    fps: float | None = None
    duration: float | None = None  # seconds
    sha256: str | None = None
    convention: str | None = None  # the source skeleton's convention (from engine.retarget)
    converted_path: str | None = None  # e.g. ".avatar/converted/<sha256>.bvh"
    thumbnail_path: str | None = None  # e.g. ".avatar/thumbs/<sha256>.png" once rendered
    duplicate_of: str | None = None  # for status "duplicate": the path holding this content
    warnings: tuple[str, ...] = ()
    size: int | None = None
    mtime_ns: int | None = None
    ingest_seconds: float | None = None
    created_at: float = 0.0  # seconds since the epoch
    updated_at: float = 0.0
    path_bytes: bytes = b""  # the exact relative path (the key)


_COLUMNS = tuple(f.name for f in fields(Entry))


# --------------------------------------------------------------------------- paths


def data_dir(archive_root: str | os.PathLike) -> Path:
    return Path(archive_root) / DATA_DIR


def index_path(archive_root: str | os.PathLike) -> Path:
    return data_dir(archive_root) / INDEX_NAME


def lock_path(archive_root: str | os.PathLike) -> Path:
    return data_dir(archive_root) / LOCK_NAME


def relative_path_bytes(archive_root: str | os.PathLike, path: str | os.PathLike | bytes) -> bytes:
    """The key of `path` (absolute or relative to the archive): exact bytes, '/'-separated."""
    root = os.path.abspath(os.fsencode(archive_root))
    p = os.fsencode(path)
    if not os.path.isabs(p):
        p = os.path.join(root, p)
    rel = os.path.relpath(os.path.abspath(p), root)
    if rel == b"." or rel.startswith(b".." + os.sep.encode()) or rel == b"..":
        raise ValueError(f"{os.fsdecode(p)!r} is not inside the archive {os.fsdecode(root)!r}")
    return rel.replace(os.sep.encode(), b"/")


def display_path(path_bytes: bytes) -> str:
    """Text for a relative path: exact for UTF-8 names, undecodable bytes as \\xNN."""
    return path_bytes.decode("utf-8", errors="backslashreplace")


def category_of(path_bytes: bytes) -> str:
    head, sep, _ = path_bytes.partition(b"/")
    return display_path(head) if sep else UNCATEGORIZED


def original_path(archive_root: str | os.PathLike, entry: Entry) -> Path:
    """The absolute path of an entry's original file."""
    return Path(os.fsdecode(os.path.join(os.fsencode(archive_root), entry.path_bytes)))


def url_of(path_bytes: bytes) -> str:
    """A relative URL for the file (every unsafe byte percent-quoted)."""
    return urllib.parse.quote(path_bytes, safe="/")


# --------------------------------------------------------------------------- opening


def _refuse_non_file(path: Path) -> None:
    """ArchiveError when something other than a regular file sits where the index (or its
    folder) must be: a directory, a FIFO, a device. SQLite would fail obscurely or hang."""
    import stat

    for p, want in ((path.parent, stat.S_ISDIR), (path, stat.S_ISREG)):
        try:
            mode = os.stat(p).st_mode
        except FileNotFoundError:
            return
        except OSError as exc:
            raise ArchiveError(f"{p}: cannot use it: {exc.strerror or exc}") from None
        if not want(mode):
            kind = "a directory" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode) else "not a regular file"
            if want is stat.S_ISDIR:
                kind = "a file, not a folder"
            raise ArchiveError(f"{p}: is {kind}, where avatar keeps its index; move it away and run again")


def open_index(archive_root: str | os.PathLike, readonly: bool = False) -> sqlite3.Connection:
    """Open (and for writers create) ARCHIVE/.avatar/index.sqlite: WAL, busy timeout.

    Readers pass readonly=True; that raises ArchiveError when no index exists yet.
    The connection is in autocommit mode; writers group changes with `write_transaction`.
    """
    path = index_path(archive_root)
    _refuse_non_file(path)
    if readonly:
        if not path.is_file():
            raise ArchiveError(f"{path}: no index yet (start the daemon: avatar daemon {archive_root})")
        uri = "file:" + urllib.parse.quote(os.fspath(path.resolve())) + "?mode=ro"
        conn = sqlite3.connect(uri, uri=True, timeout=BUSY_TIMEOUT_MS / 1000, isolation_level=None)
    else:
        path.parent.mkdir(parents=True, exist_ok=True)
        conn = sqlite3.connect(os.fspath(path), timeout=BUSY_TIMEOUT_MS / 1000, isolation_level=None)
    try:
        conn.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}")
        if not readonly:
            conn.execute("PRAGMA journal_mode = WAL")
            conn.execute("PRAGMA synchronous = NORMAL")
            conn.executescript("BEGIN IMMEDIATE;" + _SCHEMA + "COMMIT;")
        row = conn.execute("SELECT value FROM meta WHERE key = 'schema'").fetchone()
    except sqlite3.OperationalError as exc:
        conn.close()
        raise ArchiveError(f"{path}: {exc}") from None
    except sqlite3.DatabaseError as exc:
        conn.close()
        raise IndexCorrupt(f"{path}: not an avatar index ({exc})") from None
    if row is None or row[0] > SCHEMA_VERSION:
        conn.close()
        raise ArchiveError(f"{path}: index schema {row and row[0]} is newer than this avatar ({SCHEMA_VERSION})")
    return conn


@contextlib.contextmanager
def write_transaction(conn: sqlite3.Connection) -> Iterator[sqlite3.Connection]:
    """BEGIN IMMEDIATE ... COMMIT (ROLLBACK on error): all of a change or none of it."""
    conn.execute("BEGIN IMMEDIATE")
    try:
        yield conn
    except BaseException:
        conn.execute("ROLLBACK")
        raise
    conn.execute("COMMIT")


# --------------------------------------------------------------------------- queries


def _entry(row: tuple) -> Entry:
    d = dict(zip(_COLUMNS, row, strict=True))
    d["warnings"] = tuple(json.loads(d["warnings"] or "[]"))
    d["path_bytes"] = bytes(d["path_bytes"])
    return Entry(**d)


_SELECT = "SELECT " + ", ".join(_COLUMNS) + " FROM entries"


def list_entries(conn: sqlite3.Connection, category: str | None = None) -> list[Entry]:
    """Every entry, ordered by category then path."""
    if category is None:
        rows = conn.execute(_SELECT + " ORDER BY category, path_bytes").fetchall()
    else:
        rows = conn.execute(_SELECT + " WHERE category = ? ORDER BY path_bytes", (category,)).fetchall()
    return [_entry(r) for r in rows]


def get_entry(conn: sqlite3.Connection, path: str | bytes) -> Entry | None:
    key = path if isinstance(path, bytes) else os.fsencode(path)
    row = conn.execute(_SELECT + " WHERE path_bytes = ?", (key,)).fetchone()
    return None if row is None else _entry(row)


def entries_with_sha256(conn: sqlite3.Connection, sha256: str) -> list[Entry]:
    rows = conn.execute(_SELECT + " WHERE sha256 = ? ORDER BY created_at, path_bytes", (sha256,)).fetchall()
    return [_entry(r) for r in rows]


def generation(conn: sqlite3.Connection) -> int:
    """A counter that grows with every change to any entry (cheap to poll)."""
    return int(conn.execute("SELECT value FROM meta WHERE key = 'generation'").fetchone()[0])


@dataclass(frozen=True)
class Sidecar:
    """A clip's labels file (engine.labels), as the daemon last read it: `labels` the ranges
    [(start, end, label)], or `error` the reason it could not be read."""

    path_bytes: bytes
    clip_bytes: bytes
    size: int | None
    mtime_ns: int | None
    labels: tuple[tuple[int, int, str], ...]
    error: str | None


def list_sidecars(conn: sqlite3.Connection) -> dict[bytes, Sidecar]:
    """Every indexed sidecar, by its own relative path (none in an index from before labels)."""
    try:
        rows = conn.execute("SELECT path_bytes, clip_bytes, size, mtime_ns, labels, error FROM sidecars").fetchall()
    except sqlite3.OperationalError:  # an index written before sidecars, opened read-only
        return {}
    return {
        bytes(r[0]): Sidecar(bytes(r[0]), bytes(r[1]), r[2], r[3], tuple(tuple(x) for x in json.loads(r[4])), r[5])
        for r in rows
    }


def put_sidecar(conn: sqlite3.Connection, sc: Sidecar) -> None:
    conn.execute(
        "INSERT OR REPLACE INTO sidecars (path_bytes, clip_bytes, size, mtime_ns, labels, error) "
        "VALUES (?, ?, ?, ?, ?, ?)",
        (sc.path_bytes, sc.clip_bytes, sc.size, sc.mtime_ns, json.dumps([list(x) for x in sc.labels]), sc.error),
    )


def remove_sidecar(conn: sqlite3.Connection, path_bytes: bytes) -> bool:
    return conn.execute("DELETE FROM sidecars WHERE path_bytes = ?", (path_bytes,)).rowcount > 0


def status_counts(conn: sqlite3.Connection) -> dict[str, int]:
    counts = dict.fromkeys(STATUSES, 0)
    counts.update(conn.execute("SELECT status, count(*) FROM entries GROUP BY status").fetchall())
    return counts


def entry_as_dict(entry: Entry) -> dict:
    """JSON-ready: every field but path_bytes; warnings as a list."""
    d = asdict(entry)
    del d["path_bytes"]
    d["warnings"] = list(entry.warnings)
    return d


# --------------------------------------------------------------------------- writes (the daemon)


def put_entry(conn: sqlite3.Connection, entry: Entry) -> None:
    """Insert or replace the entry for entry.path_bytes (keeps the first created_at)."""
    d = entry_as_dict(entry)
    d["path_bytes"] = entry.path_bytes
    d["warnings"] = json.dumps(list(entry.warnings))
    now = time.time()
    d["updated_at"] = now
    d["created_at"] = entry.created_at or now
    cols = ", ".join(_COLUMNS)
    marks = ", ".join(f":{c}" for c in _COLUMNS)
    update = ", ".join(f"{c} = excluded.{c}" for c in _COLUMNS if c not in ("path_bytes", "created_at"))
    conn.execute(f"INSERT INTO entries ({cols}) VALUES ({marks}) ON CONFLICT (path_bytes) DO UPDATE SET {update}", d)


def new_entry(path_bytes: bytes, status: str, **values: Any) -> Entry:
    """An Entry for `path_bytes` with its display path and category filled in."""
    return Entry(
        path=display_path(path_bytes), category=category_of(path_bytes), status=status, path_bytes=path_bytes, **values
    )


def remove_entry(conn: sqlite3.Connection, path_bytes: bytes) -> Entry | None:
    old = get_entry(conn, path_bytes)
    if old is not None:
        conn.execute("DELETE FROM entries WHERE path_bytes = ?", (path_bytes,))
    return old


def rename_entry(conn: sqlite3.Connection, old: bytes, new: bytes) -> bool:
    """Move an entry to a new path (replacing any entry there). False when `old` has none."""
    if get_entry(conn, old) is None:
        return False
    conn.execute("DELETE FROM entries WHERE path_bytes = ?", (new,))
    conn.execute(
        "UPDATE entries SET path_bytes = ?, path = ?, category = ?, updated_at = ? WHERE path_bytes = ?",
        (new, display_path(new), category_of(new), time.time(), old),
    )
    conn.execute("UPDATE entries SET duplicate_of = ? WHERE duplicate_of = ?", (display_path(new), display_path(old)))
    return True


def set_thumbnail(conn: sqlite3.Connection, sha256: str, thumbnail_path: str | None) -> None:
    conn.execute(
        "UPDATE entries SET thumbnail_path = ?, updated_at = ? WHERE sha256 = ? AND thumbnail_path IS NOT ?",
        (thumbnail_path, time.time(), sha256, thumbnail_path),
    )


def sha256_in_use(conn: sqlite3.Connection, sha256: str) -> bool:
    return conn.execute("SELECT 1 FROM entries WHERE sha256 = ? LIMIT 1", (sha256,)).fetchone() is not None


def set_aside_corrupt_index(archive_root: str | os.PathLike) -> Path:
    """Rename an unreadable index (and its -wal/-shm) out of the way; the daemon rebuilds it
    from the originals. Returns the new name of the index file."""
    path = index_path(archive_root)
    aside = path.with_name(f"{path.name}.corrupt-{time.strftime('%Y%m%dT%H%M%S')}")
    for suffix in ("", "-wal", "-shm"):
        try:
            os.replace(f"{path}{suffix}", f"{aside}{suffix}")
        except FileNotFoundError:
            pass
    return aside


# --------------------------------------------------------------------------- the daemon's lock


def daemon_pid(archive_root: str | os.PathLike) -> int | None:
    """The pid of the daemon holding ARCHIVE/.avatar/daemon.lock, or None when none runs."""
    path = lock_path(archive_root)
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            text = os.pread(fd, 64, 0).decode("ascii", "replace").strip()
            return int(text) if text.isdigit() else -1
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def daemon_running(archive_root: str | os.PathLike) -> bool:
    """True while a daemon process holds the archive's lock (a crashed one releases it)."""
    return daemon_pid(archive_root) is not None


class DaemonLock:
    """The daemon's exclusive flock on ARCHIVE/.avatar/daemon.lock, holding its pid."""

    def __init__(self, archive_root: str | os.PathLike, wait: float = 0.25):
        path = lock_path(archive_root)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        deadline = time.monotonic() + wait  # a reader's probe holds a shared lock for microseconds
        while True:
            try:
                fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    pid = os.pread(self.fd, 64, 0).decode("ascii", "replace").strip()
                    os.close(self.fd)
                    raise ArchiveError(f"a daemon (pid {pid or '?'}) already runs for {archive_root}") from None
                time.sleep(0.02)
        os.ftruncate(self.fd, 0)
        os.pwrite(self.fd, f"{os.getpid()}\n".encode(), 0)
        os.fsync(self.fd)

    def release(self) -> None:
        if self.fd >= 0:
            os.ftruncate(self.fd, 0)
            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = -1


# --------------------------------------------------------------------------- synthesized motions


SYNTH_DIR = "synth"
SYNTH_SUFFIXES = (".bvh",)


def synth_dir(archive_root: str | os.PathLike) -> Path:
    """ARCHIVE/.avatar/synth/: synthesized motions kept with the archive (`avatar synth
    --publish`, the TUI's save), which `avatar serve` lists and plays. Not ingested (hidden)."""
    return data_dir(archive_root) / SYNTH_DIR


def is_synth_name(name: str) -> bool:
    """A file name `avatar serve` lists in the synth folder: not hidden, not a temporary, .bvh."""
    return not name.startswith(".") and name.endswith(SYNTH_SUFFIXES) and "/" not in name
