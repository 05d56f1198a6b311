"""One long-lived offscreen renderer, and a thread that owns it.

EGL allows one renderer per process, used from one thread. So:

* `Renderer` is that renderer. It checks it is used from the thread that made it.
  Use it directly in single-threaded programs (benchmarks).
* `RenderThread` owns a Renderer on its own thread. `submit(job)` never blocks and
  keeps a queue of ONE pending job: a newer job replaces a stale one (counted as
  dropped). `render(job)` waits for a picture (thumbnails, tests); `render_async(job)`
  returns its Future, so a GIF keeps a few frames in flight.
* `render_service()` is the process's one RenderThread, made on first use. Every
  part of avatar that draws goes through it, so no process ever makes two.

Per frame only instance matrices change: they are written into the existing GL
buffers with glBufferSubData (no mesh re-upload).
"""

from __future__ import annotations

import collections
import ctypes
import threading
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from engine import limits
from engine.errors import AvatarError

from . import configure_opengl, ensure_platform
from .camera import Camera, camera_centre, camera_for_frame, camera_pose
from .spec import Skeleton, Style


class RenderError(AvatarError, RuntimeError):
    """OpenGL could not start, or the renderer was used wrongly (e.g. from another thread)."""


@dataclass(frozen=True, eq=False)
class RenderJob:
    """One picture to make. points (N, 3) metres in the skeleton's point order.

    `camera` is used as given for a fixed camera; a tracking camera is re-centred on
    `points` (the first skeleton.num_joints of them). `floor` is the ground height in
    metres. `antialias` uses 4x MSAA (about +2 ms at 160x120, +4 ms at 320x240 here):
    on for files (PNG, GIF, thumbnails), off for live terminal frames.
    `tag` comes back with the image (e.g. the frame index).
    """

    skeleton: Skeleton
    points: np.ndarray
    camera: Camera = field(default_factory=Camera)
    size: tuple[int, int] = (320, 240)
    style: Style = field(default_factory=Style)
    floor: float = 0.0
    antialias: bool = False
    tag: Any = None
    highlight: int | None = None  # a point drawn larger, in the style's highlight colour

    def __post_init__(self):
        check_image_size(self.size)


def check_image_size(size) -> None:
    """LimitError for a picture with a side over limits.MAX_IMAGE_SIDE pixels (or under 1)."""
    w, h = (int(v) for v in size)
    if not (1 <= w <= limits.MAX_IMAGE_SIDE and 1 <= h <= limits.MAX_IMAGE_SIDE):
        raise limits.LimitError(
            f"a picture of {w}x{h} pixels: each side must be 1 to {limits.MAX_IMAGE_SIDE} "
            "(raise it with AVATAR_MAX_IMAGE_SIDE=N)"
        )


_MSAA_SAMPLES = [0]
_MSAA_LOCK = threading.Lock()


def _install_msaa_switch(pyrender_renderer_module) -> None:
    """pyrender always makes a 4x multisample framebuffer; on llvmpipe that costs ~2-4 ms
    a frame. Route its one call through a switch so each job chooses (0 or 4 samples)."""
    mod = pyrender_renderer_module
    if getattr(mod, "_avatar_msaa_switch", False):
        return
    original = mod.glRenderbufferStorageMultisample
    mod.glRenderbufferStorageMultisample = lambda target, samples, fmt, w, h: original(
        target, _MSAA_SAMPLES[0], fmt, w, h
    )
    mod._avatar_msaa_switch = True


def _read_colour(framebuffer: int, width: int, height: int) -> np.ndarray:
    """The colour of `framebuffer` (single-sample), (height, width, 3) uint8, row 0 at the top."""
    from OpenGL import GL

    GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, framebuffer)
    buf = GL.glReadPixels(0, 0, width, height, GL.GL_RGB, GL.GL_UNSIGNED_BYTE)
    return np.frombuffer(buf, dtype=np.uint8).reshape(height, width, 3)[::-1].copy()


