"""The ranges of every value a person types: one place, shared by the command line, the
TUI's forms and the daemon.

A value is checked against a `Bound`: finite, inside a range that makes physical sense,
an integer where it counts things. `Bound.parse(text)` reads typed text; `Bound.check(x)`
checks a number that came from elsewhere (a settings file, a form, a function argument).
Both raise `InvalidValue`, whose message says what is wrong in plain words and never
names an option: the caller adds that ("--fps: ..." on the command line, the field's
label in a form).

    from engine import validate
    fps = validate.FPS.parse("30")              # 30.0
    validate.FPS.check(1e9)                     # InvalidValue: ... at most 1000 ...
    w, h = validate.parse_size("320x240")       # (320, 240)
    validate.parse_weights(["LeftArm=2"], names)

The named bounds below cover frame rates and times, image sizes, strides, camera values,
database settings (sigma, nu, threshold, weights), steering (speeds, headings, paths) and
the daemon's limits. Keep new ones here, next to their neighbours.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from engine import limits
from engine.errors import AvatarError


class InvalidValue(AvatarError, ValueError):
    """A typed value that is not a number, or is outside its range. The message is plain
    words without the option's name; `hint`, when set, says what would work."""

    def __init__(self, message: str, hint: str = ""):
        self.hint = hint
        super().__init__(f"{message} ({hint})" if hint else message)


def _fmt(x: float) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


@dataclass(frozen=True)
class Bound:
    """One kind of value: what it is, its range, and whether it counts things.

    low/high None: unbounded on that side (the value must still be finite).
    low_open/high_open: the end itself is excluded (e.g. a frame rate > 0).
    """

    what: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    integer: bool = False
    unit: str = ""

    def describe(self) -> str:
        """The range in words, e.g. 'a number above 0, up to 1000 frames a second'."""
        kind = "a whole number" if self.integer else "a number"
        lo, hi = self.low, self.high
        if lo is not None and hi is not None and not self.low_open and not self.high_open:
            text = f"{kind} from {_fmt(lo)} to {_fmt(hi)}"
        else:
            parts = []
            if lo is not None:
                parts.append(("above " if self.low_open else "at least ") + _fmt(lo))
            if hi is not None:
                parts.append(("below " if self.high_open else "up to ") + _fmt(hi))
            text = kind + (" " + ", ".join(parts) if parts else "")
        return text + (f" {self.unit}" if self.unit else "")

    def _bad(self, shown: str) -> InvalidValue:
        return InvalidValue(f"{self.what} must be {self.describe()}, got {shown}")

    def check(self, value, shown: str | None = None):
        """`value` as a float (an int for counts), or InvalidValue. `shown`: how the value
        was typed, for the message."""
        shown = repr(value) if shown is None else shown
        if isinstance(value, bool):
            raise self._bad(shown)
        try:
            x = float(value)
        except (TypeError, ValueError, OverflowError):
            raise self._bad(shown) from None
        if not math.isfinite(x):
            raise self._bad(shown)
        if self.integer:
            if x != int(x):
                raise self._bad(shown)
            x = int(value) if isinstance(value, int) else int(x)
        if self.low is not None and (x <= self.low if self.low_open else x < self.low):
            raise self._bad(shown)
        if self.high is not None and (x >= self.high if self.high_open else x > self.high):
            raise self._bad(shown)
        return x

    def parse(self, text: str):
        """Typed text -> the checked number. Whole numbers accept '12' and '1e3', not '1.5'."""
        s = str(text).strip()
        if not s:
            raise InvalidValue(f"{self.what} is empty: it must be {self.describe()}")
        shown = repr(s)
        if self.integer:
            try:
                return self.check(int(s), shown)
            except ValueError:
                pass
        try:
            x = float(s)
        except ValueError:
            raise self._bad(shown) from None
        return self.check(x, shown)


