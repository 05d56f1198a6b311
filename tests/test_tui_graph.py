"""Pilot tests of the Databases, Synthesis and Player screens with a real motion database
(engine.graph.database built from sample clips) and a ManualClock."""

from __future__ import annotations

import asyncio
import shutil

import numpy as np
import pytest
from conftest import FIXTURES, SAMPLE_ARCHIVE
from pilot_support import until

import engine
from tui import graph
from tui.app import AvatarApp
from tui.clock import ManualClock
from tui.screenshot import screen_text
from tui.settings_model import defaults, parse_settings

CLIPS = [("walk", "walk_02_01.bvh"), ("walk", "walk_05_01.bvh"), ("run", "run_jog_02_03.bvh")]


@pytest.fixture(scope="module")
def archive_with_default_db(tmp_path_factory):
    root = tmp_path_factory.mktemp("graph") / "archive"
    for cat, name in CLIPS:
        (root / cat).mkdir(parents=True, exist_ok=True)
        shutil.copy(SAMPLE_ARCHIVE / cat / name, root / cat / name)
    values, _ = parse_settings(defaults())
    clips = [(n[:-4], engine.load_bvh(root / c / n)) for c, n in CLIPS]
    db = graph.build(clips, values, lambda f, t="": None, lambda: False)
    (root / ".avatar").mkdir()
    graph.save(db, root / ".avatar" / "default.avdb")
    return root


def new_app(root, clock=None):
    return AvatarApp(root, clock=clock or ManualClock(), start_daemon=False, renderer="sketch")


def test_databases_screen_loads_the_default_builds_with_progress_and_cancels(archive_with_default_db, tmp_path):
    root = tmp_path / "archive"
    shutil.copytree(archive_with_default_db, root)

    async def run():
        app = new_app(root)
        async with app.run_test(size=(120, 36)) as pilot:
            await pilot.press("d")
            seen = app.session.history
            assert await until(pilot, seconds=15.0, predicate=lambda: app.session.database is not None)
            assert await until(pilot, lambda: "strongly connected" in screen_text(app))
            text = screen_text(app)
            assert (
                "default.avdb" in text
                and "transitions after" in text
                and "  scc" in text
                and "strongly connected" in text
            )
            assert app.session.database.num_clips == 3
            # rebuild from the settings form with a different blend window: progress, then a new database
            old = app.session.database
            await pilot.press("e")
            app.screen.query_one("#field-blend_window").value = "6"
            await pilot.press("ctrl+s")
            assert await until(
                pilot, seconds=15.0, predicate=lambda: app.session.database is not old and not app.session.busy
            )
            seen = app.session.history
            assert app.session.database.settings.blend_time == pytest.approx(6 / 30)
            fractions = [m.fraction for m in seen if m.job == "rebuild" and not m.done]
            assert fractions and fractions == sorted(fractions)
            assert any(m.done and m.job == "rebuild" and m.error is None for m in seen)
            # a build cancelled at once ends as "cancelled" and keeps the database it had
            current = app.session.database
            app.session.rebuild(app.session.settings)
            app.screen.action_cancel()  # what Esc does; called in the same tick, before the job can end
            assert await until(pilot, seconds=15.0, predicate=lambda: not app.session.busy)
            assert await until(pilot, lambda: any(m.done and m.error == "cancelled" for m in app.session.history))
            seen = app.session.history
            assert any(m.done and m.error == "cancelled" for m in seen)
            assert app.session.database is current
            # save under a new name and load it back
            out = tmp_path / "copy.avdb"
            app.session.save(out)
            assert await until(pilot, seconds=15.0, predicate=lambda: out.is_file() and not app.session.busy)
            app.session.load(out)
            assert await until(pilot, seconds=15.0, predicate=lambda: app.session.path == out and not app.session.busy)
            assert app.session.database.num_frames == current.num_frames

    asyncio.run(run())


