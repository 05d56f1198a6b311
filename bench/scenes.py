"""Scenes: 50 seeded random scenes walked on the sample's walks and runs, the planner's re-plan
time, and a 600-frame scene synthesis against a plain --follow of the same path.

- The database: the sample archive's walk/ and run/ clips at 30 fps (engine.graph.database's
  defaults, what `avatar db create --fps 30` makes), as the steering matching database.
- Scenes: engine.control.scene.random_scene with numpy's default_rng(SEED): a goal 5-9 m away
  in a random direction, 3-8 circles (r 0.25-0.9 m) and boxes (sides 0.3-2 m) scattered across
  the way, none within 0.8 m of the origin or the goal; a scene with no way through for the
  body is drawn again (counted). Each is walked for 450 frames (15 s), radius 0.3 m.
- Measured on the root (the hips' ground track of the motion made): frames nearer than the
  radius to an obstacle, the nearest it came, the distance from the goal at the end, and the
  root path's length up to where it came nearest the goal over the shortest collision-free
  path (engine.control.planner.shortest_length: a lower bound, so the ratio is an upper bound).
- Re-plan: Planner.plan (wall and this thread's CPU time: the machine is shared) from 40
  points near each scene's route (the start moved up to 0.5 m off it) to the goal; baseline
  in the same run: building the planner anew and planning (what a re-plan would cost without
  the kept visibility graph).
- Synthesis: 600 frames of `scene_run` (plan, navigate, re-plan) against `scripted_run`'s
  plain follow of the same planned path, same database object, best of 3 each; then the same
  two through `avatar synth --scene` / `--follow` end to end (a saved .avdb), best of 3.

Usage: .venv/bin/python bench/scenes.py [--scenes 50] [--seed 28] [--figure docs/img/scene_walks.png]
(--figure: a top view of two walks, the first scene to its goal and a drawn path through
obstacles, for docs/steering.md)
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import engine  # noqa: E402
from engine.control.matching import matching_database_for  # noqa: E402
from engine.control.navigator import scene_run  # noqa: E402
from engine.control.planner import NoWayThrough, Planner, plan_path, shortest_length  # noqa: E402
from engine.control.runs import scripted_run  # noqa: E402
from engine.control.scene import random_scene  # noqa: E402
from engine.graph.database import Settings, create_database  # noqa: E402

RADIUS = 0.3


def database():
    """(the motion database, its steering matching database)."""
    paths = sorted((ROOT / "archive" / "walk").glob("*.bvh")) + sorted((ROOT / "archive" / "run").glob("*.bvh"))
    db = create_database([(p.stem, engine.load_bvh(p)) for p in paths], Settings(fps=30))
    return db, matching_database_for(db)


def scenes(n: int, seed: int):
    rng = np.random.default_rng(seed)
    out, redrawn = [], 0
    while len(out) < n:
        sc = random_scene(rng)
        try:
            out.append((sc, shortest_length(sc, (0.0, 0.0), sc.goal, RADIUS)))
        except NoWayThrough:
            redrawn += 1
    return out, redrawn


def figure(db, scene, path: str) -> None:
    """Two walks seen from above: `scene` to its goal, and a straight drawn path through obstacles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, FancyBboxPatch, Rectangle

    from engine.control.paths import path_from_points
    from engine.control.scene import Scene, box, circle

    drawn = path_from_points([[0, 0], [0, 8]])
    second = Scene((circle(0.2, 2.6, 0.7), box(-1.6, 5.0, 1.2, 5.6)))
    fig, axes = plt.subplots(1, 2, figsize=(10, 5.6))
    for ax, sc, follow, title in (
        (axes[0], scene, None, "--scene: to the goal around 3-8 obstacles"),
        (axes[1], second, drawn, "--follow a straight line --scene: around what it crosses"),
    ):
        w, _ = scene_run(db, sc, frames=450, follow=follow, radius=RADIUS, seed=0)
        for ob in sc.obstacles:
            v = ob.values
            if ob.kind == "circle":
                ax.add_patch(Circle(v[:2], v[2], color="#96603c"))
                ax.add_patch(Circle(v[:2], v[2] + RADIUS, fill=False, ls="--", color="#96603c", lw=0.8))
            else:
                ax.add_patch(Rectangle(v[:2], v[2] - v[0], v[3] - v[1], color="#96603c"))
                ax.add_patch(
                    FancyBboxPatch(
                        v[:2], v[2] - v[0], v[3] - v[1], boxstyle=f"round,pad={RADIUS}", fill=False, ls="--",
                        color="#96603c", lw=0.8,
                    )
                )  # fmt: skip
        if follow is not None:
            ax.plot(*follow.points.T, ":", color="0.5", label="path drawn")
        ax.plot(*w.route.points.T, color="#3a9a50", lw=1.5, label="planned (radius + margin)")
        ax.plot(*w.root.T, color="#1f3b73", lw=1.0, label="root walked")
        ax.plot(*w.route.points[-1], "*", color="#d0309a", ms=14, label="goal")
        ax.set_title(
            f"{title}\nnearest {w.min_clearance:.2f} m (radius {RADIUS}), goal {w.goal_distance:.2f} m", fontsize=9
        )
        ax.set_aspect("equal")
        ax.invert_xaxis()  # +X to the left, as the TUI's map (forward up)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("z (m)")
        ax.grid(alpha=0.3)
    fig.legend(*axes[1].get_legend_handles_labels(), loc="lower center", ncol=4, fontsize=9)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    fig.savefig(path, dpi=100)
    print(f"wrote {path}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", type=int, default=50)
    ap.add_argument("--seed", type=int, default=28)
    ap.add_argument("--frames", type=int, default=450)
    ap.add_argument("--figure", default=None)
    args = ap.parse_args()
    raw, db = database()
    todo, redrawn = scenes(args.scenes, args.seed)
    if args.figure:
        figure(db, todo[0][0], args.figure)
    print(f"{len(todo)} scenes (seed {args.seed}; {redrawn} drawn again: no way through), {args.frames} frames each")
    rows = []
    t0 = time.perf_counter()
    for k, (sc, ref) in enumerate(todo):
        w, _ = scene_run(db, sc, frames=args.frames, radius=RADIUS, seed=k)
        rows.append((len(sc.obstacles), w.collisions, w.min_clearance, w.goal_distance, w.walked / ref, w.replans))
        print(
            f"  scene {k:2d}: {len(sc.obstacles)} obstacles, nearest {w.min_clearance:.3f} m, {w.collisions} frames "
            f"< radius, goal {w.goal_distance:.2f} m at the end, walked / shortest {w.walked / ref:.3f}, "
            f"{w.replans} re-plans",
            flush=True,
        )
    r = np.array(rows)
    print(f"walked {len(todo)} scenes in {time.perf_counter() - t0:.1f} s")
    print(
        f"collisions: {int((r[:, 1] > 0).sum())} scenes ({int(r[:, 1].sum())} frames); nearest approach "
        f"{r[:, 2].min():.3f} m (radius {RADIUS}); median {np.median(r[:, 2]):.3f} m"
    )
    print(
        f"goal within 0.5 m at the end: {int((r[:, 3] <= 0.5).sum())} of {len(r)} "
        f"({100 * (r[:, 3] <= 0.5).mean():.0f}%);"
        f" distance median {np.median(r[:, 3]):.2f} m, max {r[:, 3].max():.2f} m"
    )
    print(
        f"walked / shortest collision-free: max {r[:, 4].max():.3f}, median {np.median(r[:, 4]):.3f}, "
        f"mean {r[:, 4].mean():.3f}; re-plans {int(r[:, 5].sum())} in all"
    )

    # ---- re-plan time -------------------------------------------------------------------
    rng = np.random.default_rng(1)
    times, cpu, rebuild, builds = [], [], [], []
    for sc, _ in todo:
        t = time.perf_counter()
        planner, route = plan_path(sc, (0.0, 0.0), sc.goal, RADIUS)
        builds.append(time.perf_counter() - t)
        for _ in range(40):
            p = route.points[0] + (route.points[-1] - route.points[0]) * rng.uniform(0.05, 0.9)
            start = p + rng.uniform(-0.5, 0.5, 2)
            try:
                t, c = time.perf_counter(), time.thread_time()
                planner.plan(start, sc.goal)
                times.append(time.perf_counter() - t)
                cpu.append(time.thread_time() - c)
            except NoWayThrough:
                continue
        for _ in range(3):
            t = time.perf_counter()
            try:
                Planner(sc, RADIUS, planner.margin).plan(route.points[0] + 0.1, sc.goal)
            except NoWayThrough:
                pass
            rebuild.append(time.perf_counter() - t)
    tm, tc = 1e3 * np.array(times), 1e3 * np.array(cpu)
    rb = 1e3 * np.median(rebuild)
    print(
        f"re-plan (kept graph): {len(tm)} plans, wall median {np.median(tm):.3f} ms, "
        f"p99 {np.percentile(tm, 99):.3f} ms, "
        f"max {tm.max():.3f} ms; this thread's CPU median {np.median(tc):.3f} ms, p99 {np.percentile(tc, 99):.3f} ms, "
        f"max {tc.max():.3f} ms (target <= 5 ms); baseline, planner rebuilt each time: median {rb:.2f} ms "
        f"({rb / np.median(tm):.1f}x); first plan of a scene with its graph: median {1e3 * np.median(builds):.2f} ms"
    )

    # ---- a 600-frame scene synthesis against a plain --follow -----------------------------
    sc = todo[0][0]
    _, route = plan_path(sc, (0.0, 0.0), sc.goal, RADIUS)
    scene_t, follow_t = [], []
    for _ in range(3):
        t = time.perf_counter()
        scene_run(db, sc, frames=600, radius=RADIUS, seed=0)
        scene_t.append(time.perf_counter() - t)
        t = time.perf_counter()
        scripted_run(db, follow=route, frames=600, seed=0)
        follow_t.append(time.perf_counter() - t)
    a, b = min(scene_t), min(follow_t)
    print(
        f"600 frames in process: scene synthesis {a:.3f} s, plain follow of its path {b:.3f} s: "
        f"{a / b:.2f}x (target <= 2x)"
    )
    cli(raw, sc, route)


