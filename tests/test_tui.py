"""Pilot tests of the TUI (App.run_test) on a small real archive, indexed by the real
daemon (`avatar daemon --once`). Playback runs on a ManualClock: deterministic."""

from __future__ import annotations

import asyncio
import math
import shutil
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, SAMPLE_ARCHIVE
from pilot_support import until
from textual import events

from tui.app import AvatarApp
from tui.clock import ManualClock
from tui.screenshot import screen_text

BROKEN = "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n"


def make_archive(root):
    (root / "walk").mkdir(parents=True)
    (root / "run").mkdir()
    (root / "bad").mkdir()
    shutil.copy(SAMPLE_ARCHIVE / "walk" / "walk_02_01.bvh", root / "walk")
    shutil.copy(SAMPLE_ARCHIVE / "run" / "run_09_01.bvh", root / "run")
    (root / "bad" / "broken.bvh").write_text(BROKEN)
    return root


@pytest.fixture(scope="module")
def indexed_archive(tmp_path_factory):
    root = make_archive(tmp_path_factory.mktemp("archive") / "archive")
    subprocess.run(
        [sys.executable, "-m", "avatar", "daemon", str(root), "--once"], cwd=ROOT, capture_output=True, timeout=120
    )
    return root


def new_app(root, **kw):
    kw.setdefault("clock", ManualClock())
    return AvatarApp(root, start_daemon=False, default_database=False, renderer="sketch", **kw)


def test_archive_lists_clips_by_category_shows_errors_and_sees_a_dropped_file(tmp_path, indexed_archive):
    root = tmp_path / "archive"
    shutil.copytree(indexed_archive, root)

    async def run():
        app = new_app(root)
        async with app.run_test(size=(120, 30)) as pilot:
            assert await until(pilot, lambda: len(app.entries) == 3)
            screen = app.screen
            assert type(screen).__name__ == "ArchiveScreen"
            assert [r.category for r in app.entries] == ["bad", "run", "walk"]
            broken = next(r for r in app.entries if r.category == "bad")
            assert broken.status == "error" and "brace" in broken.error
            # the first row is selected: its error shows (once the detail pane has caught up)
            assert await until(pilot, lambda: "error" in screen_text(app) and "brace" in screen_text(app))
            text = screen_text(app)
            assert "walk_02_01" in text and "run_09_01" in text
            # a file dropped into the folder appears without a restart; its name is data, not markup
            shutil.copy(SAMPLE_ARCHIVE / "walk" / "walk_02_02.bvh", root / "walk" / "[red]dropped.bvh")
            assert await until(pilot, lambda: any("dropped" in r.path for r in app.entries))
            assert await until(pilot, lambda: "[red]dropped" in screen_text(app))

    asyncio.run(run())


