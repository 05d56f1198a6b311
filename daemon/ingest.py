"""The one ingest function: `ingest_file(path, archive_root)`.

The watcher, `avatar daemon --once` and the tests all call it (the TUI starts the daemon
instead, it never imports daemon/). Idempotent: calling it again on an unchanged file
does nothing. It waits for the file to settle, keys it by sha256 (same content under a
new name is a duplicate; a file whose content reappears under a new name after its old
name vanished is a rename), parses and converts it in a worker process, and records the
result in the index in one transaction. A path that no longer exists loses its entry.
Originals are only ever read.
"""

from __future__ import annotations

import hashlib
import os
import sqlite3
import time
from dataclasses import dataclass, replace

from engine import archive, labels
from engine.archive import Entry

from . import stability, worker

IGNORED_SUFFIXES = (".part", "~", ".tmp", ".swp", ".crdownload", ".partial")
FINAL = ("ok", "error", "duplicate")


@dataclass(frozen=True)
class IngestResult:
    path: str  # display path relative to the archive
    action: str  # ok | error | duplicate | renamed | unchanged | removed | gone | ignored | unstable
    entry: Entry | None = None
    seconds: float = 0.0

    def describe(self) -> str:
        e = self.entry
        if self.action in ("ok", "renamed", "duplicate", "unchanged") and e is not None and e.frames is not None:
            extra = f"{e.joints} joints, {e.frames} frames, {e.convention or 'unconverted'}"
            if self.action == "duplicate":
                extra += f", same content as {e.duplicate_of}"
            return extra
        if self.action == "error" and e is not None:
            return e.error or ""
        return ""


def is_candidate(rel: bytes) -> bool:
    """An original BVH or AMC: not hidden (nor under a hidden folder like .avatar/), not a temporary name."""
    parts = rel.split(b"/")
    if any(p.startswith(b".") or not p for p in parts):
        return False
    name = parts[-1].lower()
    return name.endswith((b".bvh", b".amc")) and not name.endswith(tuple(s.encode() for s in IGNORED_SUFFIXES))


def sha256_of(path: bytes, chunk: int = 1 << 20) -> str:
    """The content key: the file's SHA-256; an AMC's covers its ASF too (the same motion on
    another skeleton is other content)."""
    h = hashlib.sha256()
    files = [path]
    if os.fsencode(path).lower().endswith(b".amc"):
        from engine.bvh.amc import asf_for_amc

        asf = asf_for_amc(os.fsdecode(path))
        if os.path.isfile(asf):
            files.append(os.fsencode(asf))
    for k, f in enumerate(files):
        if k:
            h = hashlib.sha256(h.digest() + b"\0asf\0")
        with open(f, "rb") as fh:
            while block := fh.read(chunk):
                h.update(block)
    return h.hexdigest()


def converted_rel(sha: str) -> str:
    return f"{archive.DATA_DIR}/converted/{sha}.bvh"


def thumbnail_rel(sha: str) -> str:
    return f"{archive.DATA_DIR}/thumbs/{sha}.png"


def _abs(root: bytes, rel: str | bytes) -> bytes:
    return os.path.join(root, os.fsencode(rel))


def _collect_garbage(conn: sqlite3.Connection, root: bytes, sha: str | None) -> None:
    """Delete the converted file and thumbnail of content no entry refers to any more."""
    if sha and not archive.sha256_in_use(conn, sha):
        for rel in (converted_rel(sha), thumbnail_rel(sha)):
            try:
                os.unlink(_abs(root, rel))
            except FileNotFoundError:
                pass


def _promote_duplicate(conn: sqlite3.Connection, root: bytes, old: Entry) -> None:
    """`old` no longer holds its content (removed, or rewritten): a duplicate takes over.
    Call inside a write transaction."""
    if old.status not in ("ok", "error"):
        return
    assert old.sha256 is not None  # ok and error entries have their content's hash
    for dup in archive.entries_with_sha256(conn, old.sha256):
        if dup.status == "duplicate" and dup.path_bytes != old.path_bytes and _matches(root, dup):
            archive.put_entry(
                conn,
                replace(
                    old,
                    path=dup.path,
                    category=dup.category,
                    path_bytes=dup.path_bytes,
                    size=dup.size,
                    mtime_ns=dup.mtime_ns,
                    created_at=dup.created_at,
                ),
            )
            conn.execute(
                "UPDATE entries SET duplicate_of = ? WHERE duplicate_of = ? AND sha256 = ?",
                (dup.path, old.path, old.sha256),
            )
            return


