"""Footskate cleanup (engine.footskate): what it does to the feet, and what it costs.

The data: the sample archive's walks and runs (archive/walk, archive/run: 10 clips) as
`avatar db create` makes them (30 fps, the 71-joint maximal skeleton, default settings), and 10
seeds of 1,000-frame random walks on it, as `avatar synth` makes them.

Feet. A toe counts as planted while it is in its lowest 20% of heights over the motion
(engine.graph.contacts.planted_toe_speeds); the figure is the mean speed of a planted toe, over
the source clips (each clip its own motion) and over the walks, synthesized and cleaned. Also:
the largest change of a bone length, of a joint's local rotation above the hips, the knee bends
against the source clips' range, and the p99.9 of joint accelerations (every joint, every frame)
against the source clips'.

Cost. The baseline, measured in the same run, is synthesis itself: `random_walk` + `render_path`
(the blended, root-aligned, foot-held walk) of the same 1,000 frames; and the whole job of
`avatar synth` (load the .avdb, synthesize, write the BVH). Each figure is the best of several
rounds, interleaved, since the machine is shared. The same for a steered run (the controller,
`--steer`).

    .venv/bin/python bench/footskate.py [--rounds 15]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import engine  # noqa: E402
from engine import quat  # noqa: E402
from engine.control.runs import clean_run, scripted_run  # noqa: E402
from engine.footskate import clean_path, database_knee_range  # noqa: E402
from engine.footskate import legs as legs_mod  # noqa: E402
from engine.graph import database  # noqa: E402
from engine.graph.avdb import load_database, save_database  # noqa: E402
from engine.graph.contacts import foot_joints, planted_toe_speeds  # noqa: E402
from engine.synthesis import walk as synthesis  # noqa: E402

SEEDS = range(10)
FRAMES = 1000


def sample_database():
    files = sorted((ROOT / "archive" / "walk").glob("*.bvh")) + sorted((ROOT / "archive" / "run").glob("*.bvh"))
    return database.create_database([(f.name, engine.load_bvh(f)) for f in files])


def accelerations(motions) -> np.ndarray:
    return np.concatenate(
        [(np.linalg.norm(np.diff(m.positions(), 2, axis=0), axis=-1) / m.frame_time**2).ravel() for m in motions]
    )


def feet(db) -> None:
    toes = [t for _, t in foot_joints(db.names)]
    sources = [
        db.skeleton_motion(db.rotations[a:b], db.root[a:b]) for a, b in zip(db.starts[:-1], db.starts[1:], strict=True)
    ]
    walks = []
    for seed in SEEDS:
        path = synthesis.random_walk(db, FRAMES, seed)
        raw = synthesis.render_path(db, path)
        walks.append((raw, clean_path(db, path, raw)[0]))

    def speed(motions):
        return float(np.concatenate([planted_toe_speeds(m.positions(), toes, db.frame_time) for m in motions]).mean())

    src, raw, out = speed(sources), speed([r for r, _ in walks]), speed([c for _, c in walks])
    print(f"database: {db.num_clips} clips, {db.num_frames} frames at {db.settings.fps:g} fps, {len(db.names)} joints")
    print(f"planted-toe speed, m/s: source clips {src:.3f}; synthesized {raw:.3f} ({raw / src:.2f}x);")
    print(f"  cleaned {out:.3f} ({out / src:.2f}x the sources', target <= 0.5x)")
    legs = legs_mod.legs_of(db.names, db.parents)
    leg_joints = {j for leg in legs for j in (leg.hip, leg.knee, leg.ankle)}
    rest = [j for j in range(len(db.names)) if j not in leg_joints]
    bone = angle = 0.0
    lo, hi = np.inf, -np.inf
    for r, c in walks:
        p = c.positions()
        lengths = np.linalg.norm(p[:, 1:] - p[:, c.parents[1:]], axis=-1)
        bone = max(bone, float(np.abs(lengths - np.linalg.norm(c.offsets[1:], axis=-1)).max()))
        angle = max(angle, float(np.degrees(quat.angle_between(r.rotations[:, rest], c.rotations[:, rest])).max()))
        k = np.degrees(legs_mod.knee_angles(legs, c.rotations, c.offsets))
        lo, hi = min(lo, float(k.min())), max(hi, float(k.max()))
    kr = np.degrees(database_knee_range(db))
    print(f"largest bone length change {bone:.1e} m; largest rotation change above the hips {angle:.1e} deg")
    print(
        f"knee bends {lo:.4f}-{hi:.1f} deg; the source clips' {kr[:, 0].min():.4f}-{kr[:, 1].max():.1f} deg "
        f"(per leg {', '.join(f'{a:.4f}-{b:.1f}' for a, b in kr)})"
    )
    a_src = float(np.percentile(accelerations(sources), 99.9))
    a_raw = float(np.percentile(accelerations([r for r, _ in walks]), 99.9))
    a_out = float(np.percentile(accelerations([c for _, c in walks]), 99.9))
    print(
        f"p99.9 acceleration, m/s^2: source clips {a_src:.1f}; synthesized {a_raw:.1f} ({a_raw / a_src:.2f}x); "
        f"cleaned {a_out:.1f} ({a_out / a_src:.2f}x, target <= 1.0x)"
    )


def best(fn, rounds: int) -> float:
    times = []
    for _ in range(rounds):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def cost(db, rounds: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        avdb, bvh = os.path.join(tmp, "w.avdb"), os.path.join(tmp, "s.bvh")
        save_database(db, avdb)
        path = synthesis.random_walk(db, FRAMES, 1)
        raw = synthesis.render_path(db, path)
        clean_path(db, path, raw)  # warm: the knee range, the skeleton's legs

        def command():
            d = load_database(avdb)
            p = synthesis.random_walk(d, FRAMES, 1)
            engine.save_bvh(synthesis.render_path(d, p), bvh)

        t_syn = t_cln = t_cmd = np.inf
        for _ in range(3):  # interleaved, so a busy spell hits all three
            t_syn = min(t_syn, best(lambda: synthesis.render_path(db, synthesis.random_walk(db, FRAMES, 1)), rounds))
            t_cln = min(t_cln, best(lambda: clean_path(db, path, raw), rounds))
            t_cmd = min(t_cmd, best(command, max(2, rounds // 5)))
    print(f"cost, {FRAMES:,}-frame random walk (best of {3 * rounds} rounds, load average {os.getloadavg()[0]:.1f}):")
    print(f"  synthesis (random_walk + render_path) {1e3 * t_syn:.1f} ms; cleanup {1e3 * t_cln:.1f} ms")
    print(f"  cleanup / synthesis = {t_cln / t_syn:.2f} (target <= 0.10)")
    print(f"  `avatar synth`'s whole job (load .avdb, synthesize, write BVH) {1e3 * t_cmd:.0f} ms;")
    print(f"  cleanup / that = {t_cln / t_cmd:.3f}")
    run, _ = scripted_run(db, steer="0:0,4:90", frames=FRAMES, seed=1)
    clean_run(run, db)
    t_run = best(lambda: scripted_run(db, steer="0:0,4:90", frames=FRAMES, seed=1), 2)
    t_rcl = best(lambda: clean_run(run, db), rounds)
    print(
        f"  steered run (--steer) {1e3 * t_run:.0f} ms; its cleanup {1e3 * t_rcl:.1f} ms; "
        f"cleanup / steering = {t_rcl / t_run:.3f}"
    )
    for frames in (10_000, 50_000):
        p = synthesis.random_walk(db, frames, 2)
        m = synthesis.render_path(db, p)
        ts = best(lambda: synthesis.render_path(db, synthesis.random_walk(db, frames, 2)), 3)
        tc = best(lambda: clean_path(db, p, m), 3)
        print(f"  {frames:,} frames: synthesis {1e3 * ts:.0f} ms, cleanup {1e3 * tc:.0f} ms, ratio {tc / ts:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=15)
    args = ap.parse_args()
    db = sample_database()
    feet(db)
    cost(db, args.rounds)


if __name__ == "__main__":
    main()
