"""avatar db create DB.avdb --base FILE... | db add DB FILE... | db info DB [--json]"""

from __future__ import annotations

import json
import os
import sys

from avatar.clips import add_strict_option
from avatar.options import value
from avatar.progress import add_quiet_option
from engine import validate


def add_parser(sub) -> None:
    p = sub.add_parser("db", help="motion databases: create, add clips, info")
    dsub = p.add_subparsers(dest="db_command", metavar="COMMAND")
    c = dsub.add_parser("create", help="a new database from a base motion")
    c.add_argument("db", help="the .avdb file to write")
    c.add_argument("--base", nargs="+", required=True, metavar="FILE", help="BVH file(s) of the base motion")
    c.add_argument("--fps", type=value(validate.FPS), default=30.0, help="frame rate the clips are resampled to (30)")
    c.add_argument(
        "--metric",
        choices=("points", "rotations"),
        default="points",
        help="frame distance: joint positions in the root's facing frame (points) or joint angles (rotations)",
    )
    c.add_argument(
        "--joints",
        choices=("body", "locomotion", "legs", "lee"),
        default=None,
        help="joint weight preset (points: body, rotations: lee); --weight overrides single joints",
    )
    c.add_argument(
        "--window",
        type=value(validate.WINDOW),
        default=1 / 30,
        help="points: seconds of motion either side of a frame compared (1/30)",
    )
    c.add_argument(
        "--sigma",
        type=value(validate.SIGMA),
        default=0.0,
        help="P = exp(-D / sigma); 0: sigma-factor x 0.04 m^2 (points) or x the mean distance (rotations)",  # noqa: E501
    )
    c.add_argument(
        "--sigma-factor",
        type=value(validate.SIGMA_FACTOR),
        default=0.1,
        help="sigma as a multiple of its scale (0.1)",
    )
    c.add_argument(
        "--threshold", type=value(validate.THRESHOLD), default=0.3, help="keep jumps with P above this (0.3)"
    )
    c.add_argument(
        "--nu", type=value(validate.NU), default=0.1, help="rotations: weight of joint velocities against angles (0.1)"
    )
    c.add_argument(
        "--root-weight",
        type=value(validate.ROOT_WEIGHT),
        default=0.0,
        help="weight of facing-invariant root motion (0: left out)",
    )
    c.add_argument(
        "--min-jump",
        type=value(validate.MIN_JUMP),
        default=0.2,
        help="seconds: no jumps this close to the natural successor (0.2)",
    )
    c.add_argument(
        "--max-per-frame",
        type=value(validate.MAX_PER_FRAME),
        default=-1,
        help="keep at most this many jumps per frame (0: all; default: all below 50,000 frames, 8 from there)",
    )
    c.add_argument(
        "--candidates",
        choices=("exact", "ann", "auto"),
        default="auto",
        help="how transitions are found: every pair (exact), each frame against the frames near it (ann), "
        "or ann from 50,000 frames on (auto, the default); docs/scaling.md",
    )
    c.add_argument(
        "--scheduler",
        metavar="tcp://HOST:8786",
        default=None,
        help="run the exact build on this Dask scheduler (default: $DASK_SCHEDULER_ADDRESS, else locally)",
    )
    c.add_argument(
        "--seed", type=value(validate.SEED), default=0, help="seed of the ANN index (deterministic for a seed)"
    )
    c.add_argument("--prune", choices=("scc", "future_cost"), default="scc", help="dead-end rule (scc)")
    c.add_argument(
        "--weight",
        action="append",
        default=[],
        metavar="JOINT=W",
        help="joint weight override, by the maximal skeleton's joint name (repeatable)",
    )
    c.add_argument("--no-clean", action="store_true", help="keep outlier frames (e.g. a leading T-pose)")
    add_strict_option(c)
    add_quiet_option(c)
    c.set_defaults(run=run_create)
    a = dsub.add_parser("add", help="add clips to a database (only the new distances are computed)")
    a.add_argument("db")
    a.add_argument("files", nargs="+", metavar="FILE")
    add_strict_option(a)
    add_quiet_option(a)
    a.set_defaults(run=run_add)
    i = dsub.add_parser("info", help="clips, frames, transitions after each pruning rule, quality")
    i.add_argument("db")
    i.add_argument("--json", action="store_true", help="machine-readable output")
    i.add_argument("--no-quality", action="store_true", help="skip the quality measurements (a random walk)")
    i.add_argument(
        "--transitions",
        metavar="OUT.csv",
        default=None,
        help="write the final jumps as CSV: source frame, target frame, distance, source and target clip",
    )
    i.set_defaults(run=run_info)
    p.set_defaults(run=lambda args: p.print_help() or 2)