def _matches(root: bytes, e: Entry) -> bool:
    """The entry's file is still there with the size and mtime it was indexed with."""
    sig = stability.signature_of(_abs(root, e.path_bytes))
    return sig is not None and (sig.size, sig.mtime_ns) == (e.size, e.mtime_ns)


def _remove(conn: sqlite3.Connection, root: bytes, rel: bytes) -> Entry | None:
    """Drop `rel`'s entry; a duplicate of it takes over as the holder of its content."""
    with archive.write_transaction(conn):
        old = archive.remove_entry(conn, rel)
        if old is not None:
            _promote_duplicate(conn, root, old)
    if old is not None:
        _collect_garbage(conn, root, old.sha256)
    return old


def _holder(conn: sqlite3.Connection, root: bytes, sha: str, rel: bytes) -> tuple[Entry | None, Entry | None]:
    """(an entry elsewhere holding this content whose file is unchanged, one whose file is gone).
    A holder whose file changed since is neither: its own re-ingest will sort it out."""
    alive = vanished = None
    for e in archive.entries_with_sha256(conn, sha):
        if e.path_bytes == rel or e.status not in ("ok", "error"):
            continue
        full = _abs(root, e.path_bytes)
        if _matches(root, e) or (alive is None and os.path.isfile(full) and _same_content(full, sha)):
            alive = alive or e
        elif not os.path.lexists(full):
            vanished = vanished or e
    return alive, vanished


def _same_content(path: bytes, sha: str) -> bool:
    """Touched since it was indexed (mtime moved), but is it still the same content?"""
    try:
        return sha256_of(path) == sha
    except OSError:
        return False


def _duplicate_of(holder: Entry, rel: bytes, sig: stability.Signature) -> Entry:
    return replace(
        holder,
        path=archive.display_path(rel),
        category=archive.category_of(rel),
        path_bytes=rel,
        status="duplicate",
        duplicate_of=holder.path,
        size=sig.size,
        mtime_ns=sig.mtime_ns,
        created_at=0.0,
        ingest_seconds=None,
    )


LIMIT_PREFIX = "limit: "  # an error that came from a limit (time, memory, a budget), not from the file
_LIMITED_TRIED: set[tuple[bytes, bytes, int, int]] = set()  # such failures this process already retried


def failed_on_a_limit(entry: Entry | None) -> bool:
    """The entry's error came from a limit: a later run (maybe with other limits) tries again."""
    return entry is not None and entry.status == "error" and (entry.error or "").startswith(LIMIT_PREFIX)


def is_up_to_date(root: bytes, entry: Entry | None, sig: stability.Signature | None) -> bool:
    """The entry matches the file's size and mtime and nothing it names is missing. A failure
    that came from a limit is up to date only once this process has tried it again."""
    if entry is None or sig is None or entry.status not in FINAL:
        return False
    if (entry.size, entry.mtime_ns) != (sig.size, sig.mtime_ns):
        return False
    if failed_on_a_limit(entry) and (root, entry.path_bytes, sig.size, sig.mtime_ns) not in _LIMITED_TRIED:
        return False
    if entry.path_bytes.lower().endswith(b".amc") and _asf_changed(root, entry):
        return False  # an AMC whose skeleton arrived or changed since it was read
    return entry.converted_path is None or os.path.isfile(_abs(root, entry.converted_path))


NO_SKELETON = "no skeleton for this AMC"  # the start of engine.load_motion's message


def _asf_of(root: bytes, rel: bytes) -> bytes:
    from engine.bvh.amc import asf_for_amc

    return os.fsencode(asf_for_amc(os.fsdecode(_abs(root, rel))))


def _asf_changed(root: bytes, entry: Entry) -> bool:
    """The ASF beside an AMC entry arrived after it waited for one, or changed after it was read."""
    try:
        mtime = os.stat(_asf_of(root, entry.path_bytes)).st_mtime
    except OSError:
        return False
    return (entry.status == "error" and (entry.error or "").startswith(NO_SKELETON)) or mtime > entry.updated_at