def test_synthesis_random_walk_is_seeded_and_choice_mode_takes_a_transition(archive_with_default_db, tmp_path):
    clock = ManualClock()

    async def run():
        app = new_app(archive_with_default_db, clock)
        async with app.run_test(size=(120, 40)) as pilot:
            assert await until(pilot, seconds=15.0, predicate=lambda: app.session.database is not None)
            await pilot.press("s")
            screen = app.screen
            assert await until(pilot, seconds=15.0, predicate=lambda: screen.item is not None)
            assert f"seed {screen.seed}" in screen_text(app)
            first = screen.item.motion
            screen.action_randomize(screen.seed)  # the same seed: the same motion
            assert await until(pilot, seconds=15.0, predicate=lambda: screen.item.motion is not first)
            assert np.allclose(screen.item.motion.rotations, first.rotations)
            assert len(screen.item.segments) > 1  # it does jump
            # choice mode: top-k choices with a probability and a root-path preview each
            await pilot.press("m")
            assert screen.choice_mode and screen.choices
            text = screen_text(app)
            assert "choice mode" in text and "% chance among the choices shown" in text and "from frame" in text
            assert all(c.root_path.shape[1] == 2 and len(c.root_path) > 2 for c in screen.choices)
            before = len(screen.live.frames)
            chosen = screen.choices[0]
            await pilot.press("1")
            assert len(screen.live.frames) > before
            assert chosen.token.target in screen.live.frames  # the walk went through the chosen jump
            assert "took 1" in screen_text(app)
            # playing on extends the walk by itself
            n = screen.item.motion.num_frames
            for _ in range(12):
                clock.advance(0.5)
                await pilot.pause(0.05)
            assert await until(pilot, seconds=15.0, predicate=lambda: screen.item.motion.num_frames > n)
            # save as BVH through the dialog
            out = tmp_path / "synth.bvh"
            await pilot.press("w")
            app.screen.query_one("#answer").value = str(out)
            await pilot.press("enter")
            assert await until(
                pilot, predicate=lambda: app.screen.query("#answer") and not app.screen.query_one("#answer").value
            )
            await pilot.press("enter")  # no rig: the maximal skeleton
            assert await until(pilot, seconds=15.0, predicate=lambda: out.is_file())
            assert engine.load_bvh(out).num_frames == len(screen.live.frames)
            # and onto a rig: the second question names one
            rig = FIXTURES / "makehuman" / "walk1.bvh"
            on_rig = tmp_path / "on_rig.bvh"
            await pilot.press("w")
            app.screen.query_one("#answer").value = str(on_rig)
            await pilot.press("enter")
            assert await until(
                pilot, predicate=lambda: app.screen.query("#answer") and not app.screen.query_one("#answer").value
            )
            app.screen.query_one("#answer").value = str(rig)
            await pilot.press("enter")
            assert await until(pilot, seconds=15.0, predicate=lambda: on_rig.is_file())
            assert engine.load_bvh(on_rig).names == engine.load_bvh(rig).names
            # and as glTF (docs/export.md)
            glb = tmp_path / "synth.glb"
            await pilot.press("w")
            app.screen.query_one("#answer").value = str(glb)
            await pilot.press("enter")
            assert await until(  # the rig question offers the last rig
                pilot,
                predicate=lambda: app.screen.query("#answer") and app.screen.query_one("#answer").value == str(rig),
            )
            app.screen.query_one("#answer").value = ""  # the maximal skeleton
            await pilot.press("enter")
            assert await until(pilot, seconds=15.0, predicate=lambda: glb.is_file())
            from engine.export.gltf import read_gltf_summary

            assert read_gltf_summary(glb).frames == len(screen.live.frames)

    asyncio.run(run())


def test_a_long_live_walk_plays_a_window_and_saves_it_whole(archive_with_default_db):
    db = graph.load(archive_with_default_db / ".avatar" / "default.avdb")
    live = graph.LiveWalk(db, seed=3)
    live.WINDOW_SECONDS = 1.0
    for _ in range(3):
        live.take_default()
    total = len(live.frames)
    dropped = live.trim()
    assert dropped == total - 30 and live.trim() == 0
    assert live.item().motion.num_frames == 30
    whole = live.item(whole=True)
    assert whole.motion.num_frames == total
    assert np.allclose(whole.motion.rotations[-30:], live.item().motion.rotations)


def test_player_shows_each_transition_as_it_happens(archive_with_default_db):
    clock = ManualClock()

    async def run():
        app = new_app(archive_with_default_db, clock)
        async with app.run_test(size=(120, 36)) as pilot:
            assert await until(pilot, seconds=15.0, predicate=lambda: app.session.database is not None)
            item = graph.random_walk(app.session.database, 7, 20.0)
            app.play(item)
            assert await until(
                pilot,
                seconds=15.0,
                predicate=lambda: type(app.screen).__name__ == "PlayerScreen" and app.screen.query("PlayerView"),
            )
            screen = app.screen
            second = item.segments[1]
            fps = item.motion.fps
            clock.advance((second.start + 1) / fps)
            assert await until(pilot, seconds=15.0, predicate=lambda: screen.view.frame >= second.start)
            assert await until(pilot, lambda: screen.transitions_seen >= 1)
            text = screen_text(app)
            assert second.clip in text and f"→ {second.clip}:{second.source_frame}" in text

    asyncio.run(run())


def test_databases_screen_shows_coverage_and_runs_an_experiment(archive_with_default_db, tmp_path, monkeypatch):
    root = tmp_path / "archive"
    shutil.copytree(archive_with_default_db, root)
    monkeypatch.setattr(graph, "EXPERIMENT_SWEEPS", ("threshold=0.2,0.4",))  # two settings keep it short

    async def run():
        app = new_app(root)
        async with app.run_test(size=(160, 50)) as pilot:
            await pilot.press("d")
            assert await until(pilot, seconds=15.0, predicate=lambda: app.session.database is not None)
            await pilot.pause(0.1)
            text = screen_text(app)
            assert "clips: frames in the graph" in text
            for row in graph.coverage(app.session.database):
                assert f"{row['frames_in_graph']}/{row['frames']}" in text
            await pilot.press("x")
            done = lambda: any(m.job == "experiment" and m.done for m in app.session.history)  # noqa: E731
            assert await until(pilot, seconds=120.0, predicate=done)
            last = [m for m in app.session.history if m.job == "experiment"][-1]
            assert last.error is None
            await pilot.pause(0.1)
            assert "report in" in screen_text(app)

    asyncio.run(run())
    index = root / ".avatar" / "experiment" / "index.html"
    assert index.is_file() and "threshold=0.2" in index.read_text()
    assert (root / ".avatar" / "experiment" / "coverage_threshold.png").is_file()