def _install_colour_only_readback(pyrender_renderer_module) -> None:
    """pyrender reads back the depth buffer after every frame and linearizes it in numpy
    (about 1.5 ms a frame at 320x240 on llvmpipe); avatar only uses the colour. Read the
    colour alone (after the multisample resolve), and give None for the depth."""
    mod = pyrender_renderer_module
    if getattr(mod, "_avatar_colour_only", False):
        return
    from OpenGL import GL

    def read(self, scene, flags):
        if flags & (mod.RenderFlags.DEPTH_ONLY | mod.RenderFlags.RGBA | mod.RenderFlags.SEG):
            return original(self, scene, flags)
        width, height = self._main_fb_dims[0], self._main_fb_dims[1]
        GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self._main_fb_ms)
        GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, self._main_fb)
        GL.glBlitFramebuffer(0, 0, width, height, 0, 0, width, height, GL.GL_COLOR_BUFFER_BIT, GL.GL_LINEAR)
        return _read_colour(self._main_fb, width, height), None

    original = mod.Renderer._read_main_framebuffer
    mod.Renderer._read_main_framebuffer = read
    mod._avatar_colour_only = True


_FLOAT_P = ctypes.POINTER(ctypes.c_float)


def _f32(a) -> Any:
    """A contiguous float32 array, as PyOpenGL takes it (its stubs know no ndarray)."""
    return np.ascontiguousarray(a, np.float32)


@dataclass(frozen=True)
class _Draw:
    """One mesh node's draw call, with everything pyrender looks up per frame resolved once."""

    node: Any
    primitive: Any
    program: int  # GL program id
    loc_m: int
    loc_v: int
    loc_p: int
    loc_colour: int  # material.base_color_factor, or -1
    colour: np.ndarray  # (4,) float32
    vao: int
    mode: int
    count: int
    indexed: bool