# ---- time --------------------------------------------------------------------------------
#: The fastest motion capture runs at a few hundred to 1000 frames a second.
MAX_FPS = 1000.0
FPS = Bound("the frame rate", 0.0, MAX_FPS, low_open=True, unit="frames a second")
#: A file's frame time: 1 ms (1000 fps) to 10 s a frame.
FRAME_TIME = Bound("the frame time", 1.0 / MAX_FPS, 10.0, unit="seconds")
DISPLAY_FPS = Bound("the display rate", 1.0, 240.0, unit="pictures a second")
SECONDS = Bound("the time", 0.0, 24 * 3600.0, unit="seconds")
#: Frames to synthesize: 50,000 is 28 minutes at 30 fps (about 1 GB while it is made).
MAX_SYNTH_FRAMES = limits.MAX_FRAMES  # AVATAR_MAX_FRAMES raises it (docs/limits.md)
SYNTH_FRAMES = Bound("the number of frames", 1, MAX_SYNTH_FRAMES, integer=True)
FRAME_INDEX = Bound("the frame number", 0, None, integer=True)
STRIDE = Bound("the stride", 1, 100_000, integer=True, unit="frames")
SEED = Bound("the seed", 0, 2**63 - 1, integer=True)

# ---- pictures -------------------------------------------------------------------------------
MAX_IMAGE_SIDE = 8192
IMAGE_SIDE = Bound("an image side", 1, MAX_IMAGE_SIDE, integer=True, unit="pixels")
CELLS_SIDE = Bound("a side in terminal cells", 4, 1000, integer=True, unit="cells")
CAMERA_YAW = Bound("the camera's yaw", -3600.0, 3600.0, unit="degrees")
CAMERA_PITCH = Bound("the camera's pitch", -89.0, 89.0, unit="degrees")
CAMERA_DISTANCE = Bound("the camera's distance", 0.0, 1000.0, low_open=True, unit="metres")
CAMERA_FOV = Bound("the camera's field of view", 1.0, 170.0, unit="degrees")
CAMERA_POSITION = Bound("a camera position", -1e5, 1e5, unit="metres")
#: File units in metres: from micrometres to kilometres a unit.
METRES_PER_UNIT = Bound("the metres per unit", 1e-6, 1e3)

# ---- motion databases ---------------------------------------------------------------------
WINDOW = Bound("the window", 0.0, 2.0, unit="seconds")
SIGMA = Bound("sigma", 0.0, 1e6)  # 0: a multiple of the mean distance
SIGMA_FACTOR = Bound("the sigma factor", 0.0, 1e3, low_open=True)
THRESHOLD = Bound("the threshold", 0.0, 1.0, high_open=True)
NU = Bound("the velocity weight nu", 0.0, 1e3)
ROOT_WEIGHT = Bound("the root weight", 0.0, 1e3)
JOINT_WEIGHT = Bound("a joint weight", 0.0, 1e3)
MIN_JUMP = Bound("the shortest jump", 0.0, 60.0, unit="seconds")
MAX_PER_FRAME = Bound("the most jumps per frame", 0, 10_000, integer=True)
BLEND_FRAMES = Bound("the blend window", 0, 1000, integer=True, unit="frames")

# ---- steering -----------------------------------------------------------------------------
SPEED = Bound("the walking speed", 0.0, 12.0, low_open=True, unit="m/s")
HEADING = Bound("a heading", -3600.0, 3600.0, unit="degrees")
MAX_PATH_POINTS = 100_000
PATH_COORDINATE = Bound("a path coordinate", -1e5, 1e5, unit="metres")

# ---- scenes (engine/control/scene.py) ----------------------------------------------------------
SCENE_COORDINATE = Bound("a scene coordinate", -1e4, 1e4, unit="metres")
OBSTACLE_SIZE = Bound("an obstacle's size", 0.0, 1e3, low_open=True, unit="metres")
BODY_RADIUS = Bound("the body radius", 0.0, 5.0, unit="metres")
CLEARANCE_MARGIN = Bound("the clearance margin", 0.0, 2.0, unit="metres")
MAX_OBSTACLES = 200  # the visibility graph grows with the square of the corners: 200 scattered obstacles plan in ~6 s

# ---- the daemon ---------------------------------------------------------------------------
QUIET_SECONDS = Bound("the quiet time", 0.0, 3600.0, unit="seconds")
RESCAN_SECONDS = Bound("the rescan interval", 1.0, 7 * 24 * 3600.0, unit="seconds")
WORKERS = Bound("the number of workers", 1, 64, integer=True)
TIME_LIMIT = Bound("the time limit", 0.0, 24 * 3600.0, low_open=True, unit="seconds")
MEMORY_LIMIT_MIB = Bound("the memory limit", 64, 1 << 20, integer=True, unit="MiB")


