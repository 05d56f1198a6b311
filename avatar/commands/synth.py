"""avatar synth DB --frames N --seed S -o OUT.bvh [--onto RIG.bvh] [--steer T:H,... | --follow PATH.json]
[--no-cleanup]"""

from __future__ import annotations

import os

from avatar.options import checked, value
from engine import validate

MIN_DWELL = validate.Bound("the dwell", 0, 100_000, integer=True, unit="frames")


def _steer_spec(text: str) -> str:
    validate.parse_headings(text)  # checked now; the controller reads the text
    return text


def add_parser(sub) -> None:
    p = sub.add_parser("synth", help="synthesize motion: a seeded random walk on a database, written as BVH")
    p.add_argument("db", help="a .avdb motion database (the TUI's is ARCHIVE/.avatar/default.avdb)")
    p.add_argument("--frames", type=value(validate.SYNTH_FRAMES), default=300, help="frames to synthesize (300)")
    p.add_argument("--seed", type=value(validate.SEED), default=0, help="random seed (0)")
    p.add_argument(
        "--start", type=value(validate.FRAME_INDEX), default=None, help="database frame to start from (default: seeded)"
    )
    p.add_argument(
        "--min-dwell",
        type=value(MIN_DWELL),
        default=None,
        help="frames to follow a clip after a jump (default: the blend window)",
    )
    p.add_argument("-o", "--output", required=True, help="the BVH file to write")
    p.add_argument(
        "--onto", metavar="RIG.bvh", default=None, help="write the motion on this rig's skeleton (docs/onto.md)"
    )
    steer = p.add_mutually_exclusive_group()  # the steering controller instead of a random walk
    steer.add_argument(
        "--steer",
        metavar="T:H,...",
        type=checked(_steer_spec),
        help="from time T seconds hold heading H degrees, e.g. 0:0,4:90,8:-90",
    )
    steer.add_argument("--follow", metavar="PATH.json", help="walk along a JSON list of [x, z] points in metres")
    p.add_argument(
        "--speed",
        type=value(validate.SPEED),
        default=1.2,
        help="with --steer/--follow: walking speed asked, m/s (1.2)",
    )
    p.add_argument(
        "--no-cleanup",
        action="store_true",
        help="leave the feet as synthesized: no footskate cleanup (which pins planted feet; docs/footskate.md)",
    )
    p.set_defaults(run=run)


def check_bvh(frames: int):
    def check(path) -> None:
        import engine

        back = engine.load_bvh(path)
        if back.num_frames != frames:
            raise ValueError(f"read back {back.num_frames} frames")

    return check


def save_motion(motion, output: str | os.PathLike[str], rig_path: str | None) -> str:
    """Write `motion` (maximal skeleton) to `output`, on the rig of `rig_path` when given;
    returns what to add to the summary line. The rig's errors are BvhError/ConversionError."""
    import engine

    if rig_path is None:
        engine.save_bvh(motion, output)
        return ""
    from engine.retarget.rig import onto
    from engine.text import printable

    out, report = onto(motion, engine.load_bvh(rig_path))
    engine.save_bvh(out, output, keep_channels=True)
    return (
        f", on the rig {printable(str(rig_path))} ({report.rig.convention}: {len(report.rig.mapping)} of "
        f"{out.num_joints} joints driven, {len(report.kept)} at rest)"
    )


def run(args) -> int:
    from avatar.errors import UsageError
    from avatar.outputs import check_outputs, written
    from engine.graph import avdb
    from engine.synthesis import walk as synthesis
    from engine.text import printable

    check_outputs([("-o", args.output)], [args.db, args.follow, args.onto])
    db = avdb.load_database(args.db)
    if not db.graph.alive.any():
        raise UsageError(f"{args.db}: the database's graph is empty, nothing to walk (see avatar db info {args.db})")
    if args.steer or args.follow:
        return _run_steering(args, db)
    if args.start is not None:
        if args.start >= db.num_frames:
            raise UsageError(f"--start {args.start}: the database has frames 0 to {db.num_frames - 1}")
        if not db.graph.alive[args.start]:
            raise UsageError(
                f"--start {args.start}: that frame is not in the database's graph (a dead end); "
                "leave --start out for a seeded start, or see avatar db info"
            )
    path = synthesis.random_walk(db, args.frames, args.seed, args.start, args.min_dwell)
    motion = synthesis.render_path(db, path)
    feet = ""
    if not args.no_cleanup:  # on the maximal skeleton, before --onto writes it on a rig
        from engine.footskate import clean_path

        motion, report = clean_path(db, path, motion)
        feet = f", {report.phrase()}"
    with written(args.output, check_bvh(motion.num_frames)) as tmp:
        say = save_motion(motion, tmp, args.onto)
    jumps = int((path[1:] != path[:-1] + 1).sum())
    print(
        f"wrote {printable(args.output)}: {len(path)} frames, {motion.num_joints} joints, {jumps} transitions"
        f"{feet}{say}"
    )
    return 0


def _run_steering(args, db) -> int:
    """--steer / --follow: engine.control.controller (docs/steering.md)."""
    from avatar.errors import UsageError
    from avatar.outputs import written
    from engine.control.paths import PathError, load_path
    from engine.control.runs import scripted_run
    from engine.text import printable

    follow = None
    if args.follow is not None:
        try:
            follow = load_path(args.follow)
        except PathError as exc:
            raise PathError(
                f"--follow {exc}; a path file is a JSON list of [x, z] points in metres, e.g. [[0, 0], [2, 0], [2, 3]]"
            ) from None
        if follow.length <= 0:
            raise UsageError(f"--follow {args.follow}: a path needs at least two different points to walk along")
    run, lines = scripted_run(db, steer=args.steer, follow=follow, frames=args.frames, seed=args.seed, speed=args.speed)
    motion, feet = run.motion, ""
    if not args.no_cleanup:  # on the maximal skeleton, before --onto writes it on a rig
        from engine.control.runs import clean_run

        motion, report = clean_run(run, db)
        feet = f", {report.phrase()}"
    with written(args.output, check_bvh(motion.num_frames)) as tmp:
        say = save_motion(motion, tmp, args.onto)
    for line in lines:
        print(printable(line))
    print(f"wrote {printable(args.output)}: {motion.num_frames} frames, {run.jumps} transitions{feet}{say}")
    return 0