def _labels(files) -> dict:
    """The sidecar label ranges (NAME.labels.csv beside NAME.bvh) of each file that has one."""
    from engine import labels

    out = {str(f): labels.clip_ranges(f) for f in files}
    return {k: v for k, v in out.items() if v}


def _weights(items) -> dict[str, float]:
    """--weight JOINT=W, by the names of the skeleton a database holds (the maximal one)."""
    from avatar.errors import UsageError
    from engine.retarget.skeleton import load_skeleton

    try:
        return validate.parse_weights(items, load_skeleton("human").names)
    except validate.InvalidValue as exc:
        raise UsageError(f"--weight: {exc}") from None


def check_database(path) -> None:
    """For avatar.outputs.written: the file loads back as a database."""
    from engine.graph import avdb

    avdb.load_database(path)


def run_create(args) -> int:
    from avatar.clips import build_from, read_clips
    from avatar.outputs import check_outputs, written
    from avatar.progress import progress_bar
    from engine.graph import avdb, database
    from engine.synthesis import bridges

    weights = _weights(args.weight)
    check_outputs([("the database", args.db)], args.base)
    s = database.Settings(
        fps=args.fps,
        sigma=args.sigma,
        sigma_factor=args.sigma_factor,
        threshold=args.threshold,
        nu=args.nu,
        root_weight=args.root_weight,
        min_jump=args.min_jump,
        max_per_frame=args.max_per_frame,
        prune=args.prune,
        weights=tuple(weights.items()),
        clean=not args.no_clean,
        metric=args.metric,
        joints=args.joints or "",
        window=args.window,
    )
    from engine.graph.cluster import scheduler_address

    scheduler = scheduler_address(args.scheduler)
    method = "exact" if scheduler and args.candidates == "auto" else args.candidates
    read = read_clips("avatar db create", args.base, args.strict)
    notes: list[str] = []
    copies: dict[int, str] = {}

    def build(left):
        with progress_bar(f"building {os.path.basename(args.db)}", quiet=args.quiet) as bar:
            db = database.create_database(
                read.clips,
                s,
                progress=bar,
                method=method,
                scheduler=scheduler,
                seed=args.seed,
                labels=_labels([f for f, _ in read.clips]),
                left_out=left,
                notes=notes,
                duplicates=copies,
            )
            return bridges.connect(db)

    db, clips = build_from("avatar db create", read, args.strict, build)
    with written(args.db, check_database) as tmp:
        avdb.save_database(db, tmp)
    clips = _taken(read.clips, clips, copies)
    what = f"created with {len(clips)} {'file' if len(clips) == 1 else 'files'}"
    _print_summary(args.db, db, clips, what, notes, given=read.given)
    return 0


def run_add(args) -> int:
    from avatar.clips import build_from, read_clips
    from avatar.errors import UsageError
    from avatar.outputs import same_file, written
    from avatar.progress import progress_bar
    from engine.graph import avdb, database
    from engine.synthesis import bridges

    for f in args.files:
        if same_file(f, args.db):
            raise UsageError(f"{f} is the database itself; name the BVH files to add")
    db = avdb.load_database(args.db)
    before = database.describe_database(db)
    read = read_clips("avatar db add", args.files, args.strict)
    notes: list[str] = []
    copies: dict[int, str] = {}

    def build(left):
        with progress_bar(f"adding to {os.path.basename(args.db)}", quiet=args.quiet) as bar:
            out = database.add_clips(
                db,
                read.clips,
                progress=bar,
                notes=notes,
                labels=_labels([f for f, _ in read.clips]),
                left_out=left,
                duplicates=copies,
            )
            return bridges.connect(out)

    db, clips = build_from("avatar db add", read, args.strict, build)
    with written(args.db, check_database) as tmp:
        avdb.save_database(db, tmp)
    clips = _taken(read.clips, clips, copies)
    what = f"added {len(clips)} {'file' if len(clips) == 1 else 'files'}"
    _print_summary(args.db, db, clips, what, notes, before, given=read.given)
    return 0


