"""avatar render IN.bvh -o OUT.{png,gif} [--size 320x240] [--frames A:B] [--camera ...] [--stride N]"""

from __future__ import annotations

from avatar.options import checked, size_value, value
from avatar.progress import add_quiet_option
from engine import validate


def camera_spec(text: str) -> str:
    """--camera: checked when typed (engine.render.camera.parse_camera), used once the clip is loaded."""
    from engine.render.camera import parse_camera

    parse_camera(text)
    return text


def add_parser(sub) -> None:
    p = sub.add_parser("render", help="render a BVH file to a PNG (one frame) or an animated GIF")
    p.add_argument("file", help="input .bvh")
    p.add_argument("-o", "--output", required=True, help="OUT.png or OUT.gif (its folder must exist)")
    p.add_argument("--size", type=size_value(), default=(320, 240), help="WIDTHxHEIGHT in pixels (default 320x240)")
    p.add_argument(
        "--frames",
        type=checked(validate.parse_frame_range),
        default=None,
        help="A:B frame range (Python slice; PNG: frame A, default a representative frame)",
    )
    p.add_argument(
        "--camera",
        type=checked(camera_spec),
        default="",
        help="e.g. yaw=30,pitch=12,distance=4,fov=40,track|fixed,pan=x:y:z",
    )
    p.add_argument(
        "--stride", type=value(validate.STRIDE), default=None, help="GIF: every Nth frame (default: about 30 fps)"
    )
    p.add_argument(
        "--metres-per-unit",
        type=value(validate.METRES_PER_UNIT),
        default=None,
        help="file units in metres (default: guessed from the skeleton's size)",
    )
    add_quiet_option(p)
    p.set_defaults(run=run)


def check_png(size):
    def check(path) -> None:
        from PIL import Image

        with Image.open(path) as im:
            if im.format != "PNG" or im.size != tuple(size):
                raise ValueError(f"a {im.format} of {im.size[0]}x{im.size[1]}")
            im.verify()

    return check


def check_gif(size, frames: int):
    def check(path) -> None:
        from PIL import Image

        with Image.open(path) as im:
            if im.format != "GIF" or im.size != tuple(size) or getattr(im, "n_frames", 1) != frames:
                raise ValueError(f"a {im.format} of {im.size[0]}x{im.size[1]}, {getattr(im, 'n_frames', 1)} frames")

    return check


def run(args) -> int:
    import os

    import numpy as np

    import engine
    from avatar.errors import UsageError
    from avatar.outputs import check_outputs, written
    from avatar.progress import progress_bar
    from engine.errors import AvatarError
    from engine.text import printable

    out = args.output
    kind = out.lower().rsplit(".", 1)[-1] if "." in out else ""
    if kind not in ("png", "gif"):
        raise UsageError(f"-o {out}: the output must end in .png or .gif")
    check_outputs([("-o", out)], [args.file])
    size = args.size
    motion = engine.load_bvh(args.file)

    from engine.render.camera import camera_from_spec
    from engine.render.frames import avatar_frames
    from engine.render.gif import default_stride, frame_indices, render_gif
    from engine.render.gif_writer import MAX_DELAY_MS
    from engine.render.renderer import RenderJob, render_service
    from engine.render.thumbnail import representative_frame

    fr = avatar_frames(motion, args.metres_per_unit)
    if not np.all(np.isfinite(fr.points)):
        raise AvatarError(f"{args.file}: the joints' positions are not finite numbers; nothing to draw")
    frames = args.frames
    if kind == "gif":
        stride = args.stride or default_stride(motion.frame_time)
        idx = frame_indices(motion.num_frames, frames, stride)
        if not idx:
            raise UsageError(f"--frames {_typed(frames)} selects no frames (the clip has {motion.num_frames})")
        delay = motion.frame_time * stride * 1000.0
        if delay > MAX_DELAY_MS:
            raise UsageError(f"--stride {stride}: each GIF frame would last {delay / 1000:.0f} s; a GIF allows 655 s")
        cam = camera_from_spec(args.camera, fr.points[idx], *size)
        made: dict[str, int] = {}  # the frame count render_gif reports, for the check

        def check(path) -> None:
            check_gif(size, made["frames"])(path)

        bar = progress_bar(f"writing {os.path.basename(out)}", total=len(idx), quiet=args.quiet)
        with written(out, check=check) as tmp, bar as step:
            n = made["frames"] = render_gif(
                motion, tmp, size, frames, stride, cam, metres_per_unit=args.metres_per_unit, progress=step
            )
        print(f"wrote {printable(out)}: {n} frames, {size[0]}x{size[1]}, {delay:.1f} ms a frame")
    else:
        idx = frame_indices(motion.num_frames, frames) if frames else [representative_frame(fr.joints)]
        if not idx:
            raise UsageError(f"--frames {_typed(frames)} selects no frames (the clip has {motion.num_frames})")
        i = idx[0]
        cam = camera_from_spec(args.camera, fr.points[i : i + 1], *size)
        image = render_service().render(RenderJob(fr.skeleton, fr.points[i], cam, size, floor=fr.floor, antialias=True))
        from PIL import Image

        with written(out, check=check_png(size)) as tmp:
            Image.fromarray(image).save(tmp, format="PNG")
        print(f"wrote {printable(out)}: frame {i}, {size[0]}x{size[1]}")
    return 0


def _typed(s: slice | None) -> str:
    if s is None:
        return ":"
    return f"{'' if s.start is None else s.start}:{'' if s.stop is None else s.stop}"
