"""The command line's --asf and --onto: reading ASF/AMC input and writing onto a user's rig.

Shared by `avatar inspect`, `avatar convert` and `avatar synth`, so each command adds its
options and uses them in a line or two (docs/asf_amc.md, docs/onto.md)."""

from __future__ import annotations

AMC_HELP = "a .bvh file, or an .amc file (its .asf found by CMU's naming, 01_01.amc -> 01.asf)"


def add_asf_option(p) -> None:
    from avatar.options import value
    from engine import validate

    p.add_argument("--asf", metavar="Y.asf", default=None, help="with an .amc input: its ASF skeleton")
    p.add_argument(
        "--amc-fps",
        type=value(validate.FPS),
        default=None,
        metavar="N",
        help="with an .amc input: its frame rate (default 120, CMU's)",
    )


def add_onto_option(p) -> None:
    p.add_argument(
        "--onto", metavar="RIG.bvh", default=None, help="write the motion on this rig's skeleton (docs/onto.md)"
    )


def load_input(path: str, asf: str | None = None, fps: float | None = None):
    """The motion of a .bvh file, or of an .amc file with its ASF (BvhError/AcclaimError if not)."""
    import engine

    return engine.load_motion(path, asf=asf, fps=fps)


def put_on_rig(motion, rig_path: str | None, skeleton="human"):
    """(motion on the rig, OntoReport), or (motion, None) without --onto. A rig that is not a
    body is a ConversionError naming --onto."""
    if rig_path is None:
        return motion, None
    import engine
    from engine.retarget.rig import onto

    rig = engine.load_bvh(rig_path)
    try:
        return onto(motion, rig, skeleton=skeleton)
    except engine.ConversionError as exc:
        raise engine.ConversionError(f"--onto {rig_path}: {exc}") from None


def save(motion, path, report, name: str | None = None) -> None:
    """Write the motion in the format the name of `path` asks for (engine.export.formats: BVH,
    glTF, FBX); on a rig (report not None), in the rig's channel layout, units and axes."""
    from engine.export.formats import save_motion

    save_motion(motion, path, name=name, rig=None if report is None else report.rig)


def rig_summary(report, rig_path: str) -> str:
    """What to add to a command's summary line."""
    from engine.text import printable

    r, rig = report.rig, printable(str(rig_path))
    return f", on the rig {rig} ({r.convention}: {len(r.mapping)} joints driven, {len(report.kept)} at rest)"


def rig_report_lines(report, rig_names, full: bool, format_report) -> list[str]:
    """--report (full) for --onto: the rig's mapping (as `format_report` prints a source's), its
    joints kept at rest, the canonical joints folded; always its warnings."""
    from engine.text import printable

    lines = []
    if full:
        lines += format_report(report.rig, rig_names)
        if report.kept:
            lines.append(
                f"  rig joints kept at rest ({len(report.kept)}): " + ", ".join(printable(n) for n in report.kept)
            )
        if report.folded:
            lines.append(f"  folded into their parents ({len(report.folded)}): " + ", ".join(report.folded))
    lines += [f"  warning: {printable(w)}" for w in report.warnings + report.rig.warnings]
    return lines