def _taken(given, used, copies: dict[int, str]):
    """The clips that went in: those the build used (avatar.clips.build_from) and did not leave
    out as copies of another (copies: indices into `given`; their notes say so)."""
    used_ids = {id(c) for c in used}
    return [c for n, c in enumerate(given) if n not in copies and id(c) in used_ids]


def summary_lines(
    d: dict, clips=(), what: str = "", notes=(), before: dict | None = None, given: int | None = None
) -> list[str]:
    """What a create or add put in, what it left out and why, in plain words (d: describe_database);
    given: how many files the command was given, when some may not have been read (avatar.clips)."""
    from avatar.clips import built_from
    from engine.text import printable

    F = max(d["frames"], 1)
    s = d["settings"]
    lines = [
        f"  {what}: {d['clips']} clips, {d['frames']} frames at {d['fps']:g} fps; distance: {d['metric']} "
        f"({d['joint_preset']} joints), sigma {d['sigma']:.4g}, threshold {s['threshold']:g}",
        f"  {d['transitions']} transitions ({d['cross_clip_transitions']} between clips); "
        f"{d['scc_frames']} of {d['frames']} frames ({d['scc_frames'] / F:.0%}) in the graph walks use",
    ]
    if d["candidates"]["method"] == "ann" or d["candidates"]["exact_instead"]:
        lines.append(f"  candidates: {d['candidates']['words']}")
    if before is not None:
        lines.append(
            f"  before: {before['clips']} clips, {before['transitions']} transitions, "
            f"{before['scc_frames']} frames in the graph"
        )
    for n in notes:
        lines.append(f"  {printable(n)}")
    kept: dict[str, int] = {}
    for c in d["clip_list"]:
        base = c["name"].split("#")[0]
        kept[base] = kept.get(base, 0) + c["source_frames"][1] - c["source_frames"][0]
    for name, motion in clips:
        cut = motion.num_frames - kept.get(str(name), motion.num_frames)
        if str(name) not in kept:
            lines.append(f"  left out: {printable(str(name))}: no usable frames")
        elif cut > 0:
            lines.append(
                f"  left out: {cut} of {motion.num_frames} frames of {printable(str(name))} "
                "(outlier frames, such as a synthetic T-pose)"
            )
    lines.extend(label_lines(d))
    used = sum(1 for name, _ in clips if str(name) in kept)
    if given is not None and used < given:
        lines.append(f"  {built_from(used, given)}")
    for w in d["coverage_warnings"]:
        lines.append(f"  warning: {printable(w)}")
    for w in d["warnings"]:
        lines.append(f"  note: {printable(w)}")
    return lines


def label_lines(d: dict) -> list[str]:
    """The labels and bridges of a describe_database dict, in plain words."""
    from engine.text import printable

    lines = ["  labels: frames in the graph"] if d["labels"] else []
    for name, t in d["labels"].items():
        share = t["frames_in_graph"] / max(t["frames"], 1)
        lines.append(
            f"    {printable(name)}: {t['frames_in_graph']} of {t['frames']} ({share:.0%}; {t['clips']} clips)"
        )
    b = d.get("bridge_quality") or {}
    text = f"  bridges: {d['bridges']} (between strongly connected components, blended over longer windows)"
    if b.get("bridges"):
        text += (
            f"; their cuts' velocity jump p99 {b['cut_jump_p99']:.3g} rad/s, "
            f"{b['cut_p99_over_natural_p99']:.2f}x the natural p99 {b['natural_velocity_jump_p99']:.3g}"
        )
    lines.append(text)
    return lines


def _print_summary(path, db, clips=(), what: str = "", notes=(), before=None, given=None) -> None:
    from engine.graph import database
    from engine.text import printable

    d = database.describe_database(db)
    print(printable(str(path)))
    for line in summary_lines(d, clips, what, notes, before, given):
        print(line)


