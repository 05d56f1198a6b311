"""The TUI idles: a player ticks and renders only while it plays on the screen in front
(hidden, paused or covered it costs nothing), and half-block frames are encoded and
repainted only where they changed. Real renderer (the numpy sketch), real Textual pilot,
a ManualClock: no timed assertions, the tests wait for events."""

from __future__ import annotations

import asyncio
import shutil

import numpy as np
from conftest import SAMPLE_ARCHIVE
from pilot_support import until

import engine
from tui.app import AvatarApp
from tui.camera import Camera
from tui.clock import ManualClock
from tui.screenshot import screen_text
from tui.sketch import SketchRenderer
from tui.widgets.halfblock import HalfblockFrames, strips_from_image


def cells_of(strips) -> list[list[tuple]]:
    return [[(ch, seg.style) for seg in strip for ch in seg.text] for strip in strips]


def test_incremental_halfblock_frames_equal_full_encodes_and_name_only_changed_cells():
    motion = engine.load_bvh(SAMPLE_ARCHIVE / "walk" / "walk_02_01.bvh")
    pos = motion.positions()
    height = float(np.ptp(pos[:, :, 1]))
    renderer = SketchRenderer(96, 70)
    frames = []
    camera = Camera()
    for f in range(0, 120, 6):
        if f == 60:
            camera = camera.orbit(0.4, 0.1)  # everything moves
        frames.append(renderer.render(pos[f], motion.parents, pos[f, 0], height, camera))
    frames.append(frames[-1].copy())  # nothing changed
    renderer.resize(80, 51)  # another size, odd height: encoded whole
    frames.append(renderer.render(pos[0], motion.parents, pos[0, 0], height, camera))
    encoder, previous, partial = HalfblockFrames(), None, 0
    for image in frames:
        got = encoder.encode(image)
        assert cells_of(got.strips) == cells_of(strips_from_image(image))
        if got.regions is None:
            assert previous is None or previous.shape != image.shape
        else:
            partial += bool(got.regions)
            a, b = previous, image
            changed = (a != b).any(axis=2)
            changed = changed[0::2] | changed[1::2]
            covered = np.zeros_like(changed)
            for r in got.regions:  # whole rows, each holding a change
                assert (r.x, r.width, r.height) == (0, image.shape[1], 1) and changed[r.y].any()
                covered[r.y] = True
            assert not (changed & ~covered).any(), "a changed cell outside the repainted regions"
            assert covered.any(axis=1).sum() == len(got.regions) == changed.any(axis=1).sum()
            assert got.base is not None
        previous = image
    assert partial >= 10
    assert encoder.encode(frames[-1]).regions == ()


def test_a_hidden_paused_or_covered_player_does_not_tick_or_render(tmp_path):
    root = tmp_path / "archive"
    (root / "walk").mkdir(parents=True)
    shutil.copy(SAMPLE_ARCHIVE / "walk" / "walk_02_01.bvh", root / "walk")
    clock = ManualClock()

    async def run():
        app = AvatarApp(root, clock=clock, start_daemon=False, default_database=False, renderer="sketch")
        async with app.run_test(size=(100, 30)) as pilot:
            assert await until(pilot, lambda: len(app.entries) == 1)
            await pilot.press("enter")
            assert await until(pilot, lambda: type(app.screen).__name__ == "PlayerScreen" and app.screen.item)
            view = app.screen.view
            viewport = view.query_one("Viewport")
            assert await until(pilot, lambda: view._ticking and viewport.frames_shown >= 1)

            async def stands_still(why: str) -> None:
                assert await until(pilot, lambda: not view._ticking), why
                frame, shown, drawn = view.frame, viewport.frames_shown, app.render_thread.frames_drawn
                clock.advance(1.0)
                for _ in range(5):
                    await pilot.pause()
                assert (view.frame, viewport.frames_shown) == (frame, shown), why
                assert app.render_thread.frames_drawn == drawn, why

            async def moves_again() -> None:
                assert await until(pilot, lambda: view._ticking)
                frame = view.frame
                clock.advance(0.5)
                assert await until(pilot, lambda: view.frame != frame)

            await pilot.press("question_mark")  # the help covers the player
            await stands_still("covered by the help")
            await pilot.press("escape")
            await moves_again()
            await pilot.press("a")  # another screen in front
            await stands_still("hidden behind the archive")
            await pilot.press("p")
            await moves_again()
            await pilot.press("space")
            await stands_still("paused")
            assert "⏸" in screen_text(app)

    asyncio.run(run())
