"""Half-block encoding: two pixel rows per terminal row, '▀' with the top pixel as the
foreground and the bottom one as the background. Runs of equal cells become one Segment,
styles are cached, so a 120x40 frame costs about a millisecond."""

from __future__ import annotations

import numpy as np
from rich.color import Color
from rich.segment import Segment
from rich.style import Style
from textual.strip import Strip

_STYLES: dict[bytes, Style] = {}


def _style(key: bytes) -> Style:
    style = _STYLES.get(key)
    if style is None:
        if len(_STYLES) > 65536:
            _STYLES.clear()
        t, b = key[:3], key[3:]
        style = Style(color=Color.from_rgb(t[0], t[1], t[2]), bgcolor=Color.from_rgb(b[0], b[1], b[2]))
        _STYLES[key] = style
    return style


def row_runs(top: np.ndarray, bottom: np.ndarray) -> list[tuple[int, int, bytes]]:
    """(start, length, 6-byte colour key) for each run of equal (top, bottom) cells."""
    cells = np.ascontiguousarray(np.concatenate([top, bottom], axis=1), dtype=np.uint8)  # (W, 6)
    width = len(cells)
    if width == 0:
        return []
    change = np.flatnonzero(np.any(cells[1:] != cells[:-1], axis=1)) + 1
    starts = np.concatenate([[0], change])
    stops = np.concatenate([change, [width]])
    return [(int(a), int(b - a), cells[a].tobytes()) for a, b in zip(starts, stops)]


def strips_from_image(image: np.ndarray) -> list[Strip]:
    """(2R, W, 3) uint8 -> R Strips of width W."""
    if image.shape[0] % 2:
        image = np.concatenate([image, image[-1:]], axis=0)
    strips = []
    for y in range(0, image.shape[0], 2):
        runs = row_runs(image[y], image[y + 1])
        strips.append(Strip([Segment("▀" * n, _style(key)) for _, n, key in runs], image.shape[1]))
    return strips
