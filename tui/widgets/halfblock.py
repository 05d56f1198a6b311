"""Half-block cells as Textual Strips: two pixel rows per terminal row, '▀' with the top
pixel as the foreground and the bottom one as the background. The encoding is the
renderer's (engine.render.terminal); here its runs become Segments with cached Styles."""

from __future__ import annotations

import numpy as np
from rich.color import Color
from rich.segment import Segment
from rich.style import Style
from textual.strip import Strip

_STYLES: dict[tuple, Style] = {}


def _style_for(fg, bg) -> Style:
    key = (tuple(fg), tuple(bg))
    style = _STYLES.get(key)
    if style is None:
        if len(_STYLES) > 65536:
            _STYLES.clear()
        style = Style(color=Color.from_rgb(*key[0]), bgcolor=Color.from_rgb(*key[1]))
        _STYLES[key] = style
    return style


def strips_from_image(image: np.ndarray) -> list[Strip]:
    """(2R, W, 3) uint8 -> R Strips of width W: the renderer's half-block runs
    (engine.render.terminal.halfblock_rows) as Segments. Text is only '▀' and spaces,
    never markup."""
    from engine.render.terminal import halfblock_rows

    width = int(image.shape[1])
    return [Strip([Segment(text, _style_for(fg, bg)) for text, fg, bg in row], width) for row in halfblock_rows(image)]
