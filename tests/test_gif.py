"""GIF writing: one shared palette, frames streamed as they are made, decoded back exactly
as mapped; and `avatar render` to GIF with its progress bar on a real terminal."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import ROOT, SAMPLE_ARCHIVE
from PIL import Image
from pty_support import run_on_a_terminal

from engine.render.gif_writer import GifWriter, shared_palette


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
    clip = SAMPLE_ARCHIVE / "run" / "run_09_01.bvh"
    code, stdout, seen = run_on_a_terminal(["render", clip, "-o", out, "--size", "80x60", "--stride", "2"])
    assert code == 0, seen
    assert "━" in seen and "writing" in seen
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


def _decoded(path) -> list[tuple[np.ndarray, int]]:
    """Every frame of a GIF as it shows (RGB), with its delay."""
    im = Image.open(path)
    out = []
    for k in range(im.n_frames):
        im.seek(k)
        out.append((np.asarray(im.convert("RGB")).copy(), im.info["duration"]))
    return out


def _ready_helper():
    from engine.render.helper import render_helper
    from engine.render.renderer import RenderError

    aide = render_helper()
    if aide is None:
        pytest.skip("one core: no render helper")
    try:
        aide.ready.result(timeout=120)
    except RenderError as exc:
        pytest.skip(f"EGL cannot initialise here: {exc}")
    return aide


NAVIGATE = SAMPLE_ARCHIVE / "walk" / "walk_navigate_turns_09_12.bvh"  # 1919 frames


def test_a_long_gif_made_with_the_render_helper_shows_the_same_frames_as_one_made_here(tmp_path):
    """The helper (a second process) makes runs of frames from the end of a long GIF; the
    file shows the same pictures for the same times as one made in this process alone."""
    import engine
    from engine.render.gif import HELPER_MIN_FRAMES, render_gif

    aide = _ready_helper()
    motion = engine.load_bvh(NAVIGATE)
    frames = slice(0, HELPER_MIN_FRAMES + 40)
    alone, shared = tmp_path / "alone.gif", tmp_path / "shared.gif"
    seen: list[float] = []
    assert render_gif(motion, alone, (80, 60), frames, 1, helper=False) == 280
    before = aide.answered
    assert render_gif(motion, shared, (80, 60), frames, 1, progress=lambda f, _: seen.append(f)) == 280
    assert aide.answered > before  # the helper made some of it
    got, want = _decoded(shared), _decoded(alone)
    assert len(got) == len(want) == 280
    for k, ((a, da), (b, db)) in enumerate(zip(got, want, strict=True)):
        assert da == db and np.array_equal(a, b), k
    assert seen == sorted(seen) and seen[-1] == 1.0  # progress counts the helper's runs too
    assert os.path.getsize(shared) > os.path.getsize(alone)  # each of its runs starts with a whole frame


def test_a_gif_is_whole_when_the_render_helper_dies_half_way(tmp_path):
    """The helper's process killed while it works: this process makes its runs instead, the
    file is complete and right, and the next long GIF gets a new helper."""
    import signal

    import engine
    from engine.render.gif import HELPER_MIN_FRAMES, render_gif
    from engine.render.helper import render_helper

    aide = _ready_helper()
    motion = engine.load_bvh(NAVIGATE)
    frames = slice(0, HELPER_MIN_FRAMES + 40)
    alone, shared = tmp_path / "alone.gif", tmp_path / "shared.gif"
    render_gif(motion, alone, (80, 60), frames, 1, helper=False)
    pid = aide.ready.result()

    def kill_once(fraction, _text) -> None:
        if fraction > 0.1 and aide.alive:
            os.kill(pid, signal.SIGKILL)
            deadline = time.monotonic() + 30
            while aide.alive and time.monotonic() < deadline:  # its end seen: its runs come back here
                time.sleep(0.01)

    assert render_gif(motion, shared, (80, 60), frames, 1, progress=kill_once) == 280
    assert not aide.alive
    for (a, da), (b, db) in zip(_decoded(shared), _decoded(alone), strict=True):
        assert da == db and np.array_equal(a, b)
    again = render_helper()
    assert again is not aide and again.ready.result(timeout=120) != pid


def test_a_script_without_a_main_guard_makes_a_long_gif_with_the_helper_and_runs_once(tmp_path):
    """The helper is `python -m engine.render.helper`, not multiprocessing's spawn: the calling
    script is not run again in it (spawn would, and fail without `if __name__ == ...`)."""
    from engine.render.gif import HELPER_MIN_FRAMES

    _ready_helper()
    script = tmp_path / "make.py"
    script.write_text(
        "import engine\n"
        "from engine.render.gif import render_gif\n"
        "from engine.render.helper import render_helper\n"
        "print('ran', flush=True)\n"
        "render_helper().ready.result(120)\n"
        f"m = engine.load_bvh({str(NAVIGATE)!r})\n"
        f"render_gif(m, {str(tmp_path / 'x.gif')!r}, (80, 60), slice(0, {HELPER_MIN_FRAMES + 40}), 1)\n"
        "print('answered', render_helper().answered)\n"
    )
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    lines = proc.stdout.split()
    assert lines.count("ran") == 1 and int(lines[lines.index("answered") + 1]) > 0, proc.stdout
    assert Image.open(tmp_path / "x.gif").n_frames == HELPER_MIN_FRAMES + 40


def test_a_run_goes_to_the_helper_as_data_and_comes_back_the_same_jobs(tmp_path):
    """The helper's requests are JSON and float64 bytes (nothing that could run code): a run
    of a GIF's jobs, its delays and palette read back equal, field for field."""
    import json

    import engine
    from engine.render.gif import frame_jobs
    from engine.render.helper import run_jobs, run_request

    motion = engine.load_bvh(NAVIGATE)
    job = frame_jobs(motion, list(range(0, 40)), (80, 60))
    jobs = [job(i) for i in range(10, 20)]
    palette = shared_palette(_frames()[::4])
    header, payload = run_request(jobs, [40] * 9 + [30], palette)
    header = json.loads(json.dumps(header))  # as it travels
    back, delays, pal = run_jobs(header, payload)
    assert delays == [40] * 9 + [30] and pal.getpalette() == palette.getpalette()
    for a, b in zip(back, jobs, strict=True):
        assert (a.skeleton, a.camera, a.size, a.style, a.floor, a.antialias) == (
            b.skeleton,
            b.camera,
            b.size,
            b.style,
            b.floor,
            b.antialias,
        )
        assert np.array_equal(a.points, b.points)