def test_player_plays_deterministically_on_the_injected_clock(indexed_archive):
    clock = ManualClock()

    async def run():
        app = new_app(indexed_archive, clock=clock)
        async with app.run_test(size=(100, 30)) as pilot:
            assert await until(pilot, lambda: len(app.entries) == 3)
            table = app.screen.query_one("ClipTable")
            table.move_cursor(row=[r.category for r in app.entries].index("walk"))
            await pilot.press("enter")
            assert await until(
                pilot,
                lambda: (
                    type(app.screen).__name__ == "PlayerScreen"
                    and app.screen.item is not None
                    and app.screen.query("PlayerView Viewport")  # composed (a busy machine takes its time)
                ),
            )
            view = app.screen.view
            viewport = view.query_one("Viewport")
            fps = view.playback.fps
            assert view.frame == 0
            assert await until(pilot, lambda: viewport.image is not None)
            first = viewport.image.copy()
            clock.advance(1.0)
            assert await until(pilot, lambda: view.frame == int(fps))
            assert await until(pilot, lambda: not np.array_equal(viewport.image, first))
            await pilot.press("space")  # pause: time passes, the frame stays
            clock.advance(1.0)
            assert await until(pilot, lambda: f"⏸ frame {int(fps) + 1}/" in screen_text(app))
            assert view.frame == int(fps) and not view.playback.playing
            await pilot.press("full_stop", "full_stop")
            assert view.frame == int(fps) + 2
            await pilot.press("comma")
            assert view.frame == int(fps) + 1
            await pilot.press("end")
            assert view.frame == view.playback.num_frames - 1
            await pilot.press("x")
            assert view.frame == 0
            await pilot.press("l")
            assert view.playback.loop is False
            await pilot.press("right_square_bracket")
            assert view.playback.speed == 1.5
            yaw = view.camera.yaw
            await pilot.press("left", "plus", "c")
            assert view.camera.yaw != yaw and view.camera.zoom > 1 and view.camera.tracking is False
            # scrub: a click in the middle of the timeline seeks to the middle
            timeline = view.query_one("Timeline")
            await pilot.click(timeline, offset=(timeline.size.width // 2, 0))
            assert (
                abs(view.frame - view.playback.num_frames // 2) <= view.playback.num_frames // timeline.size.width + 1
            )
            text = screen_text(app)
            assert "walk_02_01" in text and f"frame {view.frame + 1}/" in text
            # the mouse over the picture: a drag orbits, the wheel zooms, a right- or shift-drag pans
            cam = view.camera
            await pilot.mouse_down(viewport, offset=(20, 8))
            await pilot.hover(viewport, offset=(30, 6))  # 10 cells right, 2 rows up
            await pilot.mouse_up(viewport, offset=(30, 6))
            assert math.degrees(view.camera.yaw - cam.yaw) % 360 == pytest.approx(30)
            assert math.degrees(view.camera.pitch - cam.pitch) == pytest.approx(10)
            assert (view.camera.pan_x, view.camera.pan_y, view.camera.zoom) == (cam.pan_x, cam.pan_y, cam.zoom)
            zoom = view.camera.zoom
            await pilot._post_mouse_events([events.MouseScrollUp], viewport, offset=(20, 8))  # (Pilot has no wheel)
            assert view.camera.zoom == pytest.approx(zoom * 1.15)
            for kind in ({"button": 3}, {"shift": True}):
                cam = view.camera
                await pilot.mouse_down(viewport, offset=(20, 8), **kind)
                await pilot.hover(viewport, offset=(24, 10))  # right and down: the picture follows
                await pilot.mouse_up(viewport, offset=(24, 10))
                assert view.camera.pan_x < cam.pan_x and view.camera.pan_y > cam.pan_y, kind
                assert (view.camera.yaw, view.camera.pitch) == (cam.yaw, cam.pitch), kind

    asyncio.run(run())


def test_help_screen_command_palette_and_escape(indexed_archive):
    async def run():
        app = new_app(indexed_archive)
        async with app.run_test(size=(100, 30)) as pilot:
            await pilot.press("question_mark")
            assert type(app.screen).__name__ == "HelpScreen"
            assert "choice mode" in screen_text(app)
            await pilot.press("escape")
            assert type(app.screen).__name__ == "ArchiveScreen"
            await pilot.press("ctrl+p")
            assert await until(pilot, lambda: type(app.screen).__name__ == "CommandPalette")
            await pilot.press(*"convert")
            assert await until(pilot, lambda: "Convert a file" in screen_text(app))
            await pilot.press("escape")
            assert await until(pilot, lambda: type(app.screen).__name__ == "ArchiveScreen")
            await pilot.press("g")  # the steering screen's key works whether or not it is built

    asyncio.run(run())


def test_settings_form_validates_and_escape_closes(indexed_archive):
    async def run():
        app = new_app(indexed_archive)
        async with app.run_test(size=(110, 32)) as pilot:
            await pilot.press("d")
            assert type(app.screen).__name__ == "DatabasesScreen"
            await pilot.press("e")
            form = app.screen
            assert type(form).__name__ == "SettingsScreen"
            fps = form.query_one("#field-fps")
            fps.value = "0"
            assert await until(pilot, lambda: "enter a number above 0" in screen_text(app))
            # plain words that fit, never Python's "could not convert string to float"
            form.query_one("#field-sigma").value = "abc"
            assert await until(pilot, lambda: "enter a number from 0 to" in screen_text(app))
            assert "e.g. 0.5" in screen_text(app) and "convert" not in screen_text(app)
            assert form.query_one("#apply").disabled
            await pilot.press("enter")  # refused while invalid
            assert app.screen is form
            fps.value = "24"
            weights = form.query_one("#field-joint_weights")
            weights.focus()
            weights.value = ""
            await pilot.press(*"LeftFoot=2, adpsq")  # screen keys typed into a field are text
            assert type(app.screen).__name__ == "SettingsScreen" and weights.value == "LeftFoot=2, adpsq"
            assert await until(pilot, lambda: "Joint=weight" in screen_text(app))
            await pilot.press("escape")
            assert type(app.screen).__name__ == "DatabasesScreen"
            assert app.session.settings["sigma"] == "0"  # unchanged: the form was cancelled

    asyncio.run(run())


def test_convert_from_the_command_palette_writes_a_maximal_skeleton_bvh(indexed_archive, tmp_path):
    import engine

    out = tmp_path / "converted.bvh"

    async def run():
        app = new_app(indexed_archive)
        async with app.run_test(size=(100, 30)) as pilot:
            assert await until(pilot, lambda: len(app.entries) == 3)
            app.screen.query_one("ClipTable").move_cursor(row=[r.category for r in app.entries].index("run"))
            await pilot.press("ctrl+p")
            assert await until(pilot, lambda: type(app.screen).__name__ == "CommandPalette")
            await pilot.press(*"convert a file")
            assert await until(pilot, lambda: "Convert the selected archive clip" in screen_text(app))
            await pilot.press("enter")
            assert await until(pilot, lambda: type(app.screen).__name__ == "AskDialog")
            app.screen.query_one("#answer").value = str(out)
            await pilot.press("enter")
            assert await until(pilot, lambda: out.is_file() and app.last_conversion is not None)

    asyncio.run(run())
    source = engine.load_bvh(SAMPLE_ARCHIVE / "run" / "run_09_01.bvh")
    converted = engine.load_bvh(out)
    assert converted.num_frames == source.num_frames
    assert converted.names != source.names  # canonical joint names of the maximal skeleton


@pytest.mark.parametrize("graphics", ["sixel", "kitty"])
def test_terminal_graphics_viewports_show_frames(indexed_archive, graphics):
    clock = ManualClock()

    async def run():
        app = new_app(indexed_archive, clock=clock, graphics=graphics)
        async with app.run_test(size=(90, 28)) as pilot:
            assert await until(pilot, lambda: len(app.entries) == 3)
            app.screen.query_one("ClipTable").move_cursor(row=[r.category for r in app.entries].index("walk"))
            await pilot.press("enter")
            assert await until(
                pilot, lambda: type(app.screen).__name__ == "PlayerScreen" and app.screen.query("Viewport")
            )
            viewport = app.screen.query_one("Viewport")
            assert viewport.graphics == graphics and viewport._picture is not None
            assert await until(pilot, lambda: viewport.frames_shown >= 1)
            shown = viewport.frames_shown
            clock.advance(0.5)
            assert await until(pilot, lambda: viewport.frames_shown > shown)
            assert viewport._picture.image is not None  # a PIL image handed to textual-image

    asyncio.run(run())


@pytest.mark.parametrize("answer", ["n", "y"])
def test_a_missing_archive_folder_is_offered_never_made_silently(tmp_path, answer):
    root = tmp_path / "nothing" / "here"

    async def run():
        app = new_app(root)
        async with app.run_test(size=(100, 30)) as pilot:
            assert await until(pilot, lambda: type(app.screen).__name__ == "ConfirmDialog")
            assert "There is no archive folder" in screen_text(app) and "Create it" in screen_text(app)
            assert not root.exists() and app.entries == []
            await pilot.press(answer)
            if answer == "y":
                assert await until(pilot, lambda: type(app.screen).__name__ == "ArchiveScreen")
                assert root.is_dir()
                shutil.copy(SAMPLE_ARCHIVE / "walk" / "walk_02_01.bvh", root / "walk_02_01.bvh")
                assert await until(pilot, lambda: "walk_02_01" in screen_text(app))
        return app

    app = asyncio.run(run())
    if answer == "n":
        assert not root.exists() and not root.parent.exists()
        assert app.return_code == 1
