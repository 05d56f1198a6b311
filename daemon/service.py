"""The daemon's loop: lock, start-up scan, supervised observer, settle, ingest, HTML.

One main thread owns the decisions (which path to ingest when, when to rescan, when to
write index.html); a few worker threads each run `ingest_file` with their own connection
(SQLite serialises their short write transactions; the lock file keeps other daemons out).
Every event, result and signal arrives on one queue. Stop with SIGINT or SIGTERM.
"""

from __future__ import annotations

import logging
import os
import queue
import signal
import sqlite3
import threading
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from engine import archive
from engine.text import printable

from . import html, ingest, stability, watcher, worker

if TYPE_CHECKING:
    from watchdog.observers.api import BaseObserver

log = logging.getLogger("avatar.daemon")


def default_workers() -> int:
    """Ingests in parallel by default: one sandboxed worker per core, at most 8."""
    return max(1, min(os.cpu_count() or 1, 8))


@dataclass(frozen=True)
class Settings:
    quiet: float = stability.DEFAULT_QUIET  # seconds a file must stay unchanged
    quiet_after_close: float = 0.1  # ... once its writer closed it (inotify close-write)
    rescan_every: float = 60.0  # periodic reconciliation scan
    workers: int = field(default_factory=default_workers)  # ingests in parallel, each in its own sandbox
    polling: bool = False  # PollingObserver (network filesystems)
    poll_interval: float = 1.0
    html_quiet: float = 0.1  # index.html: after changes stop this long...
    html_longest: float = 1.0  # ...or at least this often during a burst
    stop_grace: float = 5.0  # on SIGTERM, wait this long for running ingests
    thumbnails: bool = True  # render .avatar/thumbs/<sha256>.png (when the renderer works)
    limits: worker.Limits = field(default_factory=worker.Limits)


@dataclass(frozen=True)
class _Done:
    key: bytes
    results: list


@dataclass(frozen=True)
class _Recorded:
    path: str


@dataclass(frozen=True)
class _Job:
    key: bytes  # absolute path
    moved_from: bytes | None = None


def _log_result(r: ingest.IngestResult) -> None:
    if r.action in ("ignored", "gone", "unchanged"):
        log.debug("%s %s", r.action, printable(r.path))
        return
    detail = r.describe()
    log.info("%s %s%s (%.2f s)", r.action, printable(r.path), f": {printable(detail)}" if detail else "", r.seconds)