def cli(raw, scene, route) -> None:
    """The same through the command line, end to end (start-up, loading, imports, writing)."""
    import json
    import subprocess
    import tempfile

    from engine.control.scene import save_scene
    from engine.graph import avdb

    with tempfile.TemporaryDirectory() as tmp:
        db_path, scene_path, path_path = f"{tmp}/wr.avdb", f"{tmp}/scene.json", f"{tmp}/path.json"
        avdb.save_database(raw, db_path)
        save_scene(scene, scene_path)
        with open(path_path, "w") as fh:
            json.dump(route.points.tolist(), fh)
        common = [sys.executable, "-m", "avatar", "synth", db_path, "--frames", "600", "-o", f"{tmp}/out.bvh"]
        times: dict[str, list[float]] = {"scene": [], "follow": []}
        for _ in range(3):
            for name, extra in (("scene", ["--scene", scene_path]), ("follow", ["--follow", path_path])):
                t = time.perf_counter()
                subprocess.run(common + extra, cwd=ROOT, check=True, capture_output=True)
                times[name].append(time.perf_counter() - t)
    a, b = min(times["scene"]), min(times["follow"])
    print(
        f"600 frames, avatar synth end to end: --scene {a:.3f} s, --follow of the same path {b:.3f} s: "
        f"{a / b:.2f}x (target <= 2x)"
    )


if __name__ == "__main__":
    main()
