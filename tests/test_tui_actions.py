"""Live action requests on the Synthesis screen (engine.control.actions through tui.graph.LiveWalk):
a Textual pilot with a real database of the sample's walk, run and jump clips and a ManualClock."""

from __future__ import annotations

import asyncio
import shutil

import numpy as np
import pytest
from conftest import SAMPLE_ARCHIVE
from pilot_support import until

import engine
from engine.labels import LabelRange
from tui import graph
from tui.app import AvatarApp
from tui.clock import ManualClock
from tui.screenshot import screen_text
from tui.settings_model import defaults, parse_settings


@pytest.fixture(scope="module")
def archive(tmp_path_factory):
    root = tmp_path_factory.mktemp("actions") / "archive"
    rows = [
        p.relative_to(SAMPLE_ARCHIVE)
        for c in ("walk", "run", "jump")
        for p in sorted((SAMPLE_ARCHIVE / c).glob("*.bvh"))
    ]
    for rel in rows:
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(SAMPLE_ARCHIVE / rel, root / rel)
    values, _ = parse_settings(defaults())
    clips = [(rel.stem, engine.load_bvh(root / rel)) for rel in rows]
    labels = {rel.stem: (LabelRange(0, 10**9, rel.parts[0]),) for rel in rows}
    db = graph.build(clips, values, lambda f, t="": None, lambda: False, labels)
    (root / ".avatar").mkdir()
    graph.save(db, root / ".avatar" / "default.avdb")
    return root


def test_from_a_walk_run_then_jump_are_reached_soon_after_their_keys(archive):
    clock = ManualClock()
    fps = 30.0

    async def run():
        app = AvatarApp(archive, clock=clock, start_daemon=False, renderer="sketch")
        async with app.run_test(size=(120, 40)) as pilot:
            assert await until(pilot, seconds=15.0, predicate=lambda: app.session.database is not None)
            await pilot.press("s")
            screen = app.screen
            assert await until(pilot, seconds=15.0, predicate=lambda: screen.item is not None)
            db = app.session.database
            names = screen.action_labels()
            assert names == ("jump", "run", "walk")
            assert "F2 jump · F3 run · F4 walk" in screen_text(app)

            def shown_labels() -> tuple[str, ...]:
                f = graph.frame_at(db, screen.item, int(screen.view.playback.frame))
                return db.frame_labels(f) if f is not None else ()

            async def ask(key: str, label: str) -> float:
                await pilot.press(key)
                assert f"{label} in " in screen_text(app)
                for n in range(int(10 * fps)):
                    if label in shown_labels():
                        return n / fps
                    clock.advance(1 / fps)
                    await pilot.pause(0.01)
                raise AssertionError(f"{label} never showed")

            await ask("f4", "walk")  # start from a walk
            for _ in range(15):
                clock.advance(1 / fps)
                await pilot.pause(0.01)
            assert "walk" in shown_labels()
            waits = [await ask("f3", "run")]
            for _ in range(10):
                clock.advance(1 / fps)
                await pilot.pause(0.01)
            waits.append(await ask("f2", "jump"))
            print(f"key to first frame: run {waits[0]:.2f} s, jump {waits[1]:.2f} s; median {np.median(waits):.2f} s")
            assert np.median(waits) <= 1.5
            assert "asked for run" in screen_text(app) and "asked for jump" in screen_text(app)

    asyncio.run(run())


