"""The TUI's cost per picture on its render thread, by graphics mode: the OpenGL render and the
encoding (half-block Strips, sixel codes, kitty codes), as CPU time of the whole process
(time.process_time: llvmpipe's rasterizer threads too), so the machine's load moves it less
than wall time. At the sizes the real-terminal runs of bench/tui_cpu.py see:

    halfblock  tmux 160x50, the Synthesis viewport 120 x 46 cells = 120 x 92 pixels
    sixel      xterm 110x36 (6 x 13 pixel cells), the viewport 77 x 32 cells: rendered at
               400 x 360 (the 480 x 360 cap), resized to fill 462 x 416, then encoded
    kitty      rendered at the cap, 480 x 360, zlib + base64 (kitty scales it to the cells)

Each figure against half-block's (the baseline, in the same run), and what it costs at 30
pictures a second and at the rate the player asks for them (sixel and kitty: a new picture once
the last one's CPU time over PICTURE_CPU_SHARE has passed), as a share of one core. The
event loop's part (Textual writing the codes, the status line) is not in these figures; the
real terminals' totals are bench/tui_cpu.py --terminal xterm-sixel|kitty.
    python bench/tui_graphics.py
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np  # noqa: E402

import engine  # noqa: E402
from tui.camera import Camera  # noqa: E402
from tui.widgets.halfblock import HalfblockFrames  # noqa: E402

CLIP = ROOT / "archive" / "walk" / "walk_02_01.bvh"
CELL = (6, 13)  # xterm's default font
MODES = {  # mode: (render size, cells)
    "halfblock": ((120, 92), (120, 46)),
    "sixel": ((400, 360), (77, 32)),
    "kitty": ((480, 360), (77, 32)),
}
FPS = 30.0


def cpu_per_picture(fn, items, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t = time.process_time()
        for i in items:
            fn(i)
        best = min(best, (time.process_time() - t) / len(items))
    return best


def main() -> None:
    import tui.widgets.terminal_picture as tp
    from tui.engine_render import EngineRenderer

    tp.cell_pixels = lambda: CELL  # no terminal to ask here: xterm's cells
    print(f"TUI graphics, CPU per picture; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cpus")
    m = engine.load_bvh(CLIP)
    pos = m.positions()
    height = float(pos[:, :, 1].max() - pos[:, :, 1].min())
    frames = list(range(0, m.num_frames, 6))
    floor = float(pos[:, :, 1].min())
    renderer = None
    figures: dict[str, tuple[float, float]] = {}
    for mode, (size, cells) in MODES.items():
        if renderer is None:
            renderer = EngineRenderer(*size)  # one renderer per process, resized
        renderer.resize(*size)

        def draw(f: int) -> np.ndarray:
            centre = np.array([pos[f, 0, 0], pos[:, :, 1].mean(), pos[f, 0, 2]])
            return renderer.render(pos[f], m.parents, centre, height, Camera(), floor=floor)

        draw(0)
        images = [draw(f) for f in frames]
        t_render = cpu_per_picture(draw, frames)
        if mode == "halfblock":
            enc = HalfblockFrames()
            t_encode = cpu_per_picture(lambda i: enc.encode(images[i]), range(len(images)))
        else:
            encoder = tp.PictureEncoder(mode)
            encoder.encode(images[0], *cells)  # the session's palette
            t_encode = cpu_per_picture(lambda i: encoder.encode(images[i], *cells), range(len(images)))
        figures[mode] = (t_render, t_encode)
    from tui.widgets.player_view import PICTURE_CPU_SHARE

    base = sum(figures["halfblock"])
    for mode, (t_render, t_encode) in figures.items():
        total = t_render + t_encode
        rate = FPS if mode == "halfblock" else min(FPS, PICTURE_CPU_SHARE / total)  # the player's budget
        print(
            f"  {mode:>9}: render {t_render * 1e3:5.1f} ms + encode {t_encode * 1e3:5.1f} ms = "
            f"{total * 1e3:5.1f} ms CPU a picture ({total / base:.1f}x half-block); at 30/s {total * FPS:.0%} "
            f"of a core; the player plays {rate:.0f}/s: {total * rate:.0%}"
        )
    if renderer is not None:
        renderer.close()


if __name__ == "__main__":
    main()
