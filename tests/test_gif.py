"""GIF writing: one shared palette, frames streamed as they are made, decoded back exactly
as mapped; and `avatar render` to GIF with its progress bar on a real terminal."""

from __future__ import annotations

import fcntl
import io
import os
import pty
import struct
import subprocess
import sys
import termios

import numpy as np
import pytest
from conftest import SAMPLE_ARCHIVE
from PIL import Image

from engine.render.gif import GifWriter, shared_palette


def _frames(n=12, w=64, h=48):
    """Moving squares in the renderer's colours on its background."""
    out = []
    for k in range(n):
        f = np.empty((h, w, 3), np.uint8)
        f[:] = (38, 42, 52)
        f[10:20, 3 * k : 3 * k + 10] = (226, 200, 160)
        f[30:40, 40:50] = (236, 120, 72) if k % 2 else (110, 190, 235)
        out.append(f)
    return out


def test_streamed_frames_decode_to_the_palette_mapped_pictures_and_repeats_merge():
    frames = _frames()
    frames.insert(5, frames[4].copy())  # a repeat: merged into the frame before, delays added
    buf = io.BytesIO()
    w = GifWriter(buf, shared_palette(frames[::3]))
    for f in frames:
        w.add(f, 40)
    w.close()
    assert w.frames == len(frames) - 1
    im = Image.open(io.BytesIO(buf.getvalue()))
    assert im.n_frames == w.frames and im.size == (64, 48) and im.info.get("loop") == 0
    total = 0
    decoded = []
    for k in range(im.n_frames):
        im.seek(k)
        total += im.info["duration"]
        decoded.append(np.asarray(im.convert("RGB")))
    assert total == 40 * len(frames)  # the running time is kept
    originals = frames[:5] + frames[6:]
    for got, want in zip(decoded, originals, strict=True):
        assert np.array_equal(got, want)  # these few colours are all in the palette: exact


def test_render_gif_shows_a_progress_bar_on_a_terminal_and_the_gif_reads_back(tmp_path):
    from engine.render.renderer import RenderError, render_service

    try:
        render_service()
    except RenderError as exc:
        pytest.skip(f"EGL cannot initialise here: {exc}")
    out = tmp_path / "run.gif"
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))  # 120 columns
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "avatar",
            "render",
            SAMPLE_ARCHIVE / "run" / "run_09_01.bvh",
            "-o",
            out,
            "--size",
            "80x60",
            "--stride",
            "2",
        ],
        stdout=subprocess.PIPE,
        stderr=slave,
        text=True,
    )
    os.close(slave)
    seen = b""
    while True:
        try:
            data = os.read(master, 65536)
        except OSError:
            break
        if not data:
            break
        seen += data
    stdout, _ = proc.communicate(timeout=120)
    os.close(master)
    assert proc.returncode == 0, seen
    assert "━" in seen.decode(errors="replace") and "writing" in seen.decode(errors="replace")
    assert stdout.startswith(f"wrote {out}: 75 frames, 80x60")
    assert Image.open(out).n_frames == 75  # 149 frames, every 2nd
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.gif"]


def test_render_gif_frames_are_the_rendered_frames_in_order_at_the_size_asked(tmp_path):
    """render_gif asks the render thread for frames ahead of the one it encodes: the file's
    frames are still the clip's frames, in order, each at the size asked and showing the
    avatar (each decodes nearest to the renderer's own picture of that frame)."""
    import engine
    from engine.render.camera import Camera, camera_fit
    from engine.render.frames import avatar_frames
    from engine.render.gif import render_gif
    from engine.render.renderer import RenderError, RenderJob, render_service

    try:
        service = render_service()
    except RenderError as exc:
        pytest.skip(f"EGL cannot initialise here: {exc}")
    motion = engine.load_bvh(SAMPLE_ARCHIVE / "walk" / "walk_02_01.bvh")
    fr = avatar_frames(motion)
    idx = list(range(0, 120, 8))  # 15 frames, each pose different
    size = (96, 72)
    cam = camera_fit(fr.points[idx], Camera(), *size)
    out = tmp_path / "walk.gif"
    assert render_gif(motion, out, size=size, frames=slice(0, 120), stride=8, camera=cam) == len(idx)
    direct = [
        service.render(RenderJob(fr.skeleton, fr.points[i], cam, size, floor=fr.floor, antialias=True)).astype(float)
        for i in idx
    ]
    im = Image.open(out)
    assert im.n_frames == len(idx)
    background = np.array((38, 42, 52), float)
    for k in range(len(idx)):
        im.seek(k)
        assert im.size == size
        got = np.asarray(im.convert("RGB"), float)
        assert (np.abs(got - background).sum(axis=2) > 60).mean() > 0.01  # the avatar, not an empty floor
        errors = [np.abs(got - d).mean() for d in direct]
        assert int(np.argmin(errors)) == k and errors[k] < 1.0, (k, errors)
