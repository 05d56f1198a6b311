"""GIF writing: a 600-frame GIF at 320x240, the way avatar writes it now against the way
it did before, in the same process (so the machine's load hits both alike).

Before: every frame rendered, then Pillow's save_all on RGB frames, which quantizes each
frame to its own adaptive palette. Now (engine.render.gif.render_gif): one shared palette,
frames quantized without dithering and streamed to the file as the render thread makes
them, only the rectangle that changed, and the render helper (a second process, warmed up
here first) making runs of frames from the end. The two are timed alternately, twice each;
the ratio is of the medians. Also the encoding alone, on the same rendered frames.

With `--against REV` the old writer also runs on the renderer of git revision REV's tree
and this tree's writer on this tree's, each in a fresh process (so the helper starts
cold, as it does for a command), alternately: the time a person saw before (e.g. REV =
the commit before the work) against now, in the same run. With `--cli REV` the command
itself, `avatar render CLIP -o x.gif --frames 0:N --stride 1`, from REV's tree and from
this one, alternately: process start, imports and the BVH load included.

    .venv/bin/python bench/gif.py [--frames 600] [--repeats 2] [--against REV] [--cli REV]
"""

from __future__ import annotations

import argparse
import io
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# --engine-from TREE (one timed run in a fresh process, for --against): that tree's engine
ENGINE_FROM = sys.argv[sys.argv.index("--engine-from") + 1] if "--engine-from" in sys.argv else str(ROOT)
sys.path.insert(0, ENGINE_FROM)

import engine  # noqa: E402
from engine.render import gif  # noqa: E402

CLIP = ROOT / "archive" / "walk" / "walk_navigate_turns_09_12.bvh"  # 1919 frames at 120 fps


def _pillow_save_all(images, fp, durations) -> None:
    """Pillow's save_all on RGB images: each frame quantized to its own adaptive palette."""
    images[0].save(
        fp,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=durations,
        loop=0,
        optimize=False,
        disposal=1,
    )


def old_render_gif(motion, out, size, frames, stride) -> int:
    """The writer as it was: render everything, then Pillow's per-frame adaptive palettes."""
    from PIL import Image

    idx = gif.frame_indices(motion.num_frames, frames, stride)
    images = [Image.fromarray(img) for _, img in gif.render_images(motion, idx, size)]
    _pillow_save_all(images, out, gif.gif_durations_ms(len(images), motion.frame_time * stride))
    return len(images)


def old_encode(rgb_frames, durations) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    _pillow_save_all([Image.fromarray(f) for f in rgb_frames], buf, durations)
    return buf.getvalue()


def new_encode(rgb_frames, durations) -> bytes:
    from engine.render import gif_writer  # (this tree's; not in the trees --engine-from runs)

    buf = io.BytesIO()
    step = max(1, len(rgb_frames) // gif.PALETTE_SAMPLES)
    w = gif_writer.GifWriter(buf, gif_writer.shared_palette(rgb_frames[::step][: gif.PALETTE_SAMPLES]))
    for f, d in zip(rgb_frames, durations, strict=True):
        w.add(f, d)
    w.close()
    return buf.getvalue()


def timed(fn):
    t, c = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - t, time.process_time() - c, out


def single(which: str, frames: int) -> None:
    """One timed run of the old writer or this tree's, after a warm-up; prints wall and CPU."""
    m = engine.load_bvh(CLIP)
    gif.render_gif(m, os.devnull, (64, 48), slice(0, 4), 1)
    fn = old_render_gif if which == "before" else gif.render_gif
    with tempfile.TemporaryDirectory() as tmp:
        wall, cpu, _ = timed(lambda: fn(m, Path(tmp) / "x.gif", (320, 240), slice(0, frames), 1))
    print(json.dumps({"wall": wall, "cpu": cpu}))


def _tree(rev: str, into: Path) -> Path:
    """Git revision REV's files, unpacked under `into`."""
    import subprocess

    tree = into / "before"
    tree.mkdir()
    data = subprocess.run(["git", "-C", str(ROOT), "archive", rev], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(tree)], input=data, check=True)
    return tree


def cli(rev: str, frames: int, repeats: int) -> None:
    """`avatar render` to a GIF from REV's tree and from this one, fresh processes, alternately."""
    import subprocess

    walls: dict[str, list[float]] = {"before": [], "now": []}
    with tempfile.TemporaryDirectory() as tmp:
        tree = _tree(rev, Path(tmp))
        for _ in range(repeats):
            for which, src in (("before", tree), ("now", ROOT)):
                cmd = [sys.executable, "-m", "avatar", "render", str(CLIP), "-o", str(Path(tmp) / f"{which}.gif")]
                cmd += ["--frames", f"0:{frames}", "--stride", "1"]  # off a terminal: no progress bar
                env = dict(os.environ, PYTHONPATH=str(src))
                t = time.perf_counter()
                subprocess.run(cmd, cwd=src, env=env, capture_output=True, check=True)
                walls[which].append(time.perf_counter() - t)
                print(
                    f"  {which:>6} ({rev if which == 'before' else 'this tree'}): {walls[which][-1]:6.2f} s wall   "
                    f"(load {os.getloadavg()[0]:.1f})"
                )
    b, n = (statistics.median(walls[k]) for k in ("before", "now"))
    print(f"the command, {rev} against this tree, wall: now/before = {n / b:.3f} ({b:.2f} s -> {n:.2f} s)")


