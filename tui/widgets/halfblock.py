"""Half-block cells as Textual Strips: two pixel rows per terminal row, '▀' with the top
pixel as the foreground and the bottom one as the background. The encoding is the
renderer's (engine.render.terminal.halfblock_runs); here its runs become Segments with
cached Styles.

`HalfblockFrames` encodes a stream of frames for one viewport: only the cells that
changed since the previous frame are encoded again, and it says which rows changed, so
the viewport repaints (and the terminal receives) only those. A changed row is repainted
whole: Textual sends a partly changed row from the widget's left edge anyway, and a whole
row is the row's own Strip (no crop, no new Strips in the compositor), which is cheaper
than the bytes it saves to the right of the change."""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass

import numpy as np
from rich.color import Color
from rich.segment import Segment
from rich.style import Style
from textual.geometry import Region
from textual.strip import Strip

UPPER_HALF = "\u2580"
_STYLES: dict[int, Style] = {}  # (top << 24) | bottom, packed 0xRRGGBB -> Style
_COLORS: dict[int, Color] = {}  # 0xRRGGBB -> Color (a picture has far fewer colours than colour pairs)


def _color(p: int) -> Color:
    color = _COLORS.get(p)
    if color is None:
        if len(_COLORS) > 65536:
            _COLORS.clear()
        color = _COLORS[p] = Color.from_rgb(p >> 16, (p >> 8) & 255, p & 255)
    return color


def _style(key: int) -> Style:
    style = _STYLES.get(key)
    if style is None:
        if len(_STYLES) > 65536:
            _STYLES.clear()
        style = _STYLES[key] = Style(color=_color(key >> 24), bgcolor=_color(key & 0xFFFFFF))
    return style


class _Row:
    """One cell row: its Segments and the cell where each starts."""

    __slots__ = ("segments", "starts")

    def __init__(self, segments: list[Segment], starts: list[int]) -> None:
        self.segments, self.starts = segments, starts

    def left_of(self, x: int) -> _Row:
        """The cells left of cell x."""
        i = bisect_right(self.starts, x - 1) - 1  # the segment holding cell x - 1
        if i < 0:
            return _Row([], [])
        text, style, _ = self.segments[i]
        end = self.starts[i] + len(text)
        if end == x:
            return _Row(self.segments[: i + 1], self.starts[: i + 1])
        return _Row(self.segments[:i] + [Segment(text[: x - self.starts[i]], style)], self.starts[: i + 1])

    def from_(self, x: int) -> _Row:
        """The cells from cell x on."""
        i = bisect_right(self.starts, x) - 1  # the segment holding cell x
        if self.starts[i] == x:
            return _Row(self.segments[i:], self.starts[i:])
        text, style, _ = self.segments[i]
        return _Row([Segment(text[x - self.starts[i] :], style)] + self.segments[i + 1 :], [x] + self.starts[i + 1 :])


_SEGMENTS: dict[int, Segment] = {}  # (top << 40) | (bottom << 16) | cells -> its Segment


def _rows(image: np.ndarray, x0: int = 0) -> list[_Row]:
    """(2R, W, 3) uint8 -> R rows of Segments (text only '▀' and spaces, never markup),
    for cells that start at column x0. A run's Segment depends only on its colour pair and
    its length, so Segments are cached by those (a moving picture repeats most of its runs
    from frame to frame; only new ones are made)."""
    from engine.render.terminal import halfblock_runs

    rows, cols, lengths, top, bottom = halfblock_runs(image)
    assert image.shape[1] < 1 << 16  # a run's length fits in the key's low 16 bits
    keys = ((top.astype(np.uint64) << 40) | (bottom.astype(np.uint64) << 16) | lengths.astype(np.uint64)).tolist()
    out = [_Row([], []) for _ in range(image.shape[0] // 2)]
    cache = _SEGMENTS
    if len(cache) > 65536:
        cache.clear()
    for r, x, k in zip(rows.tolist(), (cols + x0).tolist(), keys, strict=True):
        row = out[r]
        seg = cache.get(k)
        if seg is None:
            n, pair = k & 0xFFFF, k >> 16
            blank = pair >> 24 == pair & 0xFFFFFF
            seg = cache[k] = Segment((" " if blank else UPPER_HALF) * n, _style(pair))
        row.segments.append(seg)
        row.starts.append(x)
    return out


def _even(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)[..., :3]
    if image.dtype != np.uint8:
        image = np.clip(image, 0, 255).astype(np.uint8)
    if image.shape[0] % 2:  # odd height: repeat the last row (as the encoder does)
        image = np.concatenate([image, image[-1:]], axis=0)
    return image


def strips_from_image(image: np.ndarray) -> list[Strip]:
    """(2R, W, 3) uint8 -> R Strips of width W."""
    image = _even(image)
    width = int(image.shape[1])
    return [Strip(row.segments, width) for row in _rows(image)]


@dataclass(frozen=True)
class Encoded:
    strips: list[Strip]
    regions: tuple[Region, ...] | None  # the rows that changed, each whole (0, row, width, 1); None: all
    base: list[Strip] | None = None  # the previous frame's strips the regions are relative to


class HalfblockFrames:
    """The half-block Strips of one viewport's frames, each encoded against the previous
    one: rows that did not change keep their Strips, changed rows are re-encoded only in
    the columns that changed (the box around all changes), and each changed row is
    returned as a region to repaint. Used from one thread (the render thread)."""

    def __init__(self) -> None:
        self._image: np.ndarray | None = None
        self._rows: list[_Row] = []
        self._strips: list[Strip] = []

    def encode(self, image: np.ndarray) -> Encoded:
        image = _even(image)
        previous, self._image = self._image, image
        width = int(image.shape[1])
        if previous is None or previous.shape != image.shape:
            self._rows = _rows(image)
            self._strips = [Strip(row.segments, width) for row in self._rows]
            return Encoded(self._strips, None)
        changed = (image != previous).any(axis=2)
        cells = changed[0::2] | changed[1::2]  # (R, W)
        rows = np.flatnonzero(cells.any(axis=1))
        base = self._strips
        if not len(rows):
            return Encoded(base, (), base)
        cols = np.flatnonzero(cells[rows].any(axis=0))
        x0, x1 = int(cols[0]), int(cols[-1]) + 1
        r0, r1 = int(rows[0]), int(rows[-1]) + 1
        box = _rows(image[2 * r0 : 2 * r1, x0:x1], x0)
        strips, regions = list(base), []
        for r in rows.tolist():
            old, new = self._rows[r], box[r - r0]
            if x0 > 0:
                left = old.left_of(x0)
                new = _Row(left.segments + new.segments, left.starts + new.starts)
            if x1 < width:
                right = old.from_(x1)
                new = _Row(new.segments + right.segments, new.starts + right.starts)
            self._rows[r] = new
            strips[r] = Strip(new.segments, width)
            regions.append(Region(0, r, width, 1))
        self._strips = strips
        return Encoded(strips, tuple(regions), base)
