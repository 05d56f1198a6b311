"""Is this file done being written? Size and mtime unchanged over a quiet period.

The clock (and for the blocking form, sleep) is injectable so tests can drive time.
Stability is only an optimisation against parsing half-written files: every later change
re-triggers ingest, so a file caught mid-write is corrected when the writer finishes.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Generic, TypeVar

Clock = Callable[[], float]
#: a file's path as the caller keeps it: str, or bytes (the daemon's, undecoded)
PathT = TypeVar("PathT", bound=str | bytes)
DEFAULT_QUIET = 0.3  # seconds


@dataclass(frozen=True)
class Signature:
    size: int
    mtime_ns: int


def signature_of(path: str | bytes) -> Signature | None:
    """(size, mtime) of a regular file, None when it is gone or not a regular file."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    if not os.path.isfile(path):
        return None
    return Signature(st.st_size, st.st_mtime_ns)


class StabilityTracker(Generic[PathT]):
    """Paths waiting to settle. `touch` on every event, `pop_settled` when polling."""

    def __init__(
        self,
        quiet: float = DEFAULT_QUIET,
        clock: Clock = time.monotonic,
        stat: Callable[[PathT], Signature | None] = signature_of,
        wall: Clock = time.time,
    ):
        self.quiet = quiet
        self.clock = clock
        self.wall = wall  # the clock file mtimes are on
        self.stat: Callable[[PathT], Signature | None] = stat
        self._seen: dict[PathT, tuple[Signature | None, float]] = {}

    def __len__(self) -> int:
        return len(self._seen)

    def __contains__(self, path: PathT) -> bool:
        return path in self._seen

    def touch(self, path: PathT) -> None:
        """Something happened to `path`: its quiet period starts again now, unless it is
        already waiting with the same size and mtime (a rescan, a repeated event)."""
        sig = self.stat(path)
        if path in self._seen and self._seen[path][0] == sig:
            return
        self._seen[path] = (sig, self.clock())

    def found(self, path: PathT) -> None:
        """A scan found `path` (nothing told us it changed): as `touch`, but a file whose mtime
        is already older than the quiet period has been still that long, so it is settled now
        (and so is an entry whose file is gone)."""
        sig = self.stat(path)
        if path in self._seen and self._seen[path][0] == sig:
            return
        still = float("inf") if sig is None else self.wall() - sig.mtime_ns / 1e9
        self._seen[path] = (sig, self.clock() - (self.quiet if still >= self.quiet else 0.0))

    def closed(self, path: PathT, quiet: float) -> None:
        """The writer closed `path` (inotify IN_CLOSE_WRITE): a shorter quiet period will do.
        If it writes again, the signature changes and the full period applies again."""
        sig = self.stat(path)
        self._seen[path] = (sig, self.clock() - max(0.0, self.quiet - quiet))

    def pop_settled(self) -> list[PathT]:
        """Paths whose signature held still for `quiet` seconds (or that are gone), removed
        from the tracker. A path whose signature changed starts its quiet period again."""
        now = self.clock()
        settled = []
        for path, (sig, since) in list(self._seen.items()):
            cur = self.stat(path)
            if cur != sig:
                self._seen[path] = (cur, now)
            elif now - since >= self.quiet:
                settled.append(path)
                del self._seen[path]
        return settled

    def next_deadline(self) -> float | None:
        """The clock time at which the earliest path could settle."""
        if not self._seen:
            return None
        return min(since for _, since in self._seen.values()) + self.quiet


def wait_until_stable(
    path: str | bytes,
    quiet: float = DEFAULT_QUIET,
    timeout: float = 60.0,
    clock: Clock = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
    interval: float = 0.05,
) -> Signature | None:
    """Block until `path` has not changed for `quiet` seconds (or `timeout` passed).
    Returns its signature then, None when the file is gone."""
    tracker: StabilityTracker[str | bytes] = StabilityTracker(quiet, clock)
    tracker.touch(path)
    deadline = clock() + timeout
    while True:
        if tracker.pop_settled() or clock() >= deadline:
            return signature_of(path)
        sleep(min(interval, quiet))