def run_info(args) -> int:
    from engine.graph import avdb, database
    from engine.synthesis import bridges
    from engine.synthesis import walk as synthesis
    from engine.text import printable

    db = avdb.load_database(args.db)
    if args.transitions:
        from avatar.outputs import check_outputs, written

        check_outputs([("--transitions", args.transitions)], [args.db])
        with written(args.transitions) as tmp:
            n = write_transitions(db, tmp)
        print(f"wrote {n} transitions to {printable(str(args.transitions))}", file=sys.stderr)
    d = database.describe_database(db)
    note = avdb.old_format_note(db)
    if note:
        d["warnings"].append(note)
    if not args.no_quality:
        d["quality"] = synthesis.measure_quality(db)
        d["bridge_quality"] = bridges.bridge_quality(db)
    if args.json:
        print(json.dumps(d, indent=1, allow_nan=False))
        return 0
    print(printable(str(args.db)))
    print(
        f"  {d['clips']} clips, {d['frames']} frames at {d['fps']:g} fps, {d['joints']} joints, sigma {d['sigma']:.4g}"
    )
    print(
        f"  transitions {d['transitions']} ({d['cross_clip_transitions']} between clips); "
        f"frames in the graph {d['scc_frames']}"
    )
    print(f"  distance: {d['metric']} ({d['joint_preset']} joints)")
    print(f"  candidates: {d['candidates']['words']}")
    print("  transitions left after each rule:")
    for k, v in d["stages"].items():
        print(f"    {k:<13} {v:>9}  {STAGES.get(k, '')}")
    print("  sources (the folder of each file): frames in the graph")
    for src, t in d["sources"].items():
        print(f"    {printable(src)}: {t['frames_in_graph']} of {t['frames']} ({t['clips']} clips)")
    for line in label_lines(d):
        print(line)
    for c in d["clip_list"]:
        print(f"  clip {printable(c['name'])}: {c['frames']} frames, {c['frames_in_graph']} in the graph")
    for w in d["coverage_warnings"]:
        print(f"  warning: {printable(w)}")
    for w in d["warnings"]:
        print(f"  note: {printable(w)}")
    q = d.get("quality", {})
    if q:
        print("  quality (joint-velocity changes in rad/s over the weighted joints; foot speeds in m/s):")
    for k, v in q.items():
        print(f"    {QUALITY.get(k, k):<62} {v:.4g}  ({k})")
    return 0


def write_transitions(db, path) -> int:
    """The final jumps of db as CSV (source_frame, target_frame, distance, source_clip,
    target_clip; frames database-wide, sorted by source then distance); how many."""
    import csv

    g = db.graph
    cid = db.clip_of_frame
    names = [str(n) for n in db.clip_names]
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(("source_frame", "target_frame", "distance", "source_clip", "target_clip"))
        for a in range(0, len(g.src), 65536):
            src, dst, dist = g.src[a : a + 65536], g.dst[a : a + 65536], g.dist[a : a + 65536]
            w.writerows(
                (int(i), int(j), f"{float(d):.9g}", names[ci], names[cj])
                for i, j, d, ci, cj in zip(
                    src.tolist(), dst.tolist(), dist.tolist(), cid[src].tolist(), cid[dst].tolist(), strict=True
                )
            )
    return int(len(g.src))


#: Plain words for the pruning stages (`avatar db info`).
STAGES = {
    "pairs": "every pair of frames",
    "threshold": "close enough: P = exp(-D/sigma) above the threshold",
    "local_maxima": "the best of their neighbours",
    "nearby": "not just a step from the natural next frame",
    "contacts": "same feet on the ground",
    "top_k": "at most --max-per-frame per frame (0: no cap)",
    "scc": "inside the largest strongly connected component (walks never get stuck)",
    "future_cost": "from frames that can reach a cycle",
}

#: Plain words for the quality figures (engine.synthesis.walk.measure_quality).
QUALITY = {
    "natural_velocity_jump_p50": "source clips: frame-to-frame change, median",
    "natural_velocity_jump_p99": "source clips: frame-to-frame change, 99th percentile",
    "raw_transition_jump_p50": "unblended transitions: change at the cut, median",
    "raw_transition_jump_p99": "unblended transitions: change at the cut, 99th percentile",
    "raw_transitions_within_natural_p99": "unblended transitions as smooth as the source (share)",
    "walk_transitions": "transitions taken in a 3000-frame random walk",
    "walk_cut_jump_p50": "blended walk: change at each cut, median",
    "walk_cut_jump_p99": "blended walk: change at each cut, 99th percentile",
    "walk_cuts_within_natural_p99": "blended cuts as smooth as the source (share)",
    "walk_blend_window_jump_p99": "blended walk: change while blending, 99th percentile",
    "walk_blend_window_within_natural_p99": "blend frames as smooth as the source (share)",
    "source_skating_mean_speed": "source clips: mean speed of a planted foot",
    "walk_skating_mean_speed": "blended walk: mean speed of a planted foot",
    "walk_skating_p95_speed": "blended walk: planted foot speed, 95th percentile",
}