def _amcs_of(root: bytes, rel: bytes) -> list[bytes]:
    """The AMC files beside an ASF that name it (CMU's naming), relative to the archive."""
    folder = os.path.dirname(_abs(root, rel))
    try:
        names = sorted(os.listdir(folder))
    except OSError:
        return []
    out = []
    for n in names:
        cand = os.path.relpath(os.path.join(folder, n), root)
        if is_candidate(cand) and n.lower().endswith(b".amc") and _asf_of(root, cand) == _abs(root, rel):
            out.append(cand)
    return out


def ingest_file(
    path: str | bytes | os.PathLike,
    archive_root: str | os.PathLike,
    *,
    conn: sqlite3.Connection | None = None,
    limits: worker.Limits = worker.Limits(),
    quiet: float = stability.DEFAULT_QUIET,
) -> IngestResult:
    """Bring the index in line with the file at `path` (absolute, or relative to the archive).

    `quiet`: seconds the file must stay unchanged first (0 when the caller already waited).
    Thumbnails are a separate step (`make_thumbnail`), so a renderer never delays an ingest.
    """
    t0 = time.perf_counter()
    root = os.path.abspath(os.fsencode(archive_root))
    rel = archive.relative_path_bytes(archive_root, path)
    shown = archive.display_path(rel)
    if rel.endswith(labels.SUFFIX.encode()):
        return ingest_sidecar(rel, archive_root, conn=conn)
    if not is_candidate(rel):
        if rel.lower().endswith(b".asf") and is_candidate(rel[:-4] + b".bvh"):  # a skeleton: its motions again
            amcs = _amcs_of(os.path.abspath(os.fsencode(archive_root)), rel)
            results = [ingest_file(a, archive_root, conn=conn, limits=limits, quiet=quiet) for a in amcs]
            return next(
                (r for r in reversed(results) if r.action not in ("unchanged", "ignored")),
                IngestResult(shown, "ignored"),
            )
        return IngestResult(shown, "ignored")
    own = conn is None
    if conn is None:
        conn = archive.open_index(archive_root)
    try:
        return _ingest(conn, root, rel, shown, limits, quiet, t0)
    finally:
        if own:
            conn.close()


