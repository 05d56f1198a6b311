"""The viewport: shows the frames the render thread draws. Half-block cells by default
(our own encoder), or sixel / kitty graphics drawn over the cells without blanking in
between (tui/widgets/terminal_picture.py)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from textual.app import ComposeResult
from textual.filter import ANSIToTruecolor
from textual.geometry import Region, Size
from textual.strip import Strip
from textual.widget import Widget

if TYPE_CHECKING:
    from .terminal_picture import TerminalPicture

from ..messages import FrameReady
from .halfblock import strips_from_image

GRAPHICS = ("auto", "sixel", "kitty", "halfblock")


def resolve_graphics(choice: str) -> str:
    """'auto' asks textual-image what the terminal does (detected when it was imported)."""
    if choice != "auto":
        return choice
    try:
        from textual_image import renderable

        name = renderable.Image.__module__.rsplit(".", 1)[-1]
        return {"sixel": "sixel", "tgp": "kitty"}.get(name, "halfblock")
    except Exception:
        return "halfblock"


class Viewport(Widget):
    """Attributes down: `graphics`; the parent asks the render thread for frames and
    they arrive here as FrameReady messages."""

    DEFAULT_CSS = """
    Viewport { width: 1fr; height: 1fr; min-height: 6; }
    """
    MAX_PIXELS = (480, 360)  # graphics modes: cap the pixel size so encoding stays cheap

    def __init__(self, graphics: str = "halfblock", **kwargs) -> None:
        super().__init__(**kwargs)
        self.graphics = graphics if graphics in ("sixel", "kitty") else "halfblock"
        self.image: np.ndarray | None = None
        self.serial = 0
        self.frames_shown = 0
        self._strips: list[Strip] | None = None
        self._picture: TerminalPicture | None = None  # the sixel or kitty picture widget
        self.cells = (0, 0)  # the picture's size in cells when last asked (what the render thread encodes for)

    def compose(self) -> ComposeResult:
        if self.graphics in ("sixel", "kitty"):
            from .terminal_picture import TerminalPicture

            self._picture = TerminalPicture(self.graphics)
            yield self._picture

    def pixel_size(self) -> tuple[int, int]:
        """The image size to ask the renderer for."""
        w, h = max(2, self.size.width), max(1, self.size.height)
        self.cells = (self.size.width, self.size.height)
        if self.graphics == "halfblock":
            return w, 2 * h
        try:
            from textual_image._terminal import get_cell_size

            cell = get_cell_size()
            pw, ph = w * cell.width, h * cell.height
        except Exception:
            pw, ph = w * 8, h * 16
        scale = min(1.0, self.MAX_PIXELS[0] / pw, self.MAX_PIXELS[1] / ph)
        return max(2, int(pw * scale)), max(2, int(ph * scale))

    def on_frame_ready(self, message: FrameReady) -> None:
        message.stop()
        self.show(message.image, message.encoded)

    def picture_codes(self, image: np.ndarray) -> tuple[tuple[int, int], str] | None:
        """On the render thread: a sixel or kitty picture's escape codes for the cells asked for."""
        if self._picture is None or min(self.cells) < 1:
            return None
        return self.cells, self._picture.encoder.encode(image, *self.cells)

    def show(self, image: np.ndarray, encoded=None) -> None:
        """A new picture. Half-block: `encoded` (tui.widgets.halfblock.Encoded) holds its Strips
        and the cells that changed since the previous picture; only those are repainted. Sixel
        and kitty: ((columns, rows), escape codes), made on the render thread."""
        self.image = image
        self.frames_shown += 1
        if self._picture is not None:
            self._picture.show(image, encoded)
            return
        if encoded is None:
            self._strips = None
            self.refresh()
            return
        partial = encoded.regions is not None and encoded.base is self._strips and self._strips is not None
        self._strips = encoded.strips
        if not partial:
            self.refresh()
        elif encoded.regions:
            self.refresh(*encoded.regions)

    def get_content_height(self, container: Size, viewport: Size, width: int) -> int:
        return container.height

    def render_lines(self, crop: Region) -> list[Strip]:
        """The picture's rows, cropped, straight from the half-block Strips. They are in true
        colour already, so Textual's per-segment ANSI-to-truecolour filter (the costliest
        step of a frame) is skipped; with any other filter active (NO_COLOR...) it is not."""
        if self._picture is not None or any(
            f.enabled and not isinstance(f, ANSIToTruecolor) for f in self.app._filters
        ):
            return super().render_lines(crop)
        return [self.render_line(y).crop(crop.x, crop.right) for y in crop.line_range]

    def render_line(self, y: int) -> Strip:
        if self.image is None:  # blank cells in the panel's colour, not the terminal's own (white in xterm)
            return Strip.blank(self.size.width, self.rich_style)
        if self._strips is None:
            self._strips = strips_from_image(self.image)
        if y < len(self._strips):
            return self._strips[y].crop_extend(0, self.size.width, None)
        return Strip.blank(self.size.width, self.rich_style)
