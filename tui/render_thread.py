"""The one render thread. It owns the renderer (EGL allows one per process, used from
one thread), keeps only the newest request per viewport and posts FrameReady back."""

from __future__ import annotations

import threading
import time
import weakref
from dataclasses import dataclass
from typing import Any

import numpy as np

from .camera import Camera
from .messages import FrameReady
from .widgets.halfblock import HalfblockFrames


@dataclass(frozen=True)
class RenderRequest:
    positions: np.ndarray  # (J, 3) world, file units
    parents: np.ndarray
    centre: np.ndarray  # (3,) point the camera looks at
    height: float  # a length scale (character height), file units
    camera: Camera
    width: int  # pixels
    pixel_height: int
    serial: int
    floor: float | None = None  # ground height, file units (None: the lowest point now)
    metres_per_unit: float | None = None  # None: guessed from `height`
    highlight: int | None = None  # a joint to pick out (the Skeleton screen's selection)


def make_renderer(width: int, height: int, prefer: str = "auto", notes: list | None = None):
    """The real offscreen renderer if engine.render is there and works, else the sketch.
    Why the real one is not used goes into `notes` (nothing is printed: the terminal is
    Textual's)."""
    if prefer != "sketch":
        try:
            from . import engine_render

            return engine_render.make(width, height)
        except Exception as exc:  # no EGL / no engine.render: draw the stick figure
            if notes is not None:
                notes.append(f"OpenGL unavailable ({type(exc).__name__}: {exc}); drawing a stick figure")
    from .sketch import SketchRenderer

    return SketchRenderer(width, height)


class RenderThread:
    """Start once per app; `submit(target, request)` from the event loop, any number of times."""

    def __init__(self, prefer: str = "auto") -> None:
        self.prefer = prefer
        self._pending: dict[int, tuple[Any, RenderRequest]] = {}
        self._cond = threading.Condition()
        self._stop = False
        # per half-block viewport, its encoder (the previous frame's cells): only what changed is encoded
        self._encoders: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
        self._thread = threading.Thread(target=self._run, name="avatar-render", daemon=True)
        self.renderer_name = "(starting)"
        self.frames_drawn = 0
        # per viewport, the CPU seconds its last pictures took here (render + encode; smoothed)
        self._cost: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
        self.error: str | None = None

    def start(self) -> None:
        self._thread.start()

    def submit(self, target, request: RenderRequest) -> None:
        with self._cond:
            self._pending[id(target)] = (target, request)
            self._cond.notify()

    def cost(self, target) -> float:
        """CPU seconds a picture for `target` takes on this thread (0 until one is drawn)."""
        return float(self._cost.get(target, 0.0))

    def stop(self) -> None:
        with self._cond:
            self._stop = True
            self._cond.notify()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def _run(self) -> None:
        # make the renderer at once (OpenGL start-up takes seconds), not on the first frame
        size = (160, 90)
        notes: list[str] = []
        renderer = make_renderer(*size, self.prefer, notes)
        self.renderer_name = getattr(renderer, "name", type(renderer).__name__)
        self.error = notes[0] if notes else None
        failures = 0
        while True:
            with self._cond:
                while not self._pending and not self._stop:
                    self._cond.wait()
                if self._stop:
                    break
                _, (target, req) = self._pending.popitem()
            started = time.thread_time()
            try:
                if size != (req.width, req.pixel_height):
                    renderer.resize(req.width, req.pixel_height)
                    size = (req.width, req.pixel_height)
                image = renderer.render(
                    req.positions,
                    req.parents,
                    req.centre,
                    req.height,
                    req.camera,
                    floor=req.floor,
                    metres_per_unit=req.metres_per_unit,
                    highlight=req.highlight,
                )
                # half-block viewports get their Strips made here too, off the event loop: only
                # the cells that changed since that viewport's previous frame (sixel and kitty: their codes)
                encoded = None
                if getattr(target, "graphics", None) == "halfblock":
                    encoder = self._encoders.get(target)
                    if encoder is None:
                        encoder = self._encoders[target] = HalfblockFrames()
                    encoded = encoder.encode(image)
                elif getattr(target, "graphics", None) in ("sixel", "kitty"):
                    encoded = target.picture_codes(image)  # sixel / kitty codes, here too: off the event loop
                self.frames_drawn += 1
                spent = time.thread_time() - started
                before = self._cost.get(target)
                self._cost[target] = spent if before is None else 0.8 * before + 0.2 * spent
            except Exception as exc:  # keep the thread alive; after repeated failures, the sketch
                self.error = f"{type(exc).__name__}: {exc}"
                failures += 1
                if failures >= 3 and self.renderer_name != "sketch":
                    from .sketch import SketchRenderer

                    renderer, size = SketchRenderer(req.width, req.pixel_height), (req.width, req.pixel_height)
                    self.renderer_name = "sketch"
                continue
            if encoded is None:
                target.post_message(FrameReady(image, req.serial))
            else:
                target.post_message(FrameReady(image, req.serial, encoded))
        close = getattr(renderer, "close", None)
        if close:
            close()
