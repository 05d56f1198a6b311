"""Seeing the avatar: offscreen rendering (pyrender, EGL), terminal images, GIFs, thumbnails.

Importing this package is light: it only picks the OpenGL platform. The heavy parts
load when first used:

    engine.render.camera     Camera, project(), orbit/zoom/pan/tracking (pure numpy)
    engine.render.terminal   half-block / sixel / kitty encoders, choosing one (numpy, no OpenGL)
    engine.render.sixel      the sixel encoder and its session palettes (numpy)
    engine.render.renderer   Renderer (one thread), RenderThread (owns that thread)
    engine.render.helper     render_helper(): a second process that renders (long GIFs)
    engine.render.scene      the pyrender scene (instanced bones, joints, grid, shadow)
    engine.render.frames     Motion -> metres-scaled points for the renderer
    engine.render.gif        render_gif()
    engine.render.gif_writer GifWriter, shared_palette: the GIF file, one palette, streamed
    engine.render.thumbnail  render_thumbnail()

The platform: PYOPENGL_PLATFORM=egl by default (Mesa llvmpipe works without a GPU);
set PYOPENGL_PLATFORM=osmesa (or call `ensure_platform("osmesa")` before anything
imports pyrender or OpenGL) to use OSMesa. PyOpenGL's per-call error checks are
turned off when we load it first (AVATAR_GL_DEBUG=1 keeps them).
"""

from __future__ import annotations

import importlib
import os

PLATFORMS = ("egl", "osmesa")


def ensure_platform(platform: str | None = None) -> str:
    """Choose the OpenGL platform before pyrender/PyOpenGL load; returns the one in force."""
    if platform is not None:
        if platform not in PLATFORMS:
            raise ValueError(f"unknown OpenGL platform {platform!r}; choose from {PLATFORMS}")
        os.environ["PYOPENGL_PLATFORM"] = platform
    return os.environ.setdefault("PYOPENGL_PLATFORM", "egl")


ensure_platform()


def configure_opengl() -> None:
    """Before PyOpenGL loads: no glGetError after every call (it costs ~2 ms a frame)."""
    import sys

    if "OpenGL.GL" not in sys.modules and os.environ.get("AVATAR_GL_DEBUG") != "1":
        import OpenGL

        OpenGL.ERROR_CHECKING = False
        if ensure_platform() == "egl" and "OpenGL.EGL" not in sys.modules:
            # PyOpenGL 3.1 bug: without error checking, OpenGL.raw.EGL._errors never
            # defines the _error_checker its wrappers name. Define it as "none".
            import OpenGL.raw.EGL._errors as egl_errors

            if not hasattr(egl_errors, "_error_checker"):
                egl_errors._error_checker = None
        OpenGL.ERROR_LOGGING = False


_LAZY = {
    "Camera": "camera",
    "project": "camera",
    "Renderer": "renderer",
    "RenderThread": "renderer",
    "RenderError": "renderer",
    "render_service": "renderer",
    "Style": "spec",
    "Skeleton": "spec",
    "AvatarFrames": "frames",
    "avatar_frames": "frames",
    "render_gif": "gif",
    "render_thumbnail": "thumbnail",
    "halfblock_rows": "terminal",
    "halfblock_ansi": "terminal",
}


def __getattr__(name: str):
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'engine.render' has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{mod}"), name)


__all__ = ["ensure_platform", "configure_opengl", "PLATFORMS", *_LAZY]
