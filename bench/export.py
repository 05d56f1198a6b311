"""glTF writing: engine.export.gltf.save_gltf on 10,000 frames, against BVH writing of the same motion.

One process, two motions of 10,000 frames: a seeded random walk (71 joints, 30 fps) through
a database of the sample archive's walks, as `avatar synth --frames 10000` makes it; and,
made differently, CMU's 01_01 (ASF/AMC in tests/data, 120 fps) converted to the maximal
skeleton and played forward and back until it is 10,000 frames long.

    glb    save_gltf(motion, "x.glb"): rest pose, inverse bind matrices, capsule mesh,
           one key per frame for the root translation and 71 rotations, binary container
    gltf   the same as JSON with the buffer embedded (base64)
    bvh    engine.save_bvh(motion, "x.bvh"): the baseline, the format avatar wrote until now
    floor  np.save of the same rotations and root (the bytes alone, no format)

Target (docs/benchmarks.md, "glTF export"): 10,000 frames written in at most 1 s (glb).
Runs alternate the writers so machine load hits all alike; medians and minima printed.
    python bench/export.py [--repeat N] [--frames N]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import engine  # noqa: E402
from engine.export.gltf import save_gltf  # noqa: E402
from engine.graph import create_database  # noqa: E402
from engine.synthesis import walk as synthesis  # noqa: E402

TARGET_SECONDS = 1.0


def synthesized(frames: int) -> engine.Motion:
    clips = [(p.stem, engine.load_bvh(p).slice(1, None)) for p in sorted((ROOT / "archive" / "walk").glob("*.bvh"))]
    db = create_database(clips)
    return synthesis.render_path(db, synthesis.random_walk(db, frames, 1))


def converted(frames: int) -> engine.Motion:
    from engine.motion import concatenate_frames

    amc = ROOT / "tests" / "data" / "corpus" / "cmu_asf_amc" / "01_01.amc"
    m = engine.to_maximal(engine.load_motion(amc))
    there_and_back = [m, m.slice(None, None, -1).replace(frame_time=m.frame_time)]
    return concatenate_frames(there_and_back * (frames // (2 * m.num_frames) + 1)).slice(0, frames)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--frames", type=int, default=10_000)
    args = ap.parse_args()
    met = True
    for label, make in (("synthesized walk", synthesized), ("converted CMU 01_01", converted)):
        met &= measure(label, make(args.frames), args.repeat)
    return 0 if met else 1


def measure(label: str, motion: engine.Motion, repeat: int) -> bool:
    print(f"== {label}: {motion.num_frames} frames, {motion.num_joints} joints, {motion.fps:g} fps")
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        writers = {
            "glb": lambda: save_gltf(motion, folder / "x.glb"),
            "gltf": lambda: save_gltf(motion, folder / "x.gltf"),
            "bvh": lambda: engine.save_bvh(motion, folder / "x.bvh"),
            "floor": lambda: np.save(folder / "x.npy", np.concatenate([motion.rotations.ravel(), motion.root.ravel()])),
        }
        writers["glb"]()  # imports pygltflib once, outside the timing
        times: dict[str, list[float]] = {k: [] for k in writers}
        for _ in range(repeat):
            for name, fn in writers.items():
                t0 = time.perf_counter()
                fn()
                times[name].append(time.perf_counter() - t0)
        sizes = {k: (folder / f"x.{'npy' if k == 'floor' else k}").stat().st_size for k in writers}
    med = {k: statistics.median(v) for k, v in times.items()}
    for k in writers:
        print(f"{k:6s} median {med[k] * 1000:8.1f} ms  min {min(times[k]) * 1000:8.1f} ms  {sizes[k] / 1e6:7.2f} MB")
    print(f"ratio glb / bvh   {med['glb'] / med['bvh']:.3f}")
    print(f"ratio glb / floor {med['glb'] / med['floor']:.2f}")
    per_10k = med["glb"] * 10_000 / motion.num_frames
    met = per_10k <= TARGET_SECONDS
    print(f"glb per 10,000 frames: {per_10k:.3f} s (target <= {TARGET_SECONDS:g} s): {'met' if met else 'NOT met'}")
    return met


if __name__ == "__main__":
    sys.exit(main())
