"""Labels, bridges, scripts and distinct choices on the whole sample archive (issue 25's figures).

One database of every clip of archive/ at the default settings, as `avatar db create` (and the
TUI's default database) builds it, bridges included. Printed:

- per label: frames, frames in the graph and the share, before and after the bridges;
- the bridges: count, and their blended cuts' velocity-jump p99 against the clips' natural p99
  (engine.synthesis.bridges.bridge_quality; the experiments' measure of a cut);
- `--script "walk 4, run 3, jump, walk 3"` over 5 seeds: the share of output frames outside
  blend windows that carry the label asked for at their time (from the provenance rows), the
  largest cut's velocity jump against the natural p99, and whether a second run of the same
  seed gives the same motion; the time of each;
- choices shown every 0.5 s of a 60 s walk: the mean number of distinct (labels, root
  direction) groups among the 4 shown, today's ranking (by weight) against the distinct one.

    .venv/bin/python bench/labels.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import engine  # noqa: E402
from engine.graph import database  # noqa: E402
from engine.synthesis import bridges, provenance, script, walk  # noqa: E402

SCRIPT = "walk 4, run 3, jump, walk 3"


def groups_shown(db, seconds: float, distinct: bool, seed: int = 5) -> list[int]:
    starts = np.flatnonzero(db.label_mask("walk") & db.graph.alive)
    w = walk.Walker(db, seed=seed, start=int(starts[seed % len(starts)]))
    out = []
    for _ in range(int(seconds * 2)):
        groups = set()
        for c in w.choices(4, distinct=distinct):
            path = np.concatenate(([c.source], c.path))
            ground = np.concatenate(([w.position], c.root_path[:, [0, 2]]))
            groups.add(walk.choice_group(db, path, ground, w.facing))
        out.append(len(groups))
        for _ in range(int(db.settings.fps / 2)):
            w.step()
    return out


def main() -> None:
    files = sorted((ROOT / "archive").glob("*/*.bvh"))
    clips = [(str(p.relative_to(ROOT / "archive")), engine.load_bvh(p)) for p in files]
    t = time.perf_counter()
    plain = database.create_database(clips)
    t_build = time.perf_counter() - t
    t = time.perf_counter()
    db = bridges.connect(plain)
    t_bridges = time.perf_counter() - t
    fps = db.settings.fps
    print(f"{db.num_clips} clips, {db.num_frames} frames; built in {t_build:.1f} s, bridges found in {t_bridges:.2f} s")
    before, after = database.label_summary(plain), database.label_summary(db)
    print("label        frames  in graph before  after   (>= 2 s of frames: goal >= 80%)")
    for name, a in after.items():
        b = before[name]
        goal = "" if a["frames"] < 2 * fps else ("  ok" if a["frames_in_graph"] >= 0.8 * a["frames"] else "  NOT MET")
        print(
            f"  {name:<11} {a['frames']:>6}  {b['frames_in_graph'] / b['frames']:>14.0%}  "
            f"{a['frames_in_graph'] / a['frames']:>5.0%}{goal}"
        )
    q = bridges.bridge_quality(db)
    print(
        f"bridges: {q['bridges']}; cut velocity jump p50 {q.get('cut_jump_p50', 0):.2f}, "
        f"p99 {q.get('cut_jump_p99', 0):.2f} rad/s; natural p99 {q['natural_velocity_jump_p99']:.2f}; "
        f"ratio {q.get('cut_p99_over_natural_p99') or 0:.2f}x (goal <= 1.5x)"
    )
    limit = q["natural_velocity_jump_p99"]
    print(f"script {SCRIPT!r}:")
    for seed in range(5):
        t = time.perf_counter()
        r = script.play_script(db, SCRIPT, seed)
        secs = time.perf_counter() - t
        rows = provenance.rows(db, r.path, walk.blend_window(db, r.path))
        outside = [row for row in rows if not row[4]]
        hit = np.mean([r.labels[r.want[row[0]]] in row[3].split(";") for row in outside])
        at, cut = walk.cut_jumps(db, r.path, r.motion)
        again = script.play_script(db, SCRIPT, seed)
        same = np.array_equal(again.path, r.path) and np.array_equal(again.motion.rotations, r.motion.rotations)
        print(
            f"  seed {seed}: {len(r.path)} frames, {len(at)} cuts; outside blends {hit:.1%} carry the label asked "
            f"(goal >= 90%); largest cut {cut.max() / limit:.2f}x the natural p99 (goal <= 1); "
            f"same motion again: {same}; {secs:.2f} s"
        )
    today = groups_shown(db, 60, False)
    distinct = groups_shown(db, 60, True)
    print(
        f"choices every 0.5 s of a 60 s walk: distinct (labels, direction) groups among the 4 shown, mean "
        f"{np.mean(today):.2f} by weight (today) against {np.mean(distinct):.2f} distinct first"
    )


if __name__ == "__main__":
    main()
