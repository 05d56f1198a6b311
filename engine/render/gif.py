"""Animated GIFs of a motion, at the motion's frame rate or a stride of it.

Fast and in bounded memory: one palette for the whole GIF (median cut over a few frames
spread through it), each frame mapped to it without dithering, and frames written to the
file as they are made (only the rectangle that changed since the frame before). Rendering
runs on the render thread while this thread encodes, so the two overlap; for a long GIF
the process's render helper (engine.render.helper) also renders and encodes runs of
frames from the end of the clip, while this process works from the start. The file
format's part (the palette, the writer) is engine.render.gif_writer.
"""

from __future__ import annotations

import collections
from concurrent.futures import Future
from pathlib import Path

import numpy as np

from engine import limits

from .camera import Camera, camera_fit
from .frames import avatar_frames
from .gif_writer import GifWriter, encode_run, shared_palette
from .spec import Style

# Browsers show GIF delays under 20 ms as 100 ms; 30-ish fps is plenty for a preview.
DEFAULT_GIF_FPS = 30.0
#: Frames rendered first to choose the shared palette from.
PALETTE_SAMPLES = 8
#: Frames asked of the render thread ahead of the one being encoded.
FRAMES_IN_FLIGHT = 4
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
            runs[end] = (stop, aide.submit_run(jobs, delays[end:stop], palette))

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
