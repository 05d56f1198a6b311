"""Scenes: walking to a goal around obstacles (engine/control/scene.py, planner.py, navigator.py,
`avatar synth --scene`, the steering screen's scene mode).

The walks run on a database of the sample archive's walks and runs (tests/conftest.py's
SAMPLE_ARCHIVE, 30 fps), built once for the session. Ten of bench/scenes.py's 50 seeded random
scenes are walked here (the first ten of seed 28: the whole 50 take ~30 s, docs/benchmarks.md);
every measure is of the motion made, the root's ground track.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, SAMPLE_ARCHIVE

import engine
from engine.control.navigator import scene_run, speed_profile
from engine.control.paths import path_from_points, path_point_at
from engine.control.planner import NoWayThrough, Planner, plan_path, shortest_length
from engine.control.scene import Scene, SceneError, box, circle, clearance, load_scene, random_scene, save_scene

RADIUS = 0.3


@pytest.fixture(scope="session")
def walk_run_db():
    from engine.control.matching import matching_database_for
    from engine.graph.database import Settings, create_database

    paths = sorted((SAMPLE_ARCHIVE / "walk").glob("*.bvh")) + sorted((SAMPLE_ARCHIVE / "run").glob("*.bvh"))
    database = create_database([(p.stem, engine.load_bvh(p)) for p in paths], Settings(fps=30))
    return database, matching_database_for(database)


def seeded_scenes(n: int, seed: int = 28):
    """bench/scenes.py's scenes: drawn again when there is no way through."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        sc = random_scene(rng)
        try:
            out.append((sc, shortest_length(sc, (0.0, 0.0), sc.goal, RADIUS)))
        except NoWayThrough:
            pass
    return out


# ---- the file format ----------------------------------------------------------------------------


def test_scene_files_round_trip_and_bad_ones_say_what_is_wrong(tmp_path):
    sc = Scene((circle(1, 2, 0.5), box(-1, 3, 0, 4.5)), goal=(0.5, 6.0))
    save_scene(sc, tmp_path / "s.json")
    assert load_scene(tmp_path / "s.json") == sc
    assert json.loads((tmp_path / "s.json").read_text()) == {
        "obstacles": [{"circle": [1.0, 2.0, 0.5]}, {"box": [-1.0, 3.0, 0.0, 4.5]}],
        "goal": [0.5, 6.0],
    }
    bad = {
        '{"obstacles": [{"circle": [1, 2]}]}': "obstacle 1: a circle is [x, z, r], got [1, 2]",
        '{"obstacles": [{"circle": [0, 0, 1]}, {"box": [1, 2, 0, 3]}]}': "obstacle 2: a box needs xmin < xmax",
        '{"obstacles": [{"circle": [1, 2, -1]}]}': "obstacle 1: an obstacle's size must be a number above 0",
        '{"obstacles": [{"circle": [1e9, 2, 1]}]}': "a scene coordinate must be a number from -10000 to 10000",
        '{"obstacles": [{"cylinder": [1, 2, 1]}]}': 'an obstacle is {"circle": [x, z, r]} or {"box"',
        '{"obstacles": [], "goal": [1]}': '"goal" is a point [x, z]',
        '{"obstacles": [], "goal": [1, NaN]}': "the goal: a scene coordinate must be",
        '{"walls": []}': "unknown key 'walls'",
        "[1, 2]": "a scene is a JSON object",
        "{": "not JSON (line 1",
    }
    for text, message in bad.items():
        (tmp_path / "bad.json").write_text(text)
        with pytest.raises(SceneError) as exc:
            load_scene(tmp_path / "bad.json")
        assert message in str(exc.value) and "bad.json" in str(exc.value), (text, str(exc.value))


def test_clearance_is_exact_for_circles_and_boxes():
    sc = Scene((circle(0, 0, 1), box(3, -1, 5, 1)))
    d, k = clearance(sc, [(0, 2), (0, 0.5), (4, 0), (6, 2), (2.5, 0)])
    np.testing.assert_allclose(d, [1.0, -0.5, -1.0, np.sqrt(2), 0.5])
    assert list(k) == [0, 0, 1, 1, 1]