def against(rev: str, frames: int, repeats: int) -> None:
    """The old writer on REV's renderer against this tree's writer, fresh processes, alternately."""
    import subprocess

    runs: dict[str, list[dict]] = {"before": [], "now": []}
    with tempfile.TemporaryDirectory() as tmp:
        tree = _tree(rev, Path(tmp))
        for _ in range(repeats):
            for which, src in (("before", tree), ("now", ROOT)):
                cmd = [sys.executable, __file__, "--single", which, "--engine-from", str(src), "--frames", str(frames)]
                out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
                got = json.loads(out.strip().splitlines()[-1])
                runs[which].append(got)
                print(
                    f"  {which:>6} ({rev if which == 'before' else 'this tree'}): {got['wall']:6.2f} s wall, "
                    f"{got['cpu']:6.2f} s CPU   (load {os.getloadavg()[0]:.1f})"
                )
    b, n = (statistics.median(r["wall"] for r in runs[k]) for k in ("before", "now"))
    cb, cn = (statistics.median(r["cpu"] for r in runs[k]) for k in ("before", "now"))
    print(f"against {rev}, wall: now/before = {n / b:.3f} ({b:.2f} s -> {n:.2f} s); CPU {cn / cb:.3f}")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--against", metavar="REV", help="also: the old writer on REV's renderer, in fresh processes")
    ap.add_argument("--cli", metavar="REV", help="also: the `avatar render` command of REV's tree against this one")
    ap.add_argument("--single", choices=("before", "now"), help=argparse.SUPPRESS)
    ap.add_argument("--engine-from", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.single:
        single(a.single, a.frames)
        return 0
    m = engine.load_bvh(CLIP)
    size, frames = (320, 240), slice(0, a.frames)
    gif.render_gif(m, os.devnull, (64, 48), slice(0, 4), 1)  # start the renderer, compile shaders
    from engine.render.helper import render_helper  # (not in the trees --engine-from runs)

    aide = render_helper()
    if aide is not None:
        aide.ready.result()  # and the helper: the writer's steady state, as in a long-lived process
    load = os.getloadavg()[0]
    print(f"{CLIP.name}: {a.frames} frames at {size[0]}x{size[1]}, load average {load:.1f} on {os.cpu_count()} cores")
    walls = {"before": [], "now": []}
    cpus = {"before": [], "now": []}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(a.repeats):
            for name, fn in (("before", old_render_gif), ("now", gif.render_gif)):
                out = Path(tmp) / f"{name}.gif"
                runs = aide.answered if aide is not None else 0
                wall, cpu, n = timed(lambda fn=fn, out=out: fn(m, out, size, frames, 1))
                walls[name].append(wall)
                cpus[name].append(cpu)
                runs = (aide.answered if aide is not None else 0) - runs
                print(
                    f"  {name:>6}: {wall:6.2f} s wall, {cpu:6.2f} s CPU (this process), {n} frames, "
                    f"{out.stat().st_size / 1e6:.2f} MB, {runs} runs of frames made by the helper"
                )
    before, now = statistics.median(walls["before"]), statistics.median(walls["now"])
    print(f"render + write, wall: now/before = {now / before:.3f} ({before:.2f} s -> {now:.2f} s)")
    cb, cn = statistics.median(cpus["before"]), statistics.median(cpus["now"])
    print(f"render + write, CPU:  now/before = {cn / cb:.3f} ({cb:.2f} s -> {cn:.2f} s)")

    import numpy as np

    idx = gif.frame_indices(m.num_frames, frames, 1)
    rgb = np.stack([img for _, img in gif.render_images(m, idx, size)])
    durations = gif.gif_durations_ms(len(rgb), m.frame_time)
    tb, _, b = timed(lambda: old_encode(rgb, durations))
    tn, _, n = timed(lambda: new_encode(rgb, durations))
    print(
        f"encoding alone (same {len(rgb)} frames): now/before = {tn / tb:.3f} ({tb:.2f} s -> {tn:.2f} s; "
        f"{len(b) / 1e6:.2f} MB -> {len(n) / 1e6:.2f} MB)"
    )
    if a.against:
        against(a.against, a.frames, a.repeats)
    if a.cli:
        cli(a.cli, a.frames, a.repeats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