def test_the_steering_screen_plays_an_action_asked_for_and_steers_on(archive):
    from engine.graph.avdb import load_database

    clock = ManualClock()
    database = load_database(archive / ".avatar" / "default.avdb")

    async def run():
        app = AvatarApp(archive, start_daemon=False, default_database=False, renderer="sketch", clock=clock)
        async with app.run_test(size=(130, 40)) as pilot:
            app.session.database = database
            await pilot.press("g")
            screen = app.screen
            assert await until(pilot, lambda: screen.controller is not None)

            def play(frames):
                for _ in range(frames):
                    clock.advance(1 / 30)
                    screen.tick()

            play(30)
            await pilot.pause(0.05)
            assert "F2 jump · F3 run · F4 walk" in screen_text(app)
            heading = screen.controller.desired_heading
            await pilot.press("f3")
            assert screen.asked is not None and "run: on its way" in screen.note
            waited = 0
            while screen.asked is not None and not screen.asked[2] and waited < 90:
                play(1)
                waited += 1
            assert screen.asked is not None and screen.asked[2] == 1, screen.note  # run is playing
            assert waited / 30 <= 1.5 and screen.note == "run now"
            play(60)
            assert screen.asked is None and screen.note == "run done: steering" and screen.controller.wanted is None
            assert screen.controller.desired_heading == heading  # steering was never dropped

    asyncio.run(run())


def test_an_action_key_on_the_player_reaches_its_label_and_the_provenance_line_shows_its_clip(archive):
    clock = ManualClock()
    fps = 30.0

    async def run():
        app = AvatarApp(archive, clock=clock, start_daemon=False, renderer="sketch")
        async with app.run_test(size=(120, 40)) as pilot:
            assert await until(pilot, seconds=15.0, predicate=lambda: app.session.database is not None)
            db = app.session.database
            app.play(graph.random_walk(db, 3, 4.0))
            await pilot.pause(0.05)
            screen = app.screen
            assert "F2 jump · F3 run · F4 walk" in screen_text(app)
            await pilot.press("f3")
            assert "asked for run: in " in screen_text(app)
            for _ in range(int(3 * fps)):
                f = graph.frame_at(db, screen.item, int(screen.view.playback.frame))
                if f is not None and "run" in db.frame_labels(f):
                    break
                clock.advance(1 / fps)
                await pilot.pause(0.01)
            else:
                raise AssertionError("run never showed on the Player")
            await pilot.press("space")  # paused: the status and provenance lines show the frame on screen
            await pilot.pause(0.05)
            shown = screen.view.playback.index
            f = graph.frame_at(db, screen.item, shown)
            clip = db.clip_names[int(db.clip_of_frame[f])].split("#")[0]
            _, _, clip_frame, labels, _ = screen.item.provenance[shown]
            assert "run" in labels.split(";")
            assert f"from {clip} frame {clip_frame} · " in screen_text(app)

    asyncio.run(run())


def test_the_script_editor_refuses_an_unknown_label_and_plays_a_script_whose_provenance_matches_it(archive):
    async def run():
        app = AvatarApp(archive, clock=ManualClock(), start_daemon=False, renderer="sketch")
        async with app.run_test(size=(80, 24)) as pilot:
            assert await until(pilot, seconds=15.0, predicate=lambda: app.session.database is not None)
            await pilot.press("s")
            screen = app.screen
            assert await until(pilot, seconds=15.0, predicate=lambda: screen.item is not None)
            await pilot.press("t")
            await pilot.press(*"walk 2, fly")
            await pilot.pause(0.05)
            assert type(app.screen).__name__ == "AskDialog"
            error = str(app.screen.query_one("#error").render())
            assert "labelled 'fly'; its labels: jump, run, walk" in error, error
            await pilot.press(*["backspace"] * 3, *"run 2, jump", "enter")
            assert await until(pilot, predicate=lambda: screen.item.title.startswith("script:"))
            item = screen.item
            assert [s[2] for s in item.spans] == ["walk", "run", "jump"]
            wanted = {t: name for a, b, name in item.spans for t in range(a, b)}
            rows = [r for r in item.provenance if not r[4]]
            share = np.mean([wanted[r[0]] in r[3].split(";") for r in rows])
            print(f"script frames outside blends carrying the label asked for: {share:.0%}")
            assert share >= 0.9
            await pilot.pause(0.05)
            assert "▏walk" in screen_text(app) and "▏run" in screen_text(app)

    asyncio.run(run())