# ---- the planner ----------------------------------------------------------------------------------


def test_planned_paths_keep_the_radius_and_margin_and_are_near_shortest():
    rng = np.random.default_rng(5)
    for _ in range(15):
        sc = random_scene(rng)
        try:
            planner, path = plan_path(sc, (0.0, 0.0), sc.goal, RADIUS)
        except NoWayThrough:
            continue
        s = np.linspace(0.0, path.length, 4000)
        d = clearance(sc, path_point_at(path, s))[0]
        assert d.min() >= RADIUS + planner.margin - 1e-4, d.min()  # the grown polygons never cut inside
        ref = shortest_length(sc, (0.0, 0.0), sc.goal, RADIUS)
        straight = float(np.hypot(*sc.goal))
        assert straight - 1e-9 <= ref <= path.length + 1e-9
        np.testing.assert_allclose(path.points[0], [0, 0])
        np.testing.assert_allclose(path.points[-1], sc.goal)
    # nothing in the way: the straight line
    p = Planner(Scene((circle(5, 0, 1),)), RADIUS).plan((0, 0), (0, 4))
    assert len(p.points) == 2 and p.length == pytest.approx(4.0)
    # one circle in the way: around it, tangent, close to the exact length
    sc = Scene((circle(0, 3, 1),))
    exact = 2 * np.sqrt(9 - 1.3**2) + 1.3 * (np.pi - 2 * np.arccos(1.3 / 3))
    assert shortest_length(sc, (0, 0), (0, 6), RADIUS) == pytest.approx(exact, rel=2e-4)


def test_a_start_inside_the_margin_leaves_it_and_replans_are_kept_graph_lookups():
    sc = Scene((circle(0, 3, 1),), goal=(0, 6))
    planner = Planner(sc, RADIUS)
    start = np.array([0.0, 3.0 - 1.0 - RADIUS - 0.05])  # within the margin, clear of the radius
    path = planner.plan(start, sc.goal)
    assert clearance(sc, path.points[1:])[0].min() >= RADIUS + planner.margin - 1e-3
    assert planner.plan((0.1, 0.0), sc.goal).length > 6.0


def test_no_way_through_and_a_goal_inside_an_obstacle_are_refused_clearly():
    ring = Scene(tuple(circle(3 * np.sin(a), 3 * np.cos(a), 0.8) for a in np.linspace(0, 2 * np.pi, 10, False)))
    with pytest.raises(
        NoWayThrough,
        match=r"no way through from \(6.00, 6.00\) to the goal \(0.00, 0.00\): "
        r"obstacles 1, 2, 3, 4, 5, 6, 7, 8, 9, 10 wall in the goal for a body of radius 0.3 m",
    ):
        plan_path(ring, (6, 6), (0, 0))
    # a gap of 0.5 m: too narrow for 0.6 m of body; a smaller body passes (with a smaller margin)
    wall = Scene(  # a room with a 0.5 m door
        (
            box(-5, 3, -0.25, 3.4),
            box(0.25, 3, 5, 3.4),
            box(-5.4, -5, -5, 3.4),
            box(5, -5, 5.4, 3.4),
            box(-5.4, -5.4, 5.4, -5),
        )
    )
    with pytest.raises(NoWayThrough):
        plan_path(wall, (0, 0), (0, 6))
    planner, path = plan_path(wall, (0, 0), (0, 6), radius=0.2)
    assert planner.margin < 0.05 and path.length == pytest.approx(6.0, abs=0.01)
    with pytest.raises(SceneError, match=r"the goal \(-1.00, 3.20\) is inside obstacle 1, the box from"):
        plan_path(wall, (0, 0), (-1.0, 3.2))
    with pytest.raises(SceneError, match="is 0.10 m from obstacle 2.*a body of radius 0.3 m"):
        plan_path(wall, (0, 0), (1.0, 2.9))