def _ingest(conn, root, rel, shown, limits, quiet, t0) -> IngestResult:
    full = _abs(root, rel)
    took = lambda: time.perf_counter() - t0  # noqa: E731
    sig = stability.wait_until_stable(full, quiet) if quiet > 0 else stability.signature_of(full)
    if sig is None:
        old = _remove(conn, root, rel)
        return IngestResult(shown, "removed" if old else "gone", old, took())
    existing = archive.get_entry(conn, rel)
    if is_up_to_date(root, existing, sig):
        return IngestResult(shown, "unchanged", existing, took())
    try:
        sha = sha256_of(full)
    except OSError:
        return IngestResult(shown, "unstable", existing, took())
    if stability.signature_of(full) != sig:
        return IngestResult(shown, "unstable", existing, took())
    old_sha = existing.sha256 if existing else None

    def finish(entry: Entry, action: str) -> IngestResult:
        if old_sha != sha:
            _collect_garbage(conn, root, old_sha)
        return IngestResult(shown, action, entry, took())

    if (
        existing is not None
        and existing.sha256 == sha
        and existing.status in FINAL
        and is_up_to_date(root, replace(existing, size=sig.size, mtime_ns=sig.mtime_ns), sig)
    ):
        entry = replace(existing, size=sig.size, mtime_ns=sig.mtime_ns)  # touched, same content
        with archive.write_transaction(conn):
            archive.put_entry(conn, entry)
        return IngestResult(shown, "unchanged", entry, took())

    with archive.write_transaction(conn):
        alive, vanished = _holder(conn, root, sha, rel)
        if alive is None and vanished is not None:  # the same content moved here: keep its entry
            archive.rename_entry(conn, vanished.path_bytes, rel)
            renamed = archive.get_entry(conn, rel)
            assert renamed is not None  # renamed just now, in this transaction
            entry = replace(renamed, size=sig.size, mtime_ns=sig.mtime_ns)
            archive.put_entry(conn, entry)
            action = "renamed"
        elif alive is not None:
            entry = _duplicate_of(alive, rel, sig)
            archive.put_entry(conn, entry)
            action = "duplicate"
        else:
            entry = archive.new_entry(
                rel,
                "pending",
                sha256=sha,
                size=sig.size,
                mtime_ns=sig.mtime_ns,
                created_at=existing.created_at if existing else 0.0,
            )
            archive.put_entry(conn, entry)
            action = None
        if existing is not None and existing.sha256 != sha:
            _promote_duplicate(conn, root, existing)  # this path no longer holds its old content
    if action is not None:
        return finish(archive.get_entry(conn, rel) or entry, action)

    # parse and convert in a worker process
    os.makedirs(os.path.join(root, archive.DATA_DIR.encode(), b"converted"), exist_ok=True)
    result = worker.parse_and_convert(full, os.fsdecode(_abs(root, converted_rel(sha))), limits)
    if result.limited:
        result = replace(result, error=LIMIT_PREFIX + (result.error or "a limit"))
        _LIMITED_TRIED.add((root, rel, sig.size, sig.mtime_ns))
    thumb_rel = thumbnail_rel(sha)
    have_thumb = result.error is None and os.path.isfile(_abs(root, thumb_rel))
    with archive.write_transaction(conn):
        alive, _ = _holder(conn, root, sha, rel)  # another ingest may have finished the same content
        if alive is not None:
            entry = _duplicate_of(alive, rel, sig)
        else:
            entry = archive.new_entry(
                rel,
                "ok" if result.error is None else "error",
                error=result.error,
                sha256=sha,
                size=sig.size,
                mtime_ns=sig.mtime_ns,
                frames=result.frames,
                joints=result.joints,
                fps=result.fps,
                duration=result.duration,
                convention=result.convention,
                converted_path=converted_rel(sha) if result.converted else None,
                thumbnail_path=thumb_rel if have_thumb else None,
                warnings=result.warnings,
                ingest_seconds=took(),
                created_at=existing.created_at if existing else 0.0,
            )
        archive.put_entry(conn, entry)
    return finish(archive.get_entry(conn, rel) or entry, entry.status)


def ingest_move(src: str | bytes, dest: str | bytes, archive_root: str | os.PathLike, **kw) -> list[IngestResult]:
    """A rename inside the archive: the entry follows the file, then both paths are checked."""
    root = os.path.abspath(os.fsencode(archive_root))
    a = archive.relative_path_bytes(archive_root, src)
    b = archive.relative_path_bytes(archive_root, dest)
    given = kw.pop("conn", None)
    conn = given or archive.open_index(archive_root)
    try:
        if is_candidate(a) and is_candidate(b) and not os.path.exists(_abs(root, a)):
            with archive.write_transaction(conn):
                if archive.get_entry(conn, a) is not None:
                    archive.rename_entry(conn, a, b)
        return [ingest_file(dest, archive_root, conn=conn, **kw), ingest_file(src, archive_root, conn=conn, **kw)]
    finally:
        if given is None:
            conn.close()


def _clip_of_sidecar(root: bytes, rel: bytes) -> bytes:
    """The clip a sidecar labels: NAME.bvh (or NAME.amc) beside NAME.labels.csv (NAME.bvh when neither is there)."""
    base = rel[: -len(labels.SUFFIX)]
    for ext in (b".bvh", b".amc", b".BVH", b".AMC"):
        if os.path.isfile(_abs(root, base + ext)):
            return base + ext
    return base + b".bvh"


