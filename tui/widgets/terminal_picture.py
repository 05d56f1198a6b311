"""A picture drawn with the terminal's graphics (sixel or the kitty protocol), frame after
frame, without blanking in between.

textual-image's widgets rebuild themselves for each new image: Textual paints the area
blank, then the picture arrives, and a real terminal shows the blank in between (xterm:
every few screenshots had no picture). Its kitty widget also needs kitty's Unicode
placeholders (kitty 0.28+; Debian 12 has 0.26). Here the widget stays; for a new frame
its lines claim their cells without writing them (the old picture stays until the new
one covers it) and the last line carries the picture: a cursor move to the top-left
corner, the sixel (our encoder, one palette for the session) or the kitty frame (two
image ids in turn, the old one deleted once the new one shows), a cursor move back.
"""

from __future__ import annotations

import threading

import numpy as np
from rich.control import Control
from rich.segment import ControlType, Segment
from rich.style import Style
from textual.strip import Strip
from textual.widget import Widget

from engine.render.sixel import DEFAULT_COLORS, SixelPalette, scene_palette, sixel_encode
from engine.render.terminal import KITTY_IDS, kitty_delete, kitty_frame

_NULL = Style()
_lock = threading.Lock()
_palette: SixelPalette | None = None
_colors = DEFAULT_COLORS


def use_registers(colors: int) -> None:
    """Before the first picture: the terminal's colour registers (from detection) cap the palette."""
    global _colors
    _colors = max(2, min(DEFAULT_COLORS, int(colors)))


def session_palette(first: np.ndarray) -> SixelPalette:
    """The session's sixel palette, made from `first` when there is none yet: the
    registers keep their colours for the whole session."""
    global _palette
    with _lock:
        if _palette is None:
            _palette = scene_palette([first], colors=_colors)
        return _palette


def cell_pixels() -> tuple[int, int]:
    try:
        from textual_image._terminal import get_cell_size

        cell = get_cell_size()
        return max(1, cell.width), max(1, cell.height)
    except Exception:
        return 8, 16


class PictureEncoder:
    """A picture's escape codes for `columns` x `rows` cells: the sixel (resized to fill the
    cells, the session's palette) or the kitty frame (two image ids in turn). The render
    thread calls it for each new frame, so encoding never runs on the event loop; the widget
    calls it only for a frame it has no codes for (after a resize). Thread-safe."""

    def __init__(self, graphics: str) -> None:
        self.graphics = graphics
        self._serial = 0
        self._lock = threading.Lock()

    def encode(self, image: np.ndarray, columns: int, rows: int) -> str:
        img = np.asarray(image)[..., :3]
        with self._lock:
            if self.graphics == "kitty":
                text = kitty_frame(img, self._serial, columns=columns, rows=rows)
                self._serial += 1
                return text
        cw, ch = cell_pixels()
        pw, ph = columns * cw, rows * ch
        if img.shape[1] != pw or img.shape[0] != ph:  # fill the cells, as the other modes do
            from PIL import Image

            scale = min(pw / img.shape[1], ph / img.shape[0])
            size = (max(1, int(img.shape[1] * scale)), max(1, int(img.shape[0] * scale)))
            img = np.asarray(Image.fromarray(np.ascontiguousarray(img)).resize(size, Image.Resampling.BILINEAR))
        return sixel_encode(img, session_palette(img)).decode("ascii")


class TerminalPicture(Widget, can_focus=False):
    """`show(image, codes)` draws it in sixel or kitty graphics over the widget's cells."""

    DEFAULT_CSS = """
    TerminalPicture { width: 1fr; height: 1fr; }
    """

    def __init__(self, graphics: str, **kwargs) -> None:
        super().__init__(**kwargs)
        if graphics not in ("sixel", "kitty"):
            raise ValueError(f"TerminalPicture draws sixel or kitty graphics, not {graphics!r}")
        self.graphics = graphics
        self.encoder = PictureEncoder(graphics)
        self.image: np.ndarray | None = None
        self._payload: tuple | None = None  # (key, text) of the frame to draw
        self.encoded_here = 0  # frames this widget encoded itself, on the event loop (after a resize)

    def show(self, image: np.ndarray, codes: tuple[tuple[int, int], str] | None = None) -> None:
        """A new frame; `codes`: ((columns, rows), its escape codes) made off the event loop."""
        self.image = image
        self._payload = None if codes is None else ((id(image), *codes[0]), codes[1])
        self.refresh()

    def _encode(self, width: int, height: int) -> str:
        key = (id(self.image), width, height)
        if self._payload is not None and self._payload[0] == key:
            return self._payload[1]
        assert self.image is not None  # render_lines draws only with an image
        self.encoded_here += 1
        text = self.encoder.encode(self.image, width, height)
        self._payload = (key, text)
        return text

    def render_lines(self, crop) -> list[Strip]:
        width, height = self.size.width, self.size.height
        try:
            active = self.screen.is_active
            region = self.screen.find_widget(self).visible_region
        except Exception:
            active, region = False, None
        whole = region is not None and region.width == width and region.height == height
        if region is None or self.image is None or not active or not whole or crop.height < 1:
            return [Strip.blank(crop.width, self.rich_style) for _ in range(crop.height)]
        payload = self._encode(width, height)
        # a line that keeps its cells moves the cursor over them: a whole-screen update (another
        # screen switched in) writes a line's widgets one after the other from one cursor move, so
        # a line that wrote nothing put what follows it (the side panel) over the picture instead
        keep = Strip(
            [Segment(f"\x1b[{crop.width}C", _NULL, control=((ControlType.CURSOR_FORWARD, crop.width),))],
            cell_length=crop.width,
        )
        picture = [
            Segment(Control.move_to(region.x, region.y).segment.text, _NULL),
            Segment(payload, _NULL, control=((ControlType.CURSOR_FORWARD, 0),)),
            Segment(Control.move_to(region.right, region.bottom - 1).segment.text, _NULL),
        ]
        return [keep] * (crop.height - 1) + [Strip(picture, cell_length=crop.width)]

    def clear_kitty(self) -> None:
        """Take our kitty pictures off the screen (they float above the text)."""
        if self.graphics != "kitty":
            return
        driver = getattr(self.app, "_driver", None)
        if driver is not None:
            driver.write("".join(kitty_delete(i) for i in KITTY_IDS))

    def on_mount(self) -> None:
        signal = getattr(self.app, "screen_change_signal", None)
        if signal is not None:
            signal.subscribe(self, self._screen_changed)

    def _screen_changed(self, screen) -> None:
        """Another screen in front: take the kitty picture away; ours again: draw it anew."""
        if screen is not self.screen:
            self.clear_kitty()
        else:
            self._payload = None
            self.refresh()

    def on_hide(self) -> None:
        self.clear_kitty()

    def on_unmount(self) -> None:
        self.clear_kitty()