def test_the_speed_slows_before_tight_turns_and_the_goal():
    path = path_from_points([[0, 0], [0, 5], [3, 5], [3, 10]])
    prof = speed_profile(path, 1.2)
    assert prof.at(2.0) == pytest.approx(1.2)
    assert prof.at(4.9) < 0.95  # a right angle ahead
    assert prof.at(path.length) < 0.4 and prof.at(path.length - 0.5) < 1.0  # braking to the goal


# ---- walks ------------------------------------------------------------------------------------------


def test_ten_seeded_random_scenes_are_walked_without_collisions(walk_run_db):
    _, db = walk_run_db
    reached, ratios = 0, []
    for k, (sc, ref) in enumerate(seeded_scenes(10)):
        walk, lines = scene_run(db, sc, frames=360, radius=RADIUS, seed=k)
        assert walk.collisions == 0 and walk.min_clearance >= RADIUS, (k, walk.min_clearance)
        reached += walk.goal_distance <= 0.5
        ratios.append(walk.walked / ref)
        assert "0 frames nearer than the radius" in lines[2]
    assert reached >= 0.95 * 10, reached
    assert max(ratios) <= 1.25, ratios


def test_a_drawn_path_through_an_obstacle_goes_around_it(walk_run_db):
    _, db = walk_run_db
    sc = Scene((circle(0.2, 3.0, 0.7), box(-2, 5.5, 1, 6)))
    path = path_from_points([[0, 0], [0, 3], [0, 8]])  # straight through both
    walk, _ = scene_run(db, sc, frames=420, follow=path, radius=RADIUS, seed=0)
    assert walk.collisions == 0 and walk.min_clearance >= RADIUS
    assert walk.goal_distance <= 0.5
    assert clearance(sc, walk.route.points)[0].min() >= RADIUS  # the route itself went round
    assert walk.route.length > 8.2


@pytest.mark.parametrize("mode", ["goal", "follow"])
def test_pushed_off_its_path_the_walker_replans_and_still_keeps_clear(walk_run_db, mode):
    from engine.control.controller import SteeringController
    from engine.control.navigator import SCENE_SETTINGS, Navigator, route_around

    _, db = walk_run_db
    sc = Scene((circle(0.0, 4.0, 0.6), box(-3.0, 6.0, -0.8, 6.5)), goal=(0.0, 8.0))
    planner = Planner(sc, RADIUS)
    drawn = path_from_points([[0, 0], [0, 8]])
    route = planner.plan((0, 0), sc.goal) if mode == "goal" else route_around(planner, drawn)
    ctrl = SteeringController(db, SCENE_SETTINGS, heading=0.0, seed=3)
    nav = Navigator(ctrl, planner, route)
    trail = []
    for i in range(400):
        if i == 45:  # a shove: 0.5 m to the side, away from the circle
            side = np.array([np.sign(ctrl.position[0]) or 1.0, 0.0]) * 0.5
            ctrl.position = ctrl.position + side
            ctrl.sim_position = ctrl.sim_position + side
        nav.update()
        ctrl.step()
        trail.append(ctrl.position.copy())
    assert nav.replans >= 1 and len(nav.replan_seconds) == nav.replans
    assert clearance(sc, np.array(trail))[0].min() >= RADIUS
    assert np.linalg.norm(trail[-1] - np.array(sc.goal)) <= 0.5


def avatar(*args):
    return subprocess.run(
        [sys.executable, "-m", "avatar", *map(str, args)], cwd=ROOT, capture_output=True, text=True, timeout=300
    )