def ingest_sidecar(
    rel: bytes, archive_root: str | os.PathLike, *, conn: sqlite3.Connection | None = None
) -> IngestResult:
    """Index a clip's labels file (engine.labels) and refresh its clip's entry, so readers of
    the index see the clip change; a removed sidecar leaves the index the same way."""
    t0 = time.perf_counter()
    root = os.path.abspath(os.fsencode(archive_root))
    shown = archive.display_path(rel)
    own = conn is None
    if conn is None:
        conn = archive.open_index(archive_root)
    try:
        full = _abs(root, rel)
        clip = _clip_of_sidecar(root, rel)
        sig = stability.signature_of(full)
        with archive.write_transaction(conn):
            known = archive.list_sidecars(conn).get(rel)
            if sig is None:
                if not archive.remove_sidecar(conn, rel):
                    return IngestResult(shown, "gone", None, time.perf_counter() - t0)
                action = "removed"
            elif known is not None and (known.size, known.mtime_ns) == (sig.size, sig.mtime_ns):
                return IngestResult(shown, "unchanged", None, time.perf_counter() - t0)
            else:
                try:
                    ranges = tuple((r.start, r.end, r.label) for r in labels.read_sidecar(os.fsdecode(full)))
                    error = None
                except (labels.LabelError, OSError, ValueError) as exc:
                    ranges, error = (), str(exc)
                archive.put_sidecar(conn, archive.Sidecar(rel, clip, sig.size, sig.mtime_ns, ranges, error))
                action = "ok" if error is None else "error"
            entry = archive.get_entry(conn, clip)
            if entry is not None:
                archive.put_entry(conn, entry)  # the clip's labels changed: its entry is new to readers
        return IngestResult(shown, action, entry, time.perf_counter() - t0)
    finally:
        if own:
            conn.close()


def paths_needing_ingest(archive_root: str | os.PathLike, conn: sqlite3.Connection) -> list[bytes]:
    """The reconciliation scan: originals that are new, changed, pending or whose generated
    files are missing, and entries whose originals are gone; sidecars new, changed or gone.
    Relative paths, sorted."""
    root = os.path.abspath(os.fsencode(archive_root))
    known = {e.path_bytes: e for e in archive.list_entries(conn)}
    sidecars = archive.list_sidecars(conn)
    todo: list[bytes] = []
    seen: set[bytes] = set()
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith(b"."))
        for name in sorted(filenames):
            full = os.path.join(dirpath, name)
            rel = os.path.relpath(full, root).replace(os.sep.encode(), b"/")
            if rel.endswith(labels.SUFFIX.encode()):
                seen.add(rel)
                sc, sig = sidecars.get(rel), stability.signature_of(full)
                if sc is None or sig is None or (sc.size, sc.mtime_ns) != (sig.size, sig.mtime_ns):
                    todo.append(rel)
                continue
            if not is_candidate(rel):
                continue
            seen.add(rel)
            if not is_up_to_date(root, known.get(rel), stability.signature_of(full)):
                todo.append(rel)
    todo.extend(rel for rel in known if rel not in seen)
    todo.extend(rel for rel in sidecars if rel not in seen)
    return sorted(todo)


def entries_needing_thumbnails(conn: sqlite3.Connection, archive_root: str | os.PathLike) -> list[Entry]:
    """`ok` entries without a thumbnail file, one per content."""
    root = os.path.abspath(os.fsencode(archive_root))
    out, seen = [], set()
    for e in archive.list_entries(conn):
        if e.status != "ok" or e.sha256 in seen:
            continue
        if e.thumbnail_path is None or not os.path.isfile(_abs(root, e.thumbnail_path)):
            seen.add(e.sha256)
            out.append(e)
    return out


def make_thumbnail(
    entry: Entry, archive_root: str | os.PathLike, conn: sqlite3.Connection, thumbs: worker.ThumbnailWorker
) -> worker.ThumbnailResult:
    """Render .avatar/thumbs/<sha256>.png for an `ok` entry (from its converted clip, else
    the original) and record it on every entry with that content. Failures are results."""
    root = os.path.abspath(os.fsencode(archive_root))
    assert entry.sha256 is not None  # an ok entry has its content's hash
    rel = thumbnail_rel(entry.sha256)
    out = _abs(root, rel)
    if not os.path.isfile(out):
        source = _abs(root, entry.converted_path) if entry.converted_path else _abs(root, entry.path_bytes)
        os.makedirs(os.path.dirname(out), exist_ok=True)
        result = thumbs.render(source, os.fsdecode(out))
        if not result.ok:
            return result
    with archive.write_transaction(conn):
        archive.set_thumbnail(conn, entry.sha256, rel)
    return worker.ThumbnailResult(True)
