"""Messages that travel up (attributes down, messages up). Workers and the render
thread post these; screens and the app handle them on the event loop."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from textual.message import Message


class FrameReady(Message):
    """The render thread drew a frame for a viewport."""

    def __init__(self, image: Any, serial: int, encoded: Any = None) -> None:
        super().__init__()
        self.image = image  # (H, W, 3) uint8
        self.serial = serial
        # made on the render thread: for half-block viewports the image's Strips and the cells
        # that changed since the previous frame (tui.widgets.halfblock.Encoded); for sixel and
        # kitty ((columns, rows), the picture's escape codes)
        self.encoded = encoded


class ArchiveChanged(Message):
    """The archive's index (or folder) changed: here are its entries now."""

    def __init__(self, entries: list) -> None:
        super().__init__()
        self.entries = entries


class Progress(Message):
    """Long work moved on. fraction in [0, 1]; done=True at the end (ok or not)."""

    def __init__(self, job: str, fraction: float, text: str = "", done: bool = False, error: str | None = None) -> None:
        super().__init__()
        self.job = job
        self.fraction = fraction
        self.text = text
        self.done = done
        self.error = error


class DatabaseReady(Message):
    """A motion database was built, rebuilt or loaded."""

    def __init__(self, database: Any, source: str) -> None:
        super().__init__()
        self.database = database
        self.source = source


class PlayRequest(Message):
    """Someone wants a motion in the player (a clip preview, a synthesized motion)."""

    def __init__(self, item: PlayItem) -> None:
        super().__init__()
        self.item = item


class ConvertRequest(Message):
    """Convert a file to the maximal skeleton and write it out."""

    def __init__(self, source: str, target: str) -> None:
        super().__init__()
        self.source = source
        self.target = target


class FrameShown(Message):
    """A player view moved to a new frame (the screen shows clip and transition)."""

    def __init__(self, frame: int) -> None:
        super().__init__()
        self.frame = frame


@dataclass(frozen=True)
class Segment:
    """A run of output frames copied from one clip: the unit a transition starts."""

    start: int  # first output frame
    stop: int  # one past the last
    clip: str  # its name (data: shown escaped, never as markup)
    source_frame: int  # frame of the clip at `start`


@dataclass(frozen=True)
class PlayItem:
    """What a player view plays: a motion, a title and, for synthesis, its segments and
    provenance (engine.synthesis.provenance's rows, one per frame: computed once per item)."""

    motion: Any  # engine.Motion
    title: str
    segments: tuple[Segment, ...] = ()
    frames: Any = None  # synthesis: (F,) the database frame shown at each output frame
    provenance: tuple[tuple[int, str, int, str, int], ...] = ()
    spans: tuple[tuple[int, int, str], ...] = ()  # a script's segments: (start, stop, label)

    def segment_at(self, frame: int) -> Segment | None:
        for s in self.segments:
            if s.start <= frame < s.stop:
                return s
        return None


class ClipAction(Message):
    """The archive screen asks the app to do something with a clip:
    preview / convert / base (new database from it) / add (to the current database) /
    hierarchy (its skeleton on the Skeleton screen)."""

    def __init__(self, row: Any, action: str, target: str | None = None) -> None:
        super().__init__()
        self.row = row
        self.action = action
        self.target = target
