"""avatar synth DB --frames N --seed S -o OUT.bvh|.glb|.gltf|.fbx [--onto RIG.bvh]
[--steer T:H,... | --follow PATH.json] [--scene SCENE.json [--goal X,Z] [--radius R]]
[--script "walk 4, run 3, jump"] [--provenance OUT.csv] [--no-cleanup]"""

from __future__ import annotations

import os

import numpy as np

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
    p.add_argument(
        "-o",
        "--output",
        required=True,
        help="the file to write: OUT.bvh, OUT.glb or OUT.gltf (glTF 2.0), OUT.fbx (through Blender; docs/export.md)",
    )
    p.add_argument(
        "--onto", metavar="RIG.bvh", default=None, help="write the motion on this rig's skeleton (docs/onto.md)"
    )
    p.add_argument(
        "--publish",
        metavar="ARCHIVE",
        default=None,
        help="also keep a copy in ARCHIVE/.avatar/synth/, where `avatar serve ARCHIVE` lists and plays it",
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
    scene = p.add_argument_group("scenes (docs/steering.md): walk to a goal around obstacles")
    scene.add_argument(
        "--scene",
        metavar="SCENE.json",
        default=None,
        help="obstacles and a goal on the ground (with --follow: its obstacles)",
    )
    scene.add_argument(
        "--goal",
        metavar="X,Z",
        type=checked(validate.parse_point),
        default=None,
        help="the goal, metres (the scene's own otherwise)",
    )
    scene.add_argument(
        "--radius",
        type=value(validate.BODY_RADIUS),
        default=None,
        help="the body's radius kept from obstacles, m (0.3)",
    )
    p.add_argument(
        "--script",
        metavar='"LABEL SECONDS, ..."',
        default=None,
        help='play a timeline of labels, e.g. "walk 4, run 3, jump, walk 3" (a bare label: one occurrence); '
        "the length is the script's (docs/synthesis.md)",
    )
    p.add_argument(
        "--provenance",
        metavar="OUT.csv",
        default=None,
        help="write where every output frame comes from: frame, clip, clip_frame, labels, blend",
    )
    p.add_argument(
        "--no-cleanup",
        action="store_true",
        help="leave the feet as synthesized: no footskate cleanup (which pins planted feet; docs/footskate.md)",
    )
    p.set_defaults(run=run)


def save_motion(
    motion, output: str | os.PathLike[str], rig_path: str | None, name: str | None = None
) -> tuple[int, str]:
    """Write `motion` (maximal skeleton) to `output` in the format its name asks for (BVH,
    glTF, FBX: engine.export.formats), on the rig of `rig_path` when given; returns the joints
    written and what to add to the summary line. The rig's errors are BvhError/ConversionError."""
    import engine
    from engine.export.formats import save_motion as save_as

    if rig_path is None:
        save_as(motion, output, name=name)
        return motion.num_joints, ""
    from engine.retarget.rig import onto
    from engine.text import printable

    out, report = onto(motion, engine.load_bvh(rig_path))
    save_as(out, output, name=name, rig=report.rig)
    return out.num_joints, (
        f", on the rig {printable(str(rig_path))} ({report.rig.convention}: {len(report.rig.mapping)} of "
        f"{out.num_joints} joints driven, {len(report.kept)} at rest)"
    )


def _stem(output: str) -> str:
    """What a glTF or FBX file calls its motion: the output's own name, not the temporary one's."""
    return os.path.splitext(os.path.basename(output))[0] or "motion"


def check_publish(args) -> None:
    """--publish ARCHIVE: the archive exists and the output is a BVH (what the server plays)."""
    if args.publish is None:
        return
    from avatar.commands.archive import require_archive
    from avatar.errors import UsageError
    from engine import archive

    require_archive(args.publish)
    if not archive.is_synth_name(os.path.basename(args.output)):
        raise UsageError(
            f"--publish keeps BVH files: -o {args.output} must be a .bvh whose name does not start with '.'"
        )


def publish(output: str, archive_root: str | None) -> None:
    """A copy of `output` in ARCHIVE/.avatar/synth/ (written, read back, renamed), said in one line."""
    if archive_root is None:
        return
    import shutil
    from pathlib import Path

    from avatar.outputs import written
    from engine import archive
    from engine.text import printable

    folder = archive.synth_dir(archive_root)
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / os.path.basename(output)

    def same(tmp) -> None:
        if Path(tmp).read_bytes() != Path(output).read_bytes():
            raise ValueError("the copy differs from the file written")

    with written(target, same) as tmp:
        shutil.copyfile(output, tmp)
    print(f"published {printable(str(target))}: avatar serve {printable(archive_root)} lists and plays it")


def run(args) -> int:
    from avatar.errors import UsageError
    from avatar.outputs import check_outputs, written
    from engine.export.formats import check_can_write, check_written
    from engine.graph import avdb
    from engine.synthesis import walk as synthesis
    from engine.text import printable

    check_outputs(
        [("-o", args.output), ("--provenance", args.provenance)], [args.db, args.follow, args.onto, args.scene]
    )
    check_can_write(args.output)
    check_publish(args)
    db = avdb.load_database(args.db)
    if not db.graph.alive.any():
        raise UsageError(f"{args.db}: the database's graph is empty, nothing to walk (see avatar db info {args.db})")
    if args.scene is not None or args.goal is not None:
        return _run_scene(args, db)
    if args.radius is not None:
        raise UsageError("--radius is the body's radius among obstacles: give it with --scene or --goal")
    if args.steer or args.follow:
        return _run_steering(args, db)
    if args.script is not None:
        return _run_script(args, db)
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
    motion, feet = _clean(args, db, motion, path=path)
    with written(args.output, check_written(args.output, motion.num_frames)) as tmp:
        joints, say = save_motion(motion, tmp, args.onto, name=_stem(args.output))
    jumps = int((path[1:] != path[:-1] + 1).sum())
    print(f"wrote {printable(args.output)}: {len(path)} frames, {joints} joints, {jumps} transitions{feet}{say}")
    publish(args.output, args.publish)
    _write_provenance(args, db, path)
    return 0


def _clean(args, db, motion, path=None, run=None):
    """Footskate cleanup (engine.footskate, docs/footskate.md) unless --no-cleanup, on the maximal
    skeleton before --onto writes it on a rig: of a walk along database frames `path`, or of a
    steered `run`. Returns the motion and what to add to the summary line."""
    if args.no_cleanup:
        return motion, ""
    if run is not None:
        from engine.control.runs import clean_run

        motion, report = clean_run(run, db)
    else:
        from engine.footskate import clean_path

        motion, report = clean_path(db, path, motion)
    return motion, f", {report.phrase()}"


def _load_follow(args):
    from avatar.errors import UsageError
    from engine.control.paths import PathError, load_path

    try:
        follow = load_path(args.follow)
    except PathError as exc:
        raise PathError(
            f"--follow {exc}; a path file is a JSON list of [x, z] points in metres, e.g. [[0, 0], [2, 0], [2, 3]]"
        ) from None
    if follow.length <= 0:
        raise UsageError(f"--follow {args.follow}: a path needs at least two different points to walk along")
    return follow


def _run_scene(args, db) -> int:
    """--scene [--goal] [--follow]: engine.control.navigator (docs/steering.md, "Scenes")."""
    from avatar.errors import UsageError
    from avatar.outputs import written
    from engine.control.navigator import scene_run
    from engine.control.planner import DEFAULT_RADIUS
    from engine.control.scene import Scene, SceneError, load_scene
    from engine.export.formats import check_written
    from engine.text import printable

    if args.steer is not None:
        raise UsageError("--scene walks to a goal or along --follow; it does not take --steer")
    if args.follow is not None and args.goal is not None:
        raise UsageError("--goal and --follow: give one (a drawn path ends where it ends)")
    if args.script is not None or args.provenance is not None:
        raise UsageError("--scene walks to a goal around obstacles; --script and --provenance go without it")
    scene = Scene()
    if args.scene is not None:
        try:
            scene = load_scene(args.scene)
        except SceneError as exc:
            raise SceneError(f"--scene {exc}") from None
    follow = _load_follow(args) if args.follow is not None else None
    radius = DEFAULT_RADIUS if args.radius is None else args.radius
    where = printable(args.scene) if args.scene is not None else "--goal"
    try:
        walk, lines = scene_run(
            db,
            scene,
            frames=args.frames,
            goal=args.goal,
            follow=follow,
            radius=radius,
            speed=args.speed,
            seed=args.seed,
        )
    except SceneError as exc:
        raise SceneError(f"{where}: {exc}") from None
    run = walk.run
    motion, feet = _clean(args, db, run.motion, run=run)
    with written(args.output, check_written(args.output, motion.num_frames)) as tmp:
        _, say = save_motion(motion, tmp, args.onto, name=_stem(args.output))
    for line in lines:
        print(printable(line))
    print(f"wrote {printable(args.output)}: {motion.num_frames} frames, {run.jumps} transitions{feet}{say}")
    publish(args.output, args.publish)
    return 0


def _write_provenance(args, db, path, cuts=None) -> None:
    """--provenance: engine.synthesis.provenance's CSV of a path of database frames (cuts:
    the output frames a transition lands on, when the path does not show them: a steered run's)."""
    if not args.provenance:
        return
    from avatar.outputs import written
    from engine.synthesis import provenance
    from engine.synthesis.walk import blend_window
    from engine.text import printable

    window = blend_window(db, path, cuts)
    with written(args.provenance) as tmp:
        n = provenance.write_csv(db, path, window, tmp)
    print(f"wrote {printable(args.provenance)}: where each of the {n} frames comes from")


def _run_script(args, db) -> int:
    """--script: engine.synthesis.script (docs/synthesis.md)."""
    from avatar.outputs import written
    from engine.export.formats import check_written
    from engine.synthesis import script
    from engine.text import printable

    r = script.play_script(db, args.script, seed=args.seed)
    motion, feet = _clean(args, db, r.motion, path=r.path)
    with written(args.output, check_written(args.output, motion.num_frames)) as tmp:
        _, say = save_motion(motion, tmp, args.onto, name=_stem(args.output))
    jumps = int((r.path[1:] != r.path[:-1] + 1).sum())
    fps = db.settings.fps
    print(
        f"wrote {printable(args.output)}: {len(r.path)} frames ({len(r.path) / fps:.1f} s) of the script "
        f"{printable(args.script)}, {jumps} transitions{feet}{say}"
    )
    _write_provenance(args, db, r.path)
    publish(args.output, args.publish)
    return 0


def _run_steering(args, db) -> int:
    """--steer / --follow: engine.control.controller (docs/steering.md)."""
    from avatar.outputs import written
    from engine.control.runs import scripted_run
    from engine.export.formats import check_written
    from engine.text import printable

    follow = _load_follow(args) if args.follow is not None else None
    run, lines = scripted_run(
        db, steer=args.steer, follow=follow, frames=args.frames, seed=args.seed, speed=args.speed, script=args.script
    )
    motion, feet = _clean(args, db, run.motion, run=run)
    with written(args.output, check_written(args.output, motion.num_frames)) as tmp:
        _, say = save_motion(motion, tmp, args.onto, name=_stem(args.output))
    for line in lines:
        print(printable(line))
    print(f"wrote {printable(args.output)}: {motion.num_frames} frames, {run.jumps} transitions{feet}{say}")
    publish(args.output, args.publish)
    if args.provenance:
        from engine.control.matching import matching_database_for
        from engine.control.runs import matching_db_frames

        path = matching_db_frames(db, matching_database_for(db))[run.frames]
        _write_provenance(args, db, path, cuts=np.flatnonzero(run.frames[1:] != run.frames[:-1] + 1) + 1)
    return 0
