"""The GIF file: one palette for all of a GIF's frames, frames streamed to the file.

`shared_palette` makes the palette (median cut over a few frames, with the style's
colours always in); `GifWriter` maps each frame to it without dithering and writes only
the rectangle that changed since the frame before; `encode_run` draws and encodes a run
of frames for another writer's file (the render helper's part of a long GIF). Pillow
does the quantizing and the LZW coding.
"""

from __future__ import annotations

import io
from typing import Any

import numpy as np

from .spec import Style

#: GIF stores a frame's delay in centiseconds, in 16 bits.
MAX_DELAY_MS = 655_350


def shared_palette(images, style: Style | None = None):
    """A 256-colour palette image (mode P) for all of a GIF's frames: median cut over
    `images` (a few RGB frames), with the style's colours always in."""
    from PIL import Image

    style = style or Style()
    rows = [np.asarray(im, np.uint8) for im in images]
    width = rows[0].shape[1]
    pure = [style.background, style.bone, style.joint, style.grid, style.shadow, style.contact]
    strip = np.zeros((8, width, 3), np.uint8)
    for k, c in enumerate(pure):
        strip[:, k * width // len(pure) : (k + 1) * width // len(pure)] = c
    mosaic = np.concatenate([*rows, strip], axis=0)
    return Image.fromarray(mosaic).quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)


class GifWriter:
    """Writes an animated GIF frame by frame with one global palette.

    add(rgb, delay_ms) maps a frame to the palette; only the rectangle that differs from
    the frame before is stored (disposal 1: leave it in place), and a frame identical to
    the one before adds its delay to it. flush() writes the frame held back for that;
    close() ends the file. `frames` counts frames written. header=False writes a run of
    frames to go on another writer's file (no header, the first frame whole, no end)."""

    def __init__(self, fp, palette, loop: bool = True, header: bool = True):
        self.fp = fp
        self.palette = palette
        self.loop = loop
        self.header = header
        self.frames = 0
        self._previous: np.ndarray | None = None
        self._pending: tuple[Any, tuple[int, int], int] | None = (
            None  # (image, offset, delay_ms): held back in case the next repeats it
        )

    def add(self, rgb: np.ndarray, delay_ms: int) -> None:
        from PIL import GifImagePlugin, Image

        im = Image.fromarray(np.ascontiguousarray(rgb, dtype=np.uint8)).quantize(
            palette=self.palette, dither=Image.Dither.NONE
        )
        index = np.asarray(im)
        if self._previous is None:
            if self.header:
                info = {"duration": int(delay_ms)}
                if self.loop:
                    info["loop"] = 0
                header, _ = GifImagePlugin.getheader(im, None, info)
                self.fp.write(b"".join(header))
            part, offset = im, (0, 0)
        else:
            changed = index != self._previous
            rows = np.flatnonzero(changed.any(axis=1))
            if not len(rows):  # the same picture: the one before lasts longer
                assert self._pending is not None  # a frame before this one
                im0, off0, d0 = self._pending
                self._pending = (im0, off0, min(d0 + int(delay_ms), MAX_DELAY_MS))
                return
            cols = np.flatnonzero(changed.any(axis=0))
            x0, y0, x1, y1 = int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1
            part, offset = im.crop((x0, y0, x1, y1)), (x0, y0)
        self._previous = index
        self.flush()
        self._pending = (part, offset, int(delay_ms))

    def flush(self) -> None:
        from PIL import GifImagePlugin

        if self._pending is None:
            return
        im, offset, delay = self._pending
        for chunk in GifImagePlugin.getdata(im, offset, duration=delay, disposal=1):
            self.fp.write(chunk)
        self.frames += 1
        self._pending = None

    def close(self) -> None:
        self.flush()
        if self.header:
            self.fp.write(b";")


def encode_run(render, jobs, delays: list[int], palette) -> tuple[bytes, int]:
    """Frames `jobs` drawn by `render(job)` and encoded as a run of GIF frames (the first
    one whole; no header, no end): (the bytes, how many frames they hold)."""
    buf = io.BytesIO()
    writer = GifWriter(buf, palette, header=False)
    for job, delay in zip(jobs, delays, strict=True):
        writer.add(render(job), delay)
    writer.close()
    return buf.getvalue(), writer.frames