def test_synth_scene_on_the_command_line(walk_run_db, tmp_path):
    from engine.graph import avdb

    database, _ = walk_run_db
    db_path = tmp_path / "wr.avdb"
    avdb.save_database(database, db_path)
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps({"obstacles": [{"circle": [0.3, 3, 0.6]}, {"box": [-2, 5, 0.5, 5.6]}], "goal": [0, 8]}))
    out = tmp_path / "walk.bvh"
    r = avatar("synth", db_path, "--scene", scene, "--frames", 330, "-o", out)
    assert r.returncode == 0, r.stderr
    assert "0 frames nearer than the radius" in r.stdout and "wrote" in r.stdout
    m = engine.load_bvh(out)
    assert m.num_frames == 330
    from engine.control.matching import guess_unit

    root = m.root[:, [0, 2]] * guess_unit(m)
    sc = load_scene(scene)
    assert clearance(sc, root)[0].min() >= RADIUS
    assert np.linalg.norm(root[-1] - [0, 8]) <= 0.5
    # --goal overrides the scene's; --follow and --scene together
    (tmp_path / "p.json").write_text("[[0, 0], [0, 8]]")
    r = avatar("synth", db_path, "--scene", scene, "--follow", tmp_path / "p.json", "--frames", 60, "-o", out)
    assert r.returncode == 0, r.stderr
    # refusals: one line each, nothing written
    walled = tmp_path / "walled.json"
    walled.write_text(json.dumps({"obstacles": [{"box": [-3, 2, 3, 2.4]}, {"box": [-3, -2, -2.6, 2.4]},
                                                {"box": [2.6, -2, 3, 2.4]}, {"box": [-3, -2.4, 3, -2]}],
                                  "goal": [5, 5]}))  # fmt: skip
    for args, message in (
        (("--scene", walled), "to the goal (5.00, 5.00): obstacles 1, 2, 3, 4 wall in the start for a body"),
        (("--scene", scene, "--goal", "0.3,3"), "the goal (0.30, 3.00) is inside obstacle 1"),
        (("--scene", scene, "--goal", "1,x"), "--goal: a scene coordinate must be a number"),
        (("--goal", "2,2", "--radius", "9"), "--radius: the body radius must be a number from 0 to 5 metres"),
        (("--radius", "0.5",), "--radius is the body's radius among obstacles"),
    ):  # fmt: skip
        bad = tmp_path / "bad.bvh"
        r = avatar("synth", db_path, *args, "--frames", 30, "-o", bad)
        assert r.returncode != 0 and message in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert "Traceback" not in r.stderr and not bad.exists()