class _ForwardPass:
    """pyrender's forward pass for an AvatarScene, FLAT shading, without its per-draw cost.

    pyrender (renderer.py, `_forward_pass`) looks up the shader program, every uniform's
    location and the material's state for each primitive of each frame, through PyOpenGL's
    wrappers: about 2.5 ms a frame here, most of a terminal frame's render. This pass
    resolves those once per scene (pyrender still makes the meshes, buffers and programs:
    `_update_context`, `_get_primitive_program`) and draws in the scene's `draw_order`
    with the same programs, matrices and GL state, so the picture is pyrender's."""

    def __init__(self, pyrender_module) -> None:
        self._pyrender = pyrender_module
        self._scene = None
        self._draws: list[_Draw] = []

    def _prepare(self, r, avatar_scene) -> None:
        from OpenGL import GL
        from pyrender.constants import ProgramFlags

        flags = self._pyrender.RenderFlags.FLAT | self._pyrender.RenderFlags.OFFSCREEN
        r._update_context(avatar_scene.scene, flags)  # uploads this scene's meshes (and drops others')
        draws = []
        for node in avatar_scene.draw_order:
            for prim in node.mesh.primitives:
                program = r._get_primitive_program(prim, flags, ProgramFlags.USE_MATERIAL)
                pid = int(program._program_id)

                def loc(name: str, pid=pid) -> int:
                    return int(GL.glGetUniformLocation(pid, name))

                draws.append(
                    _Draw(
                        node,
                        prim,
                        pid,
                        loc("M"),
                        loc("V"),
                        loc("P"),
                        loc("material.base_color_factor"),
                        np.asarray(prim.material.baseColorFactor, np.float32),
                        int(prim._vaid),
                        int(prim.mode),
                        int(prim.indices.size if prim.indices is not None else len(prim.positions)),
                        prim.indices is not None,
                    )
                )
        self._scene, self._draws = avatar_scene, draws

    def render(self, r, avatar_scene, width: int, height: int, samples: int, counts: dict[int, int]) -> np.ndarray:
        """The colour picture of `avatar_scene` (already posed) through pyrender renderer `r`,
        whose framebuffer has `samples` samples a pixel (0: none, read as it is; else resolved
        first). `counts`: id(primitive) -> how many of its instances to draw (the rest are
        zero matrices that draw nothing; pyrender's pass draws them all)."""
        from OpenGL import GL

        if avatar_scene is not self._scene or any(not d.primitive._in_context() for d in self._draws):
            self._prepare(r, avatar_scene)
        scene = avatar_scene.scene
        r.viewport_width, r.viewport_height = width, height
        r._configure_main_framebuffer()
        GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, r._main_fb_ms)
        GL.glViewport(0, 0, width, height)
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glDepthMask(GL.GL_TRUE)
        GL.glDepthFunc(GL.GL_LESS)
        GL.glDepthRange(0.0, 1.0)
        GL.glClearColor(*scene.bg_color)
        GL.glClear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT)
        GL.glEnable(GL.GL_MULTISAMPLE)
        # the material state pyrender sets per draw, the same for every draw here (opaque,
        # one-sided, filled, no textures, no point sprites)
        GL.glEnable(GL.GL_BLEND)
        GL.glBlendFunc(GL.GL_ONE, GL.GL_ZERO)
        GL.glPolygonMode(GL.GL_FRONT_AND_BACK, GL.GL_FILL)
        GL.glEnable(GL.GL_CULL_FACE)
        GL.glCullFace(GL.GL_BACK)
        GL.glDisable(GL.GL_PROGRAM_POINT_SIZE)
        cam = scene.main_camera_node
        # the uniforms through PyOpenGL's raw entry points with ctypes pointers (its wrappers
        # convert every array: ~4 us a call)
        from OpenGL.raw.GL.VERSION.GL_2_0 import glUniform4fv, glUniformMatrix4fv

        V = _f32(np.linalg.inv(scene.get_pose(cam)))
        P = _f32(cam.camera.get_projection_matrix(width=width, height=height))
        program = None
        for d in self._draws:
            n = counts.get(id(d.primitive), 1)
            if n == 0:
                continue
            if d.program != program:
                program = d.program
                GL.glUseProgram(program)
                glUniformMatrix4fv(d.loc_v, 1, GL.GL_TRUE, V.ctypes.data_as(_FLOAT_P))
                glUniformMatrix4fv(d.loc_p, 1, GL.GL_TRUE, P.ctypes.data_as(_FLOAT_P))
            M = _f32(d.node.matrix)  # every mesh node is a child of the scene's root: its pose
            glUniformMatrix4fv(d.loc_m, 1, GL.GL_TRUE, M.ctypes.data_as(_FLOAT_P))
            if d.loc_colour >= 0:
                glUniform4fv(d.loc_colour, 1, d.colour.ctypes.data_as(_FLOAT_P))
            GL.glBindVertexArray(d.vao)
            if d.indexed:
                GL.glDrawElementsInstanced(d.mode, d.count, GL.GL_UNSIGNED_INT, ctypes.c_void_p(0), n)
            else:
                GL.glDrawArraysInstanced(d.mode, 0, d.count, n)
        GL.glBindVertexArray(0)
        GL.glUseProgram(0)
        GL.glFlush()
        if samples:
            color, _ = r._read_main_framebuffer(scene, self._pyrender.RenderFlags.FLAT)
            return color
        # no multisampling: the picture is read from where it was drawn (no resolving copy)
        return _read_colour(r._main_fb_ms, width, height)


