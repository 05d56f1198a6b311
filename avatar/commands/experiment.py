"""avatar experiment CATEGORY_OR_FILES... --sweep KEY=A:B:N|V1,V2 ... -o REPORT/"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from avatar.clips import add_strict_option

PROG = "avatar experiment"


def add_parser(sub) -> None:
    p = sub.add_parser(
        "experiment",
        help="sweep database settings over clips and write a report (coverage, transitions, quality)",
        description="Build one motion database per combination of the swept settings and measure each: transitions "
        "(between clips and between sources), frames in the graph per source, blended-cut smoothness against the "
        "natural motion, foot skating against the source, build time. Writes OUT/index.html, OUT/results.json and "
        "plots. A clip's source is the folder its file sits in.",
    )
    p.add_argument(
        "inputs",
        nargs="+",
        metavar="CATEGORY_OR_FILE",
        help="BVH files, folders whose .bvh files to use, or an archive's category names (walk: the walk/ "
        "folder of the archive given with --archive, of the archive the current folder is in, or of ./archive)",
    )
    p.add_argument(
        "--archive", metavar="ARCHIVE", default=None, help="the archive whose categories the names are (see above)"
    )
    p.add_argument(
        "--sweep",
        action="append",
        default=[],
        metavar="KEY=A:B:N|V1,V2",
        help="a setting and its values: threshold=0.1:0.5:5 (5 values from 0.1 to 0.5) or metric=rotations,points "
        "(repeatable: every combination is built)",
    )
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="a fixed setting for every run (repeatable)"
    )
    p.add_argument(
        "-o", "--output", required=True, metavar="DIR", help="folder for index.html, results.json and the plots"
    )
    p.add_argument(
        "--walk-frames", type=int, default=3000, help="frames of the random walk the quality is measured on (3000)"
    )
    p.add_argument("--seed", type=int, default=0, help="random walk seed (0)")
    add_strict_option(p)
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run)


def _fail(msg: str, code: int = 1) -> int:
    from engine.text import printable

    print(f"avatar experiment: {printable(msg)}", file=sys.stderr)
    return code


def archive_roots(archive: str | None) -> list[Path]:
    """Where a category name is looked for: --archive; else the archive the current folder is in
    (the nearest folder up with an .avatar/ index), then ./archive, the default archive."""
    from engine import archive as index

    if archive is not None:
        if not Path(archive).is_dir():
            raise ValueError(f"--archive {archive}: no such folder")
        return [Path(archive)]
    here = Path.cwd()
    inside = [d for d in (here, *here.parents) if index.index_path(d).is_file()][:1]
    return [*inside, Path("archive")]


def _category_name(name: str) -> bool:
    return bool(name) and "/" not in name and os.sep not in name and not name.startswith(".")


def _category(name: str, roots: list[Path]) -> Path | None:
    return next((r / name for r in roots if (r / name).is_dir()), None) if _category_name(name) else None


def input_folder_or_file(x: str, archive: str | None) -> Path:
    """A path as given, or an archive's category by name (with --archive, the category first)."""
    roots = archive_roots(archive)
    found = _category(x, roots) if archive is not None or not Path(x).exists() else None
    if found is not None or Path(x).exists():
        return found or Path(x)
    where = next((r for r in roots if r.is_dir()), None) if _category_name(x) else None
    if where is None:
        hint = " (a category name needs an archive: --archive ARCHIVE)" if _category_name(x) else ""
        raise ValueError(f"{x}: no such file or folder{hint}")
    cats = sorted(d.name for d in where.iterdir() if d.is_dir() and not d.name.startswith("."))
    known = f"the categories of {where}: {', '.join(cats)}" if cats else f"{where} has no categories"
    raise ValueError(f"{x}: no such file, folder or category ({known}; or give --archive ARCHIVE)")


def bvh_files(inputs, archive: str | None = None) -> list[Path]:
    """The .bvh files named, or found under the folders or categories named (not under .avatar/),
    sorted; ValueError if none."""
    out = []
    for x in inputs:
        p = input_folder_or_file(x, archive)
        if p.is_dir():
            found = sorted(
                f for f in p.rglob("*") if f.suffix.lower() == ".bvh" and ".avatar" not in f.parts and f.is_file()
            )
            if not found:
                raise ValueError(f"{x}: no .bvh files in this folder")
            out += found
        else:
            out.append(p)
    return list(dict.fromkeys(out))


def run(args) -> int:
    from avatar.clips import build_from, built_from, read_clips
    from avatar.progress import progress_bar
    from engine import experiments
    from engine.graph import database

    try:
        files = bvh_files(args.inputs, args.archive)
        sweeps = [experiments.parse_sweep(s) for s in args.sweep]
        fixed = {}
        for s in args.set:
            sw = experiments.parse_sweep(s, option="--set")
            if len(sw.values) != 1:
                raise ValueError(f"--set {s!r}: one value only (use --sweep for several)")
            fixed[sw.key] = sw.values[0]
        base = experiments.settings_for(database.Settings(), fixed)
        for combo in experiments.grid(sweeps):
            experiments.settings_for(base, combo)  # every combination checked before any work
        if args.walk_frames < 100:
            raise ValueError("--walk-frames must be at least 100")
        out = Path(args.output)
        if out.exists() and not out.is_dir():
            raise ValueError(f"-o {args.output}: exists and is not a folder")
    except (ValueError, OSError) as exc:
        return _fail(str(exc), 2 if isinstance(exc, ValueError) else 1)
    read = read_clips(PROG, files, args.strict)
    n = len(experiments.grid(sweeps)) or 1
    print(f"{PROG}: {len(read.clips)} clips, {n} settings", file=sys.stderr)

    def build(left):
        with progress_bar("experiment", quiet=args.quiet) as bar:
            kw = dict(walk_frames=args.walk_frames, seed=args.seed, progress=bar, left_out=left)
            return experiments.run(read.clips, base, sweeps, **kw)

    try:
        result, clips = build_from(PROG, read, args.strict, build)
        result["left_out"] = [list(x) for x in read.left_out] + result["left_out"]  # for the report
        from engine.experiments import report

        index = report.write_report(result, out)
    except (ValueError, OSError) as exc:
        return _fail(str(exc))
    from engine.text import printable

    for r in result["runs"]:
        label = (
            ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in r["changes"].items())
            or "defaults"
        )
        worst = min(r["sources"], key=lambda s: r["sources"][s]["share_in_graph"]) if r["sources"] else "-"
        print(
            f"  {printable(label)}: {r['transitions']} transitions ({r['cross_source_transitions']} between sources), "
            f"{r['frames_in_graph']}/{r['frames']} frames in the graph; least: {printable(worst)} "
            f"{100 * r['min_source_share_in_graph']:.0f}%"
        )
    if len(clips) < read.given:
        print(f"  {built_from(len(clips), read.given)}")
    print(f"wrote {printable(str(index))} and {printable(str(out / 'results.json'))}")
    return 0