# ---- values of several parts ----------------------------------------------------------------
def parse_size(text: str, side: Bound = IMAGE_SIDE) -> tuple[int, int]:
    """'320x240' -> (320, 240), each side checked against `side`."""
    w, sep, h = str(text).strip().lower().partition("x")
    if not sep or not w.strip() or not h.strip():
        raise InvalidValue(f"a size looks like 320x240, got {text!r}")
    return side.parse(w), side.parse(h)


def parse_frame_range(text: str | None) -> slice | None:
    """'A:B', 'A:', ':B' or 'A' (that one frame) -> a slice; None or '' -> None.
    Negative numbers count from the end, as in Python."""
    if text is None or not str(text).strip():
        return None
    text = str(text).strip()

    def number(s: str) -> int | None:
        s = s.strip()
        if not s:
            return None
        try:
            return int(s)
        except ValueError:
            raise InvalidValue(f"a frame range looks like 0:300, 100: or 42, got {text!r}") from None

    if ":" not in text:
        i = number(text)
        assert i is not None  # text is not empty here
        return slice(i, i + 1 if i != -1 else None)
    a, _, b = text.partition(":")
    if ":" in b:
        raise InvalidValue(f"a frame range looks like 0:300, 100: or 42, got {text!r}")
    return slice(number(a), number(b))


def parse_weights(items: Iterable[str], known: Sequence[str]) -> dict[str, float]:
    """['LeftArm=2', 'Head=0.5'] -> {'LeftArm': 2.0, 'Head': 0.5}. Names must be in `known`
    (the joint names of the database's skeleton); the message lists them otherwise."""
    out: dict[str, float] = {}
    known_set = set(known)
    for item in items:
        name, eq, value = str(item).partition("=")
        name = name.strip()
        if not eq or not name:
            raise InvalidValue(f"a joint weight looks like LeftArm=2, got {item!r}")
        if name not in known_set:
            raise InvalidValue(f"no joint named {name!r}", hint="the joints are " + ", ".join(known))
        out[name] = JOINT_WEIGHT.parse(value)
    return out


def parse_headings(text: str) -> list[tuple[float, float]]:
    """'0:0,4:90,8:-90' -> [(0.0, 0.0), (4.0, 90.0), (8.0, -90.0)]: from T seconds hold
    H degrees, sorted by time. At least one pair; times at least 0."""
    out = []
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        t, sep, h = part.partition(":")
        if not sep or ":" in h:
            raise InvalidValue(f"headings look like 0:0,4:90 (seconds:degrees), got {part!r}")
        out.append((SECONDS.parse(t), HEADING.parse(h)))
    if not out:
        raise InvalidValue("no headings given: write them as 0:0,4:90 (from 0 s hold 0 degrees, from 4 s 90)")
    return sorted(out)


def check_path_points(points) -> list[tuple[float, float]]:
    """A path to walk: a list of [x, z] points in metres, at least two of them different."""
    if not isinstance(points, (list, tuple)):
        raise InvalidValue("a path is a list of [x, z] points, e.g. [[0, 0], [2, 0], [2, 3]]")
    if len(points) > MAX_PATH_POINTS:
        raise InvalidValue(f"a path has at most {MAX_PATH_POINTS} points, this one has {len(points)}")
    out = []
    for k, p in enumerate(points):
        if not isinstance(p, (list, tuple)) or len(p) != 2:
            raise InvalidValue(f"point {k} of the path is not an [x, z] pair: {p!r:.40}")
        out.append((PATH_COORDINATE.check(p[0]), PATH_COORDINATE.check(p[1])))
    if len({*out}) < 2:
        raise InvalidValue(f"a path needs at least two different points to walk along, this one has {len(set(out))}")
    return out


def parse_point(text: str, coordinate: Bound = SCENE_COORDINATE) -> tuple[float, float]:
    """'3,4' or '3, -1.5' -> (3.0, 4.0): a point [x, z] on the ground, each checked against `coordinate`."""
    x, sep, z = str(text).strip().partition(",")
    if not sep or not x.strip() or not z.strip() or "," in z:
        raise InvalidValue(f"a point on the ground looks like 3,4 (x, z in metres), got {text!r}")
    return coordinate.parse(x), coordinate.parse(z)