def test_the_core_imports_no_shapely_or_networkx_until_it_plans():
    code = (
        "import sys, engine.control.scene, engine.control.planner, engine.control.navigator\n"
        "print(','.join(m for m in sys.modules if m.split('.')[0] in ('shapely', 'networkx')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


# ---- the steering screen ---------------------------------------------------------------------------


def test_scene_map_snapshot():
    """The map with a circle, a box, the body's halo, the goal and the planned path:
    tests/snapshots/steering_scene_map.png
    (regenerate with AVATAR_UPDATE_SNAPSHOTS=1 and look at it)."""
    import os

    from PIL import Image

    from tui.widgets.steering_map import GOAL_C, HALO_C, OBSTACLE_C, draw_steering_map

    sc = Scene((circle(0.5, 2.5, 0.6), box(-2.5, 4.0, 0.0, 4.6)), goal=(-0.5, 6.0))
    img, view = draw_steering_map(
        96, 96, (0.0, 3.0), 9.0, scene=sc, path=plan_path(sc, (0, 0), sc.goal)[1].points, position=(0, 0), heading=0.0
    )
    px = lambda p: tuple(int(v[0]) for v in view.to_pixels([p]))[::-1]  # noqa: E731  (row, column)
    assert (img[px((0.5, 2.5))] == OBSTACLE_C).all() and (img[px((-1.0, 4.3))] == OBSTACLE_C).all()
    assert (img[px((0.5, 2.5 - 0.75))] == HALO_C).all()  # within the radius of the circle
    assert (img[px((-0.5, 6.0))] == GOAL_C).all()
    path = ROOT / "tests" / "snapshots" / "steering_scene_map.png"
    if os.environ.get("AVATAR_UPDATE_SNAPSHOTS") or not path.exists():
        Image.fromarray(img).resize((384, 384), Image.NEAREST).save(path)
    want = np.asarray(Image.open(path).convert("RGB"))[::4, ::4]
    np.testing.assert_array_equal(want, img)


def test_steering_screen_places_an_obstacle_and_the_walk_goes_around_it(walk_run_db, tmp_path):
    import asyncio

    from pilot_support import until

    from tui.app import AvatarApp
    from tui.clock import ManualClock

    database, _ = walk_run_db
    clock = ManualClock()

    async def run():
        app = AvatarApp(SAMPLE_ARCHIVE, start_daemon=False, default_database=False, renderer="sketch", clock=clock)
        async with app.run_test(size=(130, 40)) as pilot:
            app.session.database = database
            await pilot.press("g")
            screen = app.screen
            assert await until(pilot, lambda: screen.controller is not None), screen.note

            def play(seconds):
                for _ in range(int(round(seconds * 30))):
                    clock.advance(1 / 30)
                    screen.tick()

            c = screen.controller
            start = c.position.copy()
            ahead = np.array([np.sin(c.heading), np.cos(c.heading)])
            themap = screen.query_one("#steer-map")

            async def click(point, button=1):
                await pilot.pause()
                x, y = themap.view.to_pixels([point])
                await pilot.click("#steer-map", offset=(int(x[0]), int(y[0]) // 2), button=button)

            await pilot.press("o")  # scene mode: the cursor 2.5 m ahead
            assert screen.scene_mode
            await click(start + 2.5 * ahead)  # a click on empty ground places a circle of 0.6 m
            assert len(screen.scene.obstacles) == 1 and screen.scene.obstacles[0].kind == "circle"
            obstacle = np.array(screen.scene.obstacles[0].values[:2])
            assert np.linalg.norm(obstacle - (start + 2.5 * ahead)) < 0.3
            await pilot.press("t", "enter")  # Enter places a box at the cursor (where the click was)
            assert screen.shape == "box" and len(screen.scene.obstacles) == 2
            await click(screen.cursor)  # a click on an obstacle removes it (the one placed last)
            assert len(screen.scene.obstacles) == 1 and screen.scene.obstacles[0].kind == "circle"
            # a right click behind it sets the goal and walks there
            await click(start + 5.5 * ahead, button=3)
            assert screen.navigator is not None, screen.note
            goal = np.array(screen.scene.goal)
            assert np.linalg.norm(goal - (start + 5.5 * ahead)) < 0.3
            straight = clearance(screen.scene, start + np.linspace(0, 1, 50)[:, None] * (goal - start))[0]
            assert straight.min() < 0  # the straight way runs through the obstacle
            play(1.0)
            # a small circle dropped on the way ahead while it walks: it plans again from where it is
            before = screen.navigator
            await pilot.press("left_square_bracket", "left_square_bracket", "t")
            assert screen.shape == "circle"
            screen.cursor = path_point_at(before.path, c.path_progress + 1.6)
            await pilot.press("enter")
            assert len(screen.scene.obstacles) == 2 and screen.navigator is not before
            assert clearance(screen.scene, screen.navigator.path.points)[0].min() >= RADIUS
            for _ in range(24):
                play(0.5)
                if screen.navigator is None:
                    break
            assert "goal reached" in screen.note, screen.note
            assert np.linalg.norm(c.position - goal) <= 0.5
            d = clearance(screen.scene, np.array(screen.trail))[0]
            assert d.min() >= RADIUS, d.min()  # it went around
            text = screen.query_one("#steer-state").render().plain
            assert "scene: 2 obstacles" in text and "goal reached" in text
            # saved, removed, loaded back: it walks to the file's goal again
            saved = screen.scene
            await pilot.press("ctrl+s")
            await pilot.pause()
            app.screen.query_one("#answer").value = str(tmp_path / "scene.json")
            await pilot.press("enter")
            assert await until(pilot, lambda: (tmp_path / "scene.json").exists())
            assert load_scene(tmp_path / "scene.json") == saved
            for point in (obstacle, screen.scene.obstacles[1].values[:2]):
                screen.cursor = np.array(point)
                await pilot.press("x")
            assert screen.scene.obstacles == ()
            await pilot.press("ctrl+o")
            await pilot.pause()
            app.screen.query_one("#answer").value = str(tmp_path / "scene.json")
            await pilot.press("enter")
            assert await until(pilot, lambda: screen.scene == saved)
            assert "loaded" in screen.note

    asyncio.run(run())
