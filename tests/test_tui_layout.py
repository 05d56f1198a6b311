"""The screens a new user meets, at 80x24 and 120x40 (text snapshots in tests/snapshots/,
see tests/test_tui_snapshots.py for how they are compared and regenerated): the Archive
table with every column inside its panel, the save dialog's rig question whole, Steering's
path mode with the keys that mode has, choice mode with every choice in view and names
cut with … (never wrapped mid-word), the Databases values, the empty Player. And the
choices: what a key takes is the choice on screen when it was pressed."""

from __future__ import annotations

import asyncio
import shutil

import pytest
from conftest import SAMPLE_ARCHIVE
from pilot_support import until
from test_tui_snapshots import check, settled

import engine
from tui import graph
from tui.app import AvatarApp
from tui.clock import ManualClock
from tui.screens.synthesis import middle_cut
from tui.screenshot import screen_text
from tui.settings_model import defaults, parse_settings

SIZES = [(80, 24), (120, 40)]
CLIPS = [
    ("walk", "walk_02_01.bvh"),
    ("walk", "walk_05_01.bvh"),
    ("walk", "walk_navigate_turns_09_12.bvh"),
    ("run", "run_jog_02_03.bvh"),
]


@pytest.fixture(scope="module")
def archive(tmp_path_factory):
    """Clips with long names, and a default database built from them (the first start's)."""
    root = tmp_path_factory.mktemp("layout") / "archive"
    for cat, name in CLIPS:
        (root / cat).mkdir(parents=True, exist_ok=True)
        shutil.copy(SAMPLE_ARCHIVE / cat / name, root / cat / name)
    values, _ = parse_settings(defaults())
    clips = [(n[:-4], engine.load_bvh(root / c / n)) for c, n in CLIPS]
    db = graph.build(clips, values, lambda f, t="": None, lambda: False)
    (root / ".avatar").mkdir()
    graph.save(db, root / ".avatar" / "default.avdb")
    return root


def new_app(root, clock, screen="archive"):
    return AvatarApp(root, clock=clock, start_daemon=False, renderer="sketch", start_screen=screen)


def lines(app) -> list[str]:
    return screen_text(app).splitlines()


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_archive_databases_and_empty_player_fit_their_panels(archive, size, monkeypatch):
    monkeypatch.chdir(archive.parent)
    tag = f"{size[0]}x{size[1]}"

    async def run():
        app = new_app(archive, ManualClock(), screen="player")
        async with app.run_test(size=size) as pilot:
            assert await until(pilot, lambda: type(app.screen).__name__ == "PlayerScreen")
            text = await settled(pilot, app, f"player_empty_{tag}", archive)
            check(f"player_empty_{tag}", text, archive)
            assert "Nothing to play yet" in text
            assert await until(pilot, lambda: len(app.entries) == len(CLIPS) and app.session.database is not None)
            await pilot.press("a")
            text = await settled(pilot, app, f"layout_archive_{tag}", archive)
            check(f"layout_archive_{tag}", text, archive)
            header = next(line for line in text.splitlines() if "category" in line and "clip" in line)
            assert header.split("│")[0].split()[-1] == "sec", header  # the last column shows, inside the panel
            assert "walk_navigate_turns_09_12" in text or "walk_navigate_tu…" in text or "…" in text
            await pilot.press("d")
            text = await settled(pilot, app, f"databases_{tag}", archive)
            check(f"databases_{tag}", text, archive)
            table = [line.split("│")[0] for line in text.splitlines() if line.startswith(("  strongly", "  sigma "))]
            assert len(table) == 2 and all(line.rstrip()[-1].isdigit() or line.rstrip()[-1] == ")" for line in table)

    asyncio.run(run())


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_choice_mode_and_the_rig_question_show_whole(archive, size, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)  # the save dialog offers a file here
    tag = f"{size[0]}x{size[1]}"
    clock = ManualClock()

    async def run():
        app = new_app(archive, clock, screen="synthesis")
        async with app.run_test(size=size) as pilot:
            screen = app.screen
            assert await until(pilot, lambda: app.session.database is not None and screen.item is not None)
            await pilot.press("m")
            assert await until(pilot, lambda: screen.choice_mode and len(screen.choices) == 4)
            text = await settled(pilot, app, f"choices_{tag}", tmp_path)
            check(f"choices_{tag}", text, tmp_path)
            for i, c in enumerate(screen.choices):  # each choice whole: its key, share, clip (or its start)
                assert f"{i + 1} {screen.shares[i]}%" in text
                assert middle_cut(c.clip, len(c.clip)) == c.clip  # (cut only when longer than its room)
                assert c.clip[:6] in text and c.clip[-5:] in text, (c.clip, text)  # its start and its end
            assert sum(screen.shares) == 100
            await pilot.press("w")
            assert await until(pilot, lambda: app.screen.query("#answer"))
            app.screen.query_one("#answer").value = str(tmp_path / "out.bvh")
            await pilot.press("enter")
            assert await until(pilot, lambda: "rig" in screen_text(app))
            text = await settled(pilot, app, f"save_rig_{tag}", tmp_path)
            check(f"save_rig_{tag}", text, tmp_path)
            assert "empty: the maximal skeleton" in " ".join(t.strip(" │┃▌▐") for t in text.splitlines())
            await pilot.press("escape")

    asyncio.run(run())


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_steering_path_mode_offers_the_keys_of_path_mode(archive, size, monkeypatch):
    monkeypatch.chdir(archive.parent)
    tag = f"{size[0]}x{size[1]}"

    async def run():
        app = new_app(archive, ManualClock(), screen="steering")
        async with app.run_test(size=size) as pilot:
            screen = app.screen
            assert await until(pilot, lambda: screen.controller is not None)
            assert await until(pilot, lambda: "Turn left" in lines(app)[-1] or "Faster" in lines(app)[-1])
            await pilot.press("m")
            assert await until(pilot, lambda: "Move cursor" in lines(app)[-1])
            text = await settled(pilot, app, f"steering_path_{tag}", archive)
            check(f"steering_path_{tag}", text, archive)
            footer = text.splitlines()[-1]
            assert "Turn" not in footer and "Faster" not in footer and "Slower" not in footer
            cursor = screen.cursor.copy()
            await pilot.press("up", "left")  # the arrows move the cursor (+X is left on the map)
            assert (screen.cursor - cursor).tolist() == [0.5, 0.5]
            await pilot.press("escape")
            assert await until(pilot, lambda: "Move cursor" not in lines(app)[-1] and "Turn left" in lines(app)[-1])

    asyncio.run(run())