class Renderer:
    """pyrender's OffscreenRenderer plus a cache of scenes (one per skeleton and style)."""

    MAX_SCENES = 8

    def __init__(self, size: tuple[int, int] = (320, 240), platform: str | None = None):
        ensure_platform(platform)
        configure_opengl()
        self._thread = threading.get_ident()
        try:
            import pyrender
            import pyrender.renderer

            _install_msaa_switch(pyrender.renderer)
            _install_colour_only_readback(pyrender.renderer)
            self._pyrender = pyrender
            self._offscreen = pyrender.OffscreenRenderer(int(size[0]), int(size[1]))
        except Exception as exc:  # EGL/OSMesa missing or no device: say so plainly
            raise RenderError(
                f"cannot start offscreen OpenGL ({ensure_platform()}): {type(exc).__name__}: {exc}"
            ) from exc
        self._scenes: collections.OrderedDict = collections.OrderedDict()
        self._samples = 4  # pyrender's own default, until the first job says otherwise
        self._pass = _ForwardPass(self._pyrender)
        self.frames_rendered = 0

    def _check_thread(self) -> None:
        if threading.get_ident() != self._thread:
            raise RenderError("the Renderer is used from a thread other than the one that made it; use RenderThread")

    def _scene(self, skeleton: Skeleton, style: Style):
        from .scene import AvatarScene

        key = (skeleton, style)
        scene = self._scenes.get(key)
        if scene is None:
            scene = AvatarScene(skeleton, style)
            self._scenes[key] = scene
            while len(self._scenes) > self.MAX_SCENES:
                self._scenes.popitem(last=False)
        self._scenes.move_to_end(key)
        return scene

    def render(self, job: RenderJob) -> np.ndarray:
        """The picture for `job`: (height, width, 3) uint8, row 0 at the top."""
        self._check_thread()
        from OpenGL import GL
        from OpenGL.raw.GL.VERSION.GL_1_5 import glBufferSubData

        w, h = int(job.size[0]), int(job.size[1])
        if w < 1 or h < 1:
            raise ValueError(f"image size must be positive, got {job.size}")
        points = np.asarray(job.points, float).reshape(-1, 3)
        scene = self._scene(job.skeleton, job.style)
        if scene.floor != job.floor:
            scene.set_floor(job.floor)
        cam = camera_for_frame(job.camera, points[: job.skeleton.num_joints])
        scene.set_camera(camera_pose(cam), cam.fov_y, cam.znear, cam.zfar, w / h)
        scene.place_grid(camera_centre(cam))
        off = self._offscreen
        off.viewport_width, off.viewport_height = w, h
        off._platform.make_current()
        samples = 4 if job.antialias else 0
        if samples != self._samples:
            self._samples = samples
            if off._renderer is not None:
                off._renderer._delete_main_framebuffer()  # remade with the new sample count
        # camera first: it places the key light the instances turn towards
        counts = {}
        for prim, mats, count in scene.instance_poses(points, job.highlight):
            prim.poses = mats
            counts[id(prim)] = count
            if prim._in_context():
                data = np.ascontiguousarray(np.transpose(prim.poses, (0, 2, 1)), dtype=np.float32)
                GL.glBindBuffer(GL.GL_ARRAY_BUFFER, prim._buffers[1])
                glBufferSubData(GL.GL_ARRAY_BUFFER, 0, data.nbytes, ctypes.c_void_p(data.ctypes.data))
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, 0)
        with _MSAA_LOCK:  # the switch is process-wide: hold it while pyrender may make a framebuffer
            _MSAA_SAMPLES[0] = samples
            if off._renderer is not None and off._platform.supports_framebuffers():
                color = self._pass.render(off._renderer, scene, w, h, samples, counts)
            else:  # OSMesa draws into its window buffer: pyrender's own pass
                color, _ = off.render(scene.scene, self._pyrender.RenderFlags.FLAT)
        self.frames_rendered += 1
        return color

    def close(self) -> None:
        if self._offscreen is not None:
            self._check_thread()
            self._offscreen.delete()
            self._offscreen = None
            self._scenes.clear()


