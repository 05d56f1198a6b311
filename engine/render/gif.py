"""Animated GIFs of a motion, at the motion's frame rate or a stride of it.

Fast and in bounded memory: one palette for the whole GIF (median cut over a few frames
spread through it), each frame mapped to it without dithering, and frames written to the
file as they are made (only the rectangle that changed since the frame before). Rendering
runs on the render thread while this thread encodes, so the two overlap; for a long GIF
the process's render helper (engine.render.helper) also renders and encodes runs of
frames from the end of the clip, while this process works from the start. Pillow does
the quantizing and the LZW coding.
"""

from __future__ import annotations

import collections
import io
from concurrent.futures import Future
from pathlib import Path
from typing import Any

import numpy as np

from engine import limits

from .camera import Camera, camera_fit
from .frames import avatar_frames
from .spec import Style

# Browsers show GIF delays under 20 ms as 100 ms; 30-ish fps is plenty for a preview.
DEFAULT_GIF_FPS = 30.0
#: Frames rendered first to choose the shared palette from.
PALETTE_SAMPLES = 8
#: Frames asked of the render thread ahead of the one being encoded.
FRAMES_IN_FLIGHT = 4
#: GIF stores a frame's delay in centiseconds, in 16 bits.
MAX_DELAY_MS = 655_350
#: Frames the render helper is given at a time: a run of the file, its first frame whole.
#: Runs get shorter (down to MIN_PART_FRAMES) where the helper's frames near this process's,
#: so that neither waits long for the other at the end.
PART_FRAMES = 32
MIN_PART_FRAMES = 8
#: Runs given to the helper and not yet back: one it works on, one waiting.
PARTS_IN_FLIGHT = 2
#: A GIF of fewer frames is made in this process alone: the helper's start (about a second
#: of the other core) would not pay.
HELPER_MIN_FRAMES = 240


def default_stride(frame_time: float, fps: float = DEFAULT_GIF_FPS) -> int:
    """The stride that brings the motion's rate nearest `fps` without going above it much."""
    return max(1, round(1.0 / (fps * frame_time)))


def gif_durations_ms(count: int, seconds_per_frame: float) -> list[int]:
    """Per-frame delays in whole centiseconds (GIF's unit), in ms, that add up to the
    true running time: frame i lasts round(100 (i+1) dt) - round(100 i dt) cs."""
    edges = np.round(np.arange(count + 1) * seconds_per_frame * 100.0).astype(np.int64)
    return [int(10 * max(d, 1)) for d in np.diff(edges)]


def frame_indices(num_frames: int, frames: slice | None = None, stride: int = 1) -> list[int]:
    s = frames or slice(None)
    start, stop, step = s.indices(num_frames)
    return list(range(start, stop, (step if s.step else 1) * max(1, int(stride))))


def check_gif_budget(size, count: int) -> None:
    """LimitError before rendering a GIF over limits.MAX_GIF_PIXELS (width x height x frames:
    memory for the frames, and minutes of rendering and encoding) or with a side too large."""
    from .renderer import check_image_size

    check_image_size(size)
    w, h = int(size[0]), int(size[1])
    limits.check(w * h * count, limits.MAX_GIF_PIXELS, "MAX_GIF_PIXELS", f"a GIF of {count} frames at {w}x{h}")


def frame_jobs(
    motion,
    indices,
    size=(320, 240),
    camera: Camera | None = None,
    style: Style = Style(),
    metres_per_unit: float | None = None,
    antialias: bool = True,
):
    """job(i): the RenderJob of frame i, for frames among `indices`; camera None: a camera
    fitted to all of their poses."""
    from .renderer import RenderJob

    fr = avatar_frames(motion, metres_per_unit)
    w, h = int(size[0]), int(size[1])
    cam = camera if camera is not None else camera_fit(fr.points[list(indices)], Camera(), w, h)

    def job(i: int) -> RenderJob:
        return RenderJob(fr.skeleton, fr.points[i], cam, (w, h), style, fr.floor, antialias=antialias, tag=i)

    return job


def render_images(
    motion,
    indices,
    size=(320, 240),
    camera: Camera | None = None,
    style: Style = Style(),
    metres_per_unit: float | None = None,
    antialias: bool = True,
):
    """Yield (index, image) for the given frame indices, through the process's render service."""
    from .renderer import render_service

    job = frame_jobs(motion, indices, size, camera, style, metres_per_unit, antialias)
    service = render_service()
    for i in indices:
        yield i, service.render(job(i))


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


def helper_run(jobs, delays: list[int], palette) -> tuple[bytes, int]:
    """encode_run in the render helper's process, with its renderer."""
    from .helper import worker_renderer

    return encode_run(worker_renderer().render, jobs, delays, palette)