class Service:
    """A running daemon for one archive (it has a lifecycle, so it is a class)."""

    def __init__(self, archive_root: str | os.PathLike, settings: Settings = Settings()):
        self.root = os.path.abspath(os.fspath(archive_root))
        self.root_b = os.fsencode(self.root)
        self.settings = settings
        self.inbox: queue.Queue = queue.Queue()
        self.jobs: queue.Queue = queue.Queue()
        self.thumb_jobs: queue.Queue = queue.Queue()
        self.tracker: stability.StabilityTracker[bytes] = stability.StabilityTracker(settings.quiet)
        self.debounce = html.Debouncer(settings.html_quiet, settings.html_longest)
        self.in_flight: set[bytes] = set()
        self.again: set[bytes] = set()
        self.moved_from: dict[bytes, bytes] = {}
        self.stopping = False
        self.observer: BaseObserver | None = None
        self.conn: sqlite3.Connection | None = None
        self.lock: archive.DaemonLock | None = None
        self.next_rescan = 0.0
        self.rescan_wanted: str | None = None
        self.html_retry_at = 0.0
        self.thumbnails_on = settings.thumbnails
        self.results: list[ingest.IngestResult] | None = None  # --once: every file's final result

    # ------------------------------------------------------------------ lifecycle

    def stop(self, *_args) -> None:
        self.stopping = True  # a flag only: safe from a signal handler

    def run(self) -> int:
        """Watch until stopped (SIGINT/SIGTERM)."""
        return self._run(once=False)

    def run_once(self) -> list[ingest.IngestResult]:
        """Bring the index up to date through the same pool of workers, then the thumbnails
        and index.html, and return every file's result (`avatar daemon --once`)."""
        self.results = []
        self._run(once=True)
        return self.results

    def _run(self, once: bool) -> int:
        self.lock = archive.DaemonLock(self.root)
        try:
            try:
                self.conn = archive.open_index(self.root)
            except archive.IndexCorrupt as exc:
                aside = archive.set_aside_corrupt_index(self.root)
                log.warning("%s; moved it to %s and rebuilding it from the originals", exc, aside.name)
                self.conn = archive.open_index(self.root)
            for sub in ("converted", "thumbs"):
                os.makedirs(os.path.join(self.root, archive.DATA_DIR, sub), exist_ok=True)
            workers = [threading.Thread(target=self._work, daemon=True, name="ingest") for _ in range(self.pool)]
            for t in workers:
                t.start()
            if once:
                self._rescan("start-up")
                self._until_idle()
                for _ in workers:
                    self.jobs.put(None)  # each worker's last job: close its connection and end
                for t in workers:
                    t.join()
                if self.settings.thumbnails:
                    self._thumbnails_now()
                html.write_index(self.root, self.conn)
                return 0
            if self.settings.thumbnails:
                threading.Thread(target=self._thumbnails, daemon=True, name="thumbnails").start()
            self._start_observer()
            self._rescan("start-up")
            html.write_index(self.root, self.conn)
            for e in ingest.entries_needing_thumbnails(self.conn, self.root) if self.thumbnails_on else ():
                self.thumb_jobs.put(e)
            log.info(
                "watching %s (pid %d, %s)",
                printable(self.root),
                os.getpid(),
                "polling" if self.settings.polling else "inotify",
            )
            self._loop()
            self._drain(self.settings.stop_grace)
            if self._archive_gone():
                return 1
            html.write_index(self.root, self.conn)
            log.info("stopped")
            return 0
        finally:
            if self.observer is not None:
                self.observer.stop()
            if self.conn is not None:
                self.conn.close()
            self.lock.release()

    def _start_observer(self) -> None:
        handler = watcher.EnqueueHandler(self.inbox, self.root)
        self.observer = watcher.start_observer(self.root, handler, self.settings.polling, self.settings.poll_interval)

    def _supervise(self) -> None:
        if self.observer is not None and not self.observer.is_alive():
            log.warning("the file observer stopped; restarting it and rescanning")
            try:
                self._start_observer()
            except Exception:  # noqa: BLE001
                log.exception("cannot restart the observer (retrying; periodic rescans continue)")
                self.observer = None
            self.inbox.put(watcher.Rescan("observer restarted"))
        elif self.observer is None:
            try:
                self._start_observer()
                self.inbox.put(watcher.Rescan("observer restarted"))
            except Exception:  # noqa: BLE001
                pass

    # ------------------------------------------------------------------ the loop

    @property
    def pool(self) -> int:
        return max(1, self.settings.workers)

    def _until_idle(self) -> None:
        """--once: settle, submit and collect until no file is waiting, queued or in a worker."""
        while not self.stopping and (len(self.tracker) or self.in_flight or not self.jobs.empty()):
            try:
                self._handle(self.inbox.get(timeout=self._timeout()))
                while True:
                    self._handle(self.inbox.get_nowait())
            except queue.Empty:
                pass
            for key in self.tracker.pop_settled():
                self._submit(key)

    def _loop(self) -> None:
        while not self.stopping:
            try:
                self._step()
            except Exception:  # noqa: BLE001 - the daemon outlives any one failure
                log.exception("daemon loop error (continuing)")
                time.sleep(0.1)

    def _timeout(self) -> float:
        now = time.monotonic()
        deadlines = [self.next_rescan]
        for d in (self.tracker.next_deadline(), self.debounce.next_deadline()):
            if d is not None:
                deadlines.append(d)
        wait = min(deadlines) - now
        if len(self.tracker):
            wait = min(wait, 0.05)  # re-stat files that are still settling
        return max(0.01, min(wait, 0.2))

    def _archive_gone(self) -> bool:
        """The archive folder (or its .avatar/, where the index lives) vanished or was
        unmounted: stop rather than take an empty folder for "every file deleted"."""
        return not os.path.isdir(os.path.join(self.root, archive.DATA_DIR))

    def _step(self) -> None:
        if self._archive_gone():
            log.warning(
                "%s/%s is gone (archive deleted or unmounted): stopping", printable(self.root), archive.DATA_DIR
            )
            self.stopping = True
            return
        try:
            msg = self.inbox.get(timeout=self._timeout())
            self._handle(msg)
            while True:
                self._handle(self.inbox.get_nowait())
        except queue.Empty:
            pass
        if self.rescan_wanted:
            reason, self.rescan_wanted = self.rescan_wanted, None
            self._rescan(reason)
        for key in self.tracker.pop_settled():
            self._submit(key)
        idle = not self.in_flight and not len(self.tracker) and self.jobs.empty()
        if (self.debounce.due() or (idle and self.debounce.pending())) and time.monotonic() >= self.html_retry_at:
            try:  # nothing more coming (idle), or the burst has lasted `html_longest`: write now
                html.write_index(self.root, self.conn)
                self.debounce.done()
            except OSError as exc:
                log.warning("cannot write index.html (retrying in 5 s): %s", exc)
                self.html_retry_at = time.monotonic() + 5.0
        if time.monotonic() >= self.next_rescan:
            self._rescan("periodic")
        self._supervise()

    def _handle(self, msg) -> None:
        if isinstance(msg, watcher.Touched):
            self.tracker.touch(msg.path)
        elif isinstance(msg, watcher.Closed):
            self.tracker.closed(msg.path, self.settings.quiet_after_close)
        elif isinstance(msg, watcher.Moved):
            if msg.dest.startswith(self.root_b + os.sep.encode()):
                self.moved_from[msg.dest] = msg.src
                self.tracker.touch(msg.dest)
            self.tracker.touch(msg.src)
        elif isinstance(msg, watcher.Rescan):
            self.rescan_wanted = self.rescan_wanted or msg.reason  # once per step, however many
        elif isinstance(msg, _Recorded):
            self.debounce.changed()
        elif isinstance(msg, _Done):
            self.in_flight.discard(msg.key)
            for r in msg.results:
                _log_result(r)
                if self.results is not None and r.action != "unstable":
                    self.results.append(r)
                if r.action not in ("ignored", "gone", "unchanged"):
                    self.debounce.changed()
                if (
                    self.thumbnails_on
                    and r.entry is not None
                    and r.entry.status == "ok"
                    and r.entry.thumbnail_path is None
                ):
                    self.thumb_jobs.put(r.entry)
                if r.action == "unstable":
                    self.tracker.touch(msg.key)
            if msg.key in self.again:
                self.again.discard(msg.key)
                self.tracker.touch(msg.key)

    def _rescan(self, reason: str) -> None:
        self.next_rescan = time.monotonic() + self.settings.rescan_every
        if self._archive_gone():
            return
        assert self.conn is not None  # run() opened it
        todo = ingest.paths_needing_ingest(self.root, self.conn)
        if todo or reason != "periodic":
            log.info("scan (%s): %d file(s) to check", reason, len(todo))
        for rel in todo:
            self.tracker.found(os.path.join(self.root_b, rel))

    def _submit(self, key: bytes) -> None:
        if key in self.in_flight:
            self.again.add(key)
            return
        self.in_flight.add(key)
        self.jobs.put(_Job(key, self.moved_from.pop(key, None)))

    def _drain(self, grace: float) -> None:
        deadline = time.monotonic() + grace
        while self.in_flight and time.monotonic() < deadline:
            try:
                msg = self.inbox.get(timeout=0.05)
            except queue.Empty:
                continue
            if isinstance(msg, (_Done, _Recorded)):
                self._handle(msg)
        if self.in_flight:
            log.info("stopping with %d ingest(s) unfinished; the next start catches them up", len(self.in_flight))

    # ------------------------------------------------------------------ worker threads

    def _work(self) -> None:
        conn = archive.open_index(self.root)
        while True:
            job = self.jobs.get()
            if job is None:
                conn.close()
                return
            results = []
            try:
                kw: dict[str, Any] = dict(conn=conn, limits=self.settings.limits, quiet=0.0)
                if job.moved_from is not None:
                    results = ingest.ingest_move(job.moved_from, job.key, self.root, **kw)
                else:
                    results = [ingest.ingest_file(job.key, self.root, **kw)]
            except Exception:  # noqa: BLE001 - logged; the periodic rescan retries it
                log.exception("ingest of %s failed", printable(os.fsdecode(job.key)))
                try:
                    conn.close()
                finally:
                    conn = archive.open_index(self.root)
            finally:
                self.inbox.put(_Done(job.key, results))

    def _thumbnails_now(self) -> None:
        """--once: every missing thumbnail, one renderer process, after the ingests."""
        assert self.conn is not None  # run() opened it
        thumbs = worker.ThumbnailWorker(self.settings.limits)
        try:
            for e in ingest.entries_needing_thumbnails(self.conn, self.root):
                t = ingest.make_thumbnail(e, self.root, self.conn, thumbs)
                if not t.ok:
                    log.info("no thumbnail for %s: %s", printable(e.path), printable(t.message[:300]))
                    if t.message.startswith(("ImportError", "ModuleNotFoundError")):
                        break
        finally:
            thumbs.close()

    def _thumbnails(self) -> None:
        """One thread, one renderer process: thumbnails after ingest, never in its way."""
        conn = archive.open_index(self.root)
        thumbs = worker.ThumbnailWorker(self.settings.limits, nice=10)
        failures = 0
        while True:
            entry = self.thumb_jobs.get()
            while self.in_flight or not self.jobs.empty():  # ingests first: thumbnails use idle time
                time.sleep(0.05)
            try:
                cur = archive.get_entry(conn, entry.path_bytes)
                if cur is None or cur.status != "ok" or cur.sha256 != entry.sha256:
                    continue
                r = ingest.make_thumbnail(cur, self.root, conn, thumbs)
                if r.ok:
                    failures = 0
                    self.inbox.put(_Recorded(cur.path))
                    continue
                failures += 1
                log.info("no thumbnail for %s: %s", printable(cur.path), printable(r.message[:300]))
                if r.message.startswith(("ImportError", "ModuleNotFoundError")) or failures >= 5:
                    log.info("thumbnails are off until the daemon restarts: the renderer does not work here")
                    self.thumbnails_on = False
                    thumbs.close()
                    return
            except Exception:  # noqa: BLE001 - a thumbnail never stops the daemon
                log.exception("thumbnail of %s failed", printable(entry.path))


def run_daemon(archive_root: str | os.PathLike, settings: Settings = Settings()) -> int:
    """`avatar daemon ARCHIVE`: run until SIGINT/SIGTERM."""
    service = Service(archive_root, settings)
    signal.signal(signal.SIGTERM, service.stop)
    signal.signal(signal.SIGINT, service.stop)
    return service.run()


def run_once(archive_root: str | os.PathLike, settings: Settings = Settings()) -> list[ingest.IngestResult]:
    """`avatar daemon ARCHIVE --once`: reconcile the index with the folder through the pool of
    workers (files at rest longer than the quiet period go in at once), write the thumbnails
    and index.html, return every file's result."""
    return Service(archive_root, settings).run_once()