def test_the_key_takes_the_choice_that_was_on_screen(archive):
    """The walk grows by itself while the user reads: the choices shown stay (counting down,
    or marked passed in place) until one is taken, and key 2 takes what line 2 showed."""
    clock = ManualClock()

    async def run():
        app = new_app(archive, clock, screen="synthesis")
        async with app.run_test(size=(120, 40)) as pilot:
            screen = app.screen
            assert await until(pilot, lambda: app.session.database is not None and screen.item is not None)
            await pilot.press("m")
            assert await until(pilot, lambda: screen.choice_mode and len(screen.choices) == 4)
            listed = list(screen.choices)
            grown = len(screen.live.frames)
            # play on until the walk has grown by itself at least once, the list still up
            for _ in range(400):
                clock.advance(0.05)
                await pilot.pause(0.01)
                if len(screen.live.frames) > grown:
                    break
            assert len(screen.live.frames) > grown, "the walk never grew by itself"
            assert [(c.clip, c.frame) for c in screen.choices] == [(c.clip, c.frame) for c in listed]
            assert any(screen.open), "every choice passed in one growth (the list should be new)"
            open_keys = [i for i, o in enumerate(screen.open) if o]
            passed = [i for i, o in enumerate(screen.open) if not o]
            text = screen_text(app)
            for i in passed:
                assert f"{i + 1} passed" in text
            if passed:  # the key of a passed choice takes nothing, and the list stays
                frames = len(screen.live.frames)
                await pilot.press(str(passed[0] + 1))
                assert len(screen.live.frames) == frames
                assert [(c.clip, c.frame) for c in screen.choices] == [(c.clip, c.frame) for c in listed]
            i = open_keys[-1]
            on_screen = screen.choices[i]
            assert f"{i + 1} {screen.shares[i]}%" in text and on_screen.clip[-5:] in text
            assert f"from frame {on_screen.frame}" in text
            before = len(screen.live.frames)
            await pilot.press(str(i + 1))
            assert on_screen.token.target in screen.live.frames[before:], "the walk did not take the choice shown"
            assert screen.transitions[-1].startswith(f"took {i + 1}: {on_screen.clip}:{on_screen.frame} ")
            assert await until(pilot, lambda: f"took {i + 1}: " in screen_text(app))

    asyncio.run(run())


def test_a_long_clip_name_is_cut_in_the_middle():
    assert middle_cut("walk_navigate_turns_09_12", 15) == "walk_na…s_09_12"
    assert len(middle_cut("walk_navigate_turns_09_12", 15)) == 15
    assert middle_cut("walk_02_01", 15) == "walk_02_01"
    assert middle_cut("walk_navigate", 4) == "wal…"