def render_gif(
    motion,
    out_path,
    size=(320, 240),
    frames: slice | None = None,
    stride: int | None = None,
    camera: Camera | None = None,
    style: Style = Style(),
    metres_per_unit: float | None = None,
    loop: bool = True,
    progress=None,
    helper: bool = True,
) -> int:
    """Write an animated GIF of `motion` (frames[A:B] every `stride`-th); returns the number
    of frames in the file.

    camera None: a tracking camera fitted to the largest pose. A frame identical to the one
    before it is merged into that one (adding its delay): then the file has fewer frames but
    the same running time. progress(fraction, text), if given, is called after each frame.
    helper: for a GIF of HELPER_MIN_FRAMES or more, the render helper also makes runs of
    PART_FRAMES frames from the end (each run's first frame is stored whole); the frames
    are the same pictures either way.
    """
    from .helper import render_helper
    from .renderer import render_service

    stride = default_stride(motion.frame_time) if stride is None else int(stride)
    idx = frame_indices(motion.num_frames, frames, stride)
    check_gif_budget(size, len(idx))
    if not idx:
        raise ValueError(f"no frames selected (clip has {motion.num_frames})")
    job = frame_jobs(motion, idx, size, camera, style, metres_per_unit)
    aide = render_helper() if helper and len(idx) >= HELPER_MIN_FRAMES else None  # warms up meanwhile
    service = render_service()

    picks = sorted(set(idx[:: max(1, len(idx) // PALETTE_SAMPLES)][:PALETTE_SAMPLES]))
    first = {i: service.render(job(i)) for i in picks}  # rendered once: kept for their turn
    palette = shared_palette(list(first.values()), style)
    delays = gif_durations_ms(len(idx), motion.frame_time * stride)

    # this process makes frames [0, end) of idx; the helper the runs [start, stop) it is given
    # from the end, each once it is warm and the run is beyond what is asked here
    runs: dict[int, tuple[int, Future]] = {}  # start -> (stop, the run's bytes and frame count)
    end = len(idx)
    asked = 0  # frames of idx asked of the render thread so far

    def give() -> None:
        nonlocal end
        while aide is not None and aide.usable and sum(not f.done() for _, f in runs.values()) < PARTS_IN_FLIGHT:
            length = max(MIN_PART_FRAMES, min(PART_FRAMES, (end - asked) // 4))
            if end - length <= asked:
                return
            stop, end = end, end - length
            jobs = [job(i) for i in idx[end:stop]]
            runs[end] = (stop, aide.submit(helper_run, jobs, delays[end:stop], palette))

    # a few frames in flight: the render thread draws the next ones back to back while this
    # thread encodes (no hand-off between the two per frame, which under the GIL left the
    # render thread idle)
    futures: collections.deque[Future] = collections.deque()

    def ahead() -> None:
        nonlocal asked
        while len(futures) < FRAMES_IN_FLIGHT and asked < end:
            i = idx[asked]
            asked += 1
            if i in first:
                done: Future = Future()
                done.set_result(first.pop(i))
                futures.append(done)
            else:
                futures.append(service.render_async(job(i)))

    remade = 0  # frames of failed runs made here instead

    def report(made: int) -> None:
        if progress is not None:
            made += remade + sum(
                stop - start
                for start, (stop, f) in runs.items()
                if f.done() and not f.cancelled() and f.exception() is None
            )
            progress(made / len(idx), f"frame {made} of {len(idx)}")

    try:
        with open(Path(out_path), "wb") as fp:
            writer = GifWriter(fp, palette, loop)
            ahead()
            k = 0
            while k < end:
                image = futures.popleft().result(timeout=60.0)
                give()
                ahead()
                writer.add(image, delays[k])
                k += 1
                report(k)
            writer.flush()
            count = writer.frames
            for start in sorted(runs):
                stop, fut = runs[start]
                data, n = _run_result(fut, aide, lambda: report(k))
                if data is None:  # the helper failed: made here instead
                    data, n = encode_run(service.render, [job(i) for i in idx[start:stop]], delays[start:stop], palette)
                    remade += stop - start
                fp.write(data)
                count += n
                report(k)
            writer.close()
    finally:
        for fut in [*futures, *(f for _, f in runs.values())]:  # an error or an interrupt: what is not
            fut.cancel()  # yet drawn is not drawn
    return count


def _run_result(fut: Future, aide, waiting, patience: float = 60.0) -> tuple[bytes | None, int]:
    """A run from the helper, calling waiting() while it comes; (None, 0) if the helper failed
    or took over `patience` seconds (it is then not used again)."""
    import time

    deadline = time.monotonic() + patience
    while True:
        try:
            return fut.result(timeout=0.1)
        except TimeoutError:
            if time.monotonic() < deadline:
                waiting()
                continue
        except Exception:  # its process died, or it could not draw
            pass
        aide.failed()  # this process makes the run
        return None, 0