class RenderThread:
    """A thread that owns the process's Renderer.

    submit(job, on_frame=None)  never blocks; one pending job at most, a newer one
                 replaces it (stats['dropped'] counts those). Each finished submitted
                 job calls on_frame(image, job) (or the thread's on_frame) ON THE RENDER
                 THREAD, and is kept as `latest()`.
    render(job)  blocks until that job's picture is ready and returns it; such
                 requests are never dropped and go before a pending submit.
    render_async(job)  the same request, returning its Future at once (jobs run in order).
    """

    def __init__(
        self,
        on_frame: Callable[[np.ndarray, RenderJob], None] | None = None,
        platform: str | None = None,
        size=(320, 240),
    ):
        self.on_frame = on_frame
        self._cond = threading.Condition()
        self._pending: tuple[RenderJob, Callable | None] | None = None
        self._sync: collections.deque[tuple[RenderJob, Future]] = collections.deque()
        self._latest: tuple[np.ndarray, RenderJob] | None = None
        self._closed = False
        self.stats = {"submitted": 0, "rendered": 0, "dropped": 0}
        ready: Future = Future()
        self._thread = threading.Thread(
            target=self._run, args=(ready, platform, size), name="avatar-render", daemon=True
        )
        self._thread.start()
        ready.result()  # raises RenderError if OpenGL cannot start

    def _run(self, ready: Future, platform, size) -> None:
        try:
            renderer = Renderer(size, platform)
        except BaseException as exc:
            ready.set_exception(exc)
            return
        ready.set_result(True)
        try:
            while True:
                with self._cond:
                    while not self._closed and not self._sync and self._pending is None:
                        self._cond.wait()
                    if self._closed:
                        break
                    if self._sync:
                        job, fut = self._sync.popleft()
                    else:
                        assert self._pending is not None  # the wait ends on a closed thread, a sync job or this
                        (job, callback), fut = self._pending, None
                        self._pending = None
                if fut is not None:
                    if not fut.set_running_or_notify_cancel():
                        continue
                    try:
                        fut.set_result(renderer.render(job))
                    except BaseException as exc:
                        fut.set_exception(exc)
                    continue
                image = renderer.render(job)
                with self._cond:
                    self._latest = (image, job)
                    self.stats["rendered"] += 1
                callback = callback or self.on_frame
                if callback is not None:
                    try:
                        callback(image, job)
                    except Exception:  # a failing consumer must not kill the render thread
                        import traceback

                        traceback.print_exc()
        finally:
            renderer.close()
            with self._cond:
                for _, fut in self._sync:
                    fut.set_exception(RenderError("render thread closed"))
                self._sync.clear()

    def submit(self, job: RenderJob, on_frame: Callable[[np.ndarray, RenderJob], None] | None = None) -> None:
        """Queue `job`, replacing any pending one; `on_frame` (else the thread's) gets the picture."""
        with self._cond:
            if self._closed:
                raise RenderError("render thread closed")
            if self._pending is not None:
                self.stats["dropped"] += 1
            self._pending = (job, on_frame)
            self.stats["submitted"] += 1
            self._cond.notify()

    def render(self, job: RenderJob, timeout: float | None = 60.0) -> np.ndarray:
        return self.render_async(job).result(timeout)

    def render_async(self, job: RenderJob) -> Future:
        """Queue `job` behind the other waited-for jobs and return its Future at once: a caller
        that keeps a few in flight (a GIF) keeps the render thread busy without waiting on it."""
        fut: Future = Future()
        with self._cond:
            if self._closed:
                raise RenderError("render thread closed")
            self._sync.append((job, fut))
            self._cond.notify()
        return fut

    def latest(self) -> tuple[np.ndarray, RenderJob] | None:
        with self._cond:
            return self._latest

    def close(self, timeout: float = 5.0) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify()
        self._thread.join(timeout)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()


_service: RenderThread | None = None
_service_lock = threading.Lock()


def render_service() -> RenderThread:
    """The process's RenderThread (made on first call; later calls return the same one)."""
    global _service
    with _service_lock:
        if _service is None or not _service.alive:
            _service = RenderThread()
        return _service
