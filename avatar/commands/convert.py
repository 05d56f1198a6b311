"""avatar convert IN.bvh|IN.amc OUT.bvh|OUT.glb|OUT.gltf|OUT.fbx | IN... --into FOLDER
[--asf Y.asf] [--fps N] [--skeleton NAME] [--onto RIG.bvh] [--report] [--npz]"""

from __future__ import annotations

from avatar import rig_options
from avatar.options import value
from avatar.progress import add_quiet_option
from engine import validate


def add_parser(sub) -> None:
    p = sub.add_parser(
        "convert",
        help="convert BVH files to the maximal skeleton (names, rest pose, units, axes, frame rate)",
        description="Convert a BVH file to one target skeleton: canonical joint names, T rest pose, "
        "metres, +Y up, +Z forward; optionally resampled. Writes OUT.bvh, or OUT.glb/OUT.gltf (glTF 2.0) or "
        "OUT.fbx (through Blender; docs/export.md), and OUT.npz with --npz; "
        "with --into FOLDER, converts each IN.bvh to FOLDER/IN.bvh.",
    )
    p.add_argument(
        "paths",
        nargs="+",
        metavar="FILE",
        help="IN.bvh OUT.bvh; or, with --into FOLDER, any number of inputs; " + rig_options.AMC_HELP,
    )
    rig_options.add_asf_option(p)
    p.add_argument(
        "--into", metavar="FOLDER", default=None, help="convert every input into this folder, keeping its name"
    )
    p.add_argument(
        "--fps", type=value(validate.FPS), default=None, help="resample to this frame rate (keeps the duration)"
    )
    p.add_argument(
        "--skeleton",
        default="human",
        help="target skeleton: a name in engine/retarget/skeletons or a .toml path (default human)",
    )
    rig_options.add_onto_option(p)
    p.add_argument("--report", action="store_true", help="print the joint mapping, unmapped joints and warnings")
    p.add_argument("--npz", action="store_true", help="also write the rotations as quaternions (w, x, y, z) to OUT.npz")
    add_quiet_option(p)
    p.set_defaults(run=run)


def jobs(args) -> list[tuple[str, str]]:
    """(input, output) pairs from the command line; refuses outputs that are inputs."""
    from pathlib import Path

    from avatar.errors import UsageError
    from avatar.outputs import check_outputs
    from engine.export.formats import check_can_write

    if args.into is not None:
        folder = Path(args.into)
        if not folder.is_dir():
            raise UsageError(f"--into {args.into}: no such folder (create it first: mkdir -p {args.into})")
        pairs = [(i, str(folder / Path(i).name)) for i in args.paths]
    elif len(args.paths) == 2:
        pairs = [(args.paths[0], args.paths[1])]
    else:
        raise UsageError("give IN.bvh OUT.bvh, or several inputs with --into FOLDER")
    outputs = []
    for _, out in pairs:
        outputs.append(("the output", out))
        if args.npz:
            outputs.append(("the --npz file", str(npz_path(out))))
    inputs = [i for i, _ in pairs] + ([args.onto] if args.onto else []) + ([args.asf] if args.asf else [])
    check_outputs(outputs, inputs)
    for _, out in pairs:
        check_can_write(out)  # FBX needs Blender: say so before any work
    return pairs


def npz_path(output: str):
    from pathlib import Path

    return Path(output).with_suffix(".npz")


def save_npz(motion, path) -> None:
    """Quaternions beside the BVH: names, parents, offsets (m), rotations (F, J, 4) wxyz local,
    root (F, 3) m, frame_time (s). Plain arrays: np.load(path, allow_pickle=False) reads it."""
    import numpy as np

    np.savez(
        path,
        names=np.array(motion.names, dtype=str),
        parents=motion.parents,
        offsets=motion.offsets,
        rotations=motion.rotations,
        root=motion.root,
        frame_time=np.array(motion.frame_time),
    )


def _unit_words(report) -> str:
    """The detected unit, for the summary line, when it is not metres (information, not a warning)."""
    if report.unit in ("m", "?"):
        return ""
    return f"; units: {report.unit}, {report.scale:.4g} m each"


def format_report(report, source_names) -> list[str]:
    from engine.text import printable

    lines = [
        f"  convention {report.convention}, unit {report.unit} ({report.scale:.6g} m per unit), "
        f"up {report.up_axis}, root scale {report.root_scale:.6g}, reference {report.reference}",
        "  mapping:",
    ]
    for name in source_names:
        if name in report.mapping:
            lines.append(f"    {printable(name)} -> {report.mapping[name]}")
    if report.unmapped:
        lines.append(f"  unmapped ({len(report.unmapped)}): " + ", ".join(printable(n) for n in report.unmapped))
    if report.missing:
        lines.append(f"  not in the source, identity ({len(report.missing)}): " + ", ".join(report.missing))
    return lines


def check_npz(frames: int):
    def check(path) -> None:
        import numpy as np

        with np.load(path, allow_pickle=False) as z:
            if z["rotations"].shape[0] != frames or not np.all(np.isfinite(z["rotations"])):
                raise ValueError("the quaternions do not read back")

    return check


def load_input(args, path: str):
    """The one place an input file is read (any format `avatar convert` takes)."""
    return rig_options.load_input(path, args.asf, args.amc_fps)


def convert_one(args, src_path: str, out_path: str) -> list[str]:
    """Convert one file; returns the lines to print."""
    from pathlib import Path

    from avatar.outputs import written
    from engine.export.formats import check_written
    from engine.retarget.maximal import convert
    from engine.text import printable

    src = load_input(args, src_path)
    out, report = convert(src, skeleton=args.skeleton, fps=args.fps)
    out, onto_report = rig_options.put_on_rig(out, args.onto, args.skeleton)
    with written(out_path, check_written(out_path, out.num_frames, out.num_joints)) as tmp:
        rig_options.save(out, tmp, onto_report, name=Path(out_path).stem)
    names = [out_path]
    if args.npz:
        with written(npz_path(out_path), check_npz(out.num_frames)) as tmp:
            save_npz(out, tmp)
        names.append(str(npz_path(out_path)))
    lines = [
        f"{printable(src_path)} -> {printable(', '.join(names))}: {len(report.mapping)} of {src.num_joints} joints "
        f"mapped ({report.convention}{_unit_words(report)}), {out.num_frames} frames at {out.fps:.4g} fps, "
        f"{out.num_joints} joints"
    ]
    if args.report:
        lines += format_report(report, src.names)
    lines += [f"  warning: {printable(w)}" for w in report.warnings]
    if onto_report is not None:
        lines.append(f"  on the rig {printable(str(args.onto))}:")
        lines += rig_options.rig_report_lines(onto_report, out.names, args.report, format_report)
    return lines


def run(args) -> int:
    import os
    import sys

    from avatar.errors import describe
    from avatar.progress import progress_bar
    from engine.errors import AvatarError
    from engine.text import printable

    pairs = jobs(args)
    if len(pairs) == 1:
        for line in convert_one(args, *pairs[0]):
            print(line)
        return 0
    failed = 0
    with progress_bar("converting", total=len(pairs), quiet=args.quiet) as bar:
        for src, out in pairs:
            try:
                lines = convert_one(args, src, out)
            except (AvatarError, OSError) as exc:  # one bad file does not stop the others
                failed += 1
                lines = []
                print(f"avatar convert: {describe(exc)}", file=sys.stderr)
            for line in lines:
                print(line)
            bar.advance(text=os.path.basename(src))
    print(f"converted {len(pairs) - failed} of {len(pairs)} files into {printable(args.into)}", file=sys.stderr)
    return 1 if failed else 0
