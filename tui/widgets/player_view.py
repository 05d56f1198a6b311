"""A player view: viewport + timeline + status line, its Playback and Camera. The
Player and Synthesis screens each hold one. Time comes from the injected clock."""

from __future__ import annotations

import math

import numpy as np
from rich.text import Text
from textual import events
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.timer import Timer
from textual.widgets import Static

from engine.text import printable

from ..camera import Camera
from ..clock import Clock
from ..messages import FrameShown, PlayItem
from ..playback import Playback
from ..render_thread import RenderRequest, RenderThread
from .timeline import Spans, Timeline
from .viewport import Viewport

TICK = 1 / 30  # the default tick (30 pictures a second)
# the mouse over the picture: a drag orbits (degrees a cell across, a row up or down); shift- or
# right-drag pans, the picture following the pointer; the wheel zooms (a factor a notch)
DRAG_YAW, DRAG_PITCH = 3.0, 5.0
CELL_ASPECT = 0.5  # a cell's width over its height
WHEEL_ZOOM = 1.15
STATUS_SECONDS = 0.1  # while playing, the status line and the timeline move at most this often
# sixel and kitty pictures cost many times a half-block one (docs/benchmarks.md): while playing, a
# new one is asked for only when the last one's CPU time, over this share of a core, has passed
PICTURE_CPU_SHARE = 0.3


class PlayerView(Vertical, can_focus=True):
    DEFAULT_CSS = """
    PlayerView { height: 1fr; }
    PlayerView > #status, PlayerView > #provenance { height: 1; color: $text-muted; }
    PlayerView:focus > Viewport { border: none; }
    """
    BINDINGS = [
        Binding("space", "toggle", "Play/Pause"),
        Binding("x", "stop", "Stop", show=False),
        Binding("l", "loop", "Loop", show=False),
        Binding("comma", "step(-1)", "Step back", show=False),
        Binding("full_stop", "step(1)", "Step", show=False),
        Binding("left_square_bracket", "speed(-1)", "Slower", show=False),
        Binding("right_square_bracket", "speed(1)", "Faster", show=False),
        Binding("home", "seek_fraction(0)", "Start", show=False),
        Binding("end", "seek_fraction(1)", "End", show=False),
        Binding("pageup", "jump(-1)", "Back 10%", show=False),
        Binding("pagedown", "jump(1)", "On 10%", show=False),
        Binding("left", "orbit(-15, 0)", "Orbit", show=False),
        Binding("right", "orbit(15, 0)", "Orbit", show=False),
        Binding("up", "orbit(0, 10)", "Tilt", show=False),
        Binding("down", "orbit(0, -10)", "Tilt", show=False),
        Binding("plus,equals_sign", "zoom(1.25)", "Zoom in", show=False),
        Binding("minus", "zoom(0.8)", "Zoom out", show=False),
        Binding("shift+left", "pan(-0.1, 0)", "Pan", show=False),
        Binding("shift+right", "pan(0.1, 0)", "Pan", show=False),
        Binding("shift+up", "pan(0, 0.1)", "Pan", show=False),
        Binding("shift+down", "pan(0, -0.1)", "Pan", show=False),
        Binding("c", "tracking", "Track", show=False),
        Binding("r", "reset_camera", "Reset camera", show=False),
    ]

    def __init__(
        self, render: RenderThread, clock: Clock, graphics: str = "halfblock", fps: float = 30.0, **kwargs
    ) -> None:
        super().__init__(**kwargs)
        self.tick_seconds = 1.0 / max(1.0, float(fps))  # at most this many pictures a second
        self.render_thread = render
        self.clock = clock
        self.graphics = graphics
        self.item: PlayItem | None = None
        self.playback: Playback | None = None
        self.camera = Camera()
        self._positions: np.ndarray | None = None
        self._height = 1.0
        self._parents = np.zeros(0, dtype=np.int64)
        self._floor = 0.0
        self._still_centre = np.zeros(3)
        self._last_time: float | None = None
        self._serial = 0
        self._shown_frame = -1
        self.highlight: int | None = None  # a joint drawn picked out (the Skeleton screen's selection)
        self._timer: Timer | None = None
        self._ticking = False
        self._stale = False  # a picture is owed (asked for while hidden)
        self._status_time = float("-inf")
        self._drag: tuple[int, int, str] | None = None  # (x, y, "orbit" or "pan") of a mouse drag
        self._next_picture = float("-inf")  # sixel / kitty while playing: no new picture before this

    def compose(self) -> ComposeResult:
        yield Viewport(self.graphics, id="viewport")
        yield Spans(id="spans")
        yield Timeline(id="timeline")
        yield Static(id="status")
        yield Static(id="provenance")  # synthesized motion only: where the frame on screen comes from

    def on_mount(self) -> None:
        self._last_time = self.clock()
        self._timer = self.set_interval(self.tick_seconds, self.tick, pause=True)
        self.app.screen_change_signal.subscribe(self, self._screen_changed)
        self._update_timer()

    # ---- idling: ticks only while playing and in front -----------------------------
    @property
    def in_front(self) -> bool:
        """On the screen in front (not behind another screen, a dialog or the help)."""
        return self.is_attached and self.screen is self.app.screen

    def _screen_changed(self, _screen=None) -> None:
        if self.in_front and self._stale:
            self.show_frame()
        self._update_timer()

    def _update_timer(self) -> None:
        """The tick timer runs only while playing and visible; otherwise the view costs nothing.
        Time stands still while it is hidden (playback goes on from where it was)."""
        run = self.playback is not None and self.playback.playing and self.in_front
        if self._timer is None or run == self._ticking:
            return
        self._ticking = run
        if run:
            self._last_time = self.clock()
            self._timer.reset()
        else:
            self._timer.pause()

    # ---- attributes down --------------------------------------------------------
    def set_highlight(self, joint: int | None) -> None:
        """Attributes down: pick out this joint on the avatar (None: none)."""
        self.highlight = joint
        self.show_frame()

    def set_item(self, item: PlayItem, keep_position: bool = False) -> None:
        motion = item.motion
        self.item = item
        self._positions = motion.positions()
        self._parents = np.asarray(motion.parents)
        if len(motion.end_parents):  # End Sites make heads, hands and toes
            self._positions = np.concatenate([self._positions, motion.end_site_positions()], axis=1)
            self._parents = np.concatenate([self._parents, motion.end_parents])
        self._floor = float(self._positions[:, :, 1].min()) if motion.num_frames else 0.0
        h = float(self._positions[:, :, 1].max() - self._positions[:, :, 1].min()) if motion.num_frames else 1.0
        self._height = max(h, 0.5 * float(motion.size), 1e-6)
        root = self._positions[:, 0]
        self._still_centre = np.array([root[:, 0].mean(), self._positions[:, :, 1].mean(), root[:, 2].mean()])
        if keep_position and self.playback is not None:
            self.playback.extend(motion.num_frames)
            self.playback.fps = motion.fps
        else:
            self.playback = Playback(motion.num_frames, motion.fps)
        self._last_time = self.clock()
        self.query_one("#provenance", Static).display = bool(item.provenance)
        self.query_one(Spans).set_spans(item.spans, motion.num_frames)
        marks = tuple(s.start for s in item.segments[1:])
        self.query_one(Timeline).set_state(self.playback.index, self.playback.num_frames, marks)
        self._shown_frame = -1
        self.show_frame()
        self._update_timer()

    @property
    def frame(self) -> int:
        return self.playback.index if self.playback else 0

    # ---- time -------------------------------------------------------------------
    def tick(self) -> None:
        now = self.clock()
        dt = 0.0 if self._last_time is None else now - self._last_time
        self._last_time = now
        if self.playback is None:
            return
        if self.playback.advance(dt) or self._shown_frame != self.playback.index:
            self.show_frame(playing=True)
        if not self.playback.playing:  # the end, without looping
            self._show_position()
            self._update_timer()

    def show_frame(self, playing: bool = False) -> None:
        """Ask for the picture of the current frame. While playing (`playing`), the status line
        and the timeline follow at most every STATUS_SECONDS: each of them repainted at the
        frame rate costs as much as the picture."""
        pb, item = self.playback, self.item
        if pb is None or item is None or self._positions is None:
            return
        f = pb.index
        self._shown_frame = f
        if not playing or self.clock() - self._status_time >= STATUS_SECONDS:
            self._show_position()
        self.post_message(FrameShown(f))
        if not self.in_front:  # drawn when it is shown again
            self._stale = True
            return
        self._stale = False
        viewport = self.query_one(Viewport)
        if playing and viewport.graphics != "halfblock":
            now = self.clock()
            if now < self._next_picture:
                return
            self._next_picture = now + self.render_thread.cost(viewport) / PICTURE_CPU_SHARE
        pos = self._positions[f]
        tracked = np.array([pos[0, 0], self._still_centre[1], pos[0, 2]])
        centre = tracked if self.camera.tracking else self._still_centre
        w, h = viewport.pixel_size()
        self._serial += 1
        self.render_thread.submit(
            viewport,
            RenderRequest(
                pos,
                self._parents,
                centre,
                self._height,
                self.camera,
                w,
                h,
                self._serial,
                floor=self._floor,
                highlight=self.highlight,
            ),
        )

    def _show_position(self) -> None:
        self._status_time = self.clock()
        if self.playback is not None:
            self.query_one(Timeline).set_state(self.playback.index, self.playback.num_frames)
        self._update_status()

    def _update_status(self) -> None:
        pb, item = self.playback, self.item
        if pb is None or item is None:
            return
        state = "▶" if pb.playing else "⏸"
        seg = item.segment_at(pb.index)
        where = f" {printable(seg.clip)}:{seg.source_frame + pb.index - seg.start}" if seg else ""
        t = Text()
        t.append(
            f"{state} frame {pb.index + 1}/{pb.num_frames}  {pb.index / pb.fps:6.2f}s  x{pb.speed:g}"
            f"{'  loop' if pb.loop else ''}  "
        )
        t.append(where)
        t.append(f"  {self.camera.describe()}")
        self.query_one("#status", Static).update(t, layout=False)  # one line: no layout per frame
        if item.provenance and pb.index < len(item.provenance):
            _, clip, clip_frame, labels, blend = item.provenance[pb.index]
            p = Text(no_wrap=True, overflow="ellipsis")
            p.append(f"from {printable(clip)}", style="cyan")
            p.append(f" frame {clip_frame}")
            p.append(f" · {printable(labels.replace(';', ', '))}" if labels else " · no label")
            p.append(" · blended" if blend else "", style="yellow")
            self.query_one("#provenance", Static).update(p, layout=False)

    def on_timeline_seek(self, message: Timeline.Seek) -> None:
        if self.playback:
            self.playback.seek(message.frame)
            self.show_frame()

    def on_resize(self) -> None:
        self.call_after_refresh(self.show_frame)

    # ---- actions ----------------------------------------------------------------
    def action_toggle(self) -> None:  # type: ignore[override]  # our play/pause, not DOMNode's toggle(attribute)
        if self.playback:
            self.playback.toggle()
            self._last_time = self.clock()
            self._show_position()
            if not self.playback.playing and self.query_one(Viewport).graphics != "halfblock":
                self.show_frame()  # paused: the picture of the frame shown (one may have been skipped)
            self._update_timer()

    def action_stop(self) -> None:
        if self.playback:
            self.playback.stop()
            self.show_frame()
            self._update_timer()

    def action_loop(self) -> None:
        if self.playback:
            self.playback.loop = not self.playback.loop
            self._update_status()

    def action_step(self, frames: int) -> None:
        if self.playback:
            self.playback.step(frames)
            self.show_frame()
            self._update_timer()

    def action_speed(self, direction: int) -> None:
        if self.playback:
            self.playback.faster(direction)
            self._update_status()

    def action_seek_fraction(self, fraction: float) -> None:
        if self.playback:
            self.playback.seek(fraction * (self.playback.num_frames - 1))
            self.show_frame()

    def action_jump(self, direction: int) -> None:
        if self.playback:
            self.playback.seek(self.playback.index + direction * max(1, self.playback.num_frames // 10))
            self.show_frame()

    def _camera(self, camera: Camera) -> None:
        self.camera = camera
        self.show_frame()

    def action_orbit(self, yaw: float, pitch: float) -> None:
        self._camera(self.camera.orbit(math.radians(yaw), math.radians(pitch)))

    def action_zoom(self, factor: float) -> None:
        self._camera(self.camera.zoomed(factor))

    def action_pan(self, dx: float, dy: float) -> None:
        self._camera(self.camera.panned(dx, dy))

    def action_tracking(self) -> None:
        self._camera(self.camera.toggled_tracking())

    def action_reset_camera(self) -> None:
        self._camera(Camera())

    # ---- the mouse over the picture (terminals report it over SSH too) -------------------
    def _over_picture(self, event: events.MouseEvent) -> bool:
        return self.query_one(Viewport).region.contains(event.screen_x, event.screen_y)

    def on_mouse_down(self, event: events.MouseDown) -> None:
        if not self._over_picture(event):
            return
        event.stop()
        mode = "pan" if event.shift or event.button in (2, 3) else "orbit"
        self._drag = (event.screen_x, event.screen_y, mode)
        self.capture_mouse()

    def on_mouse_move(self, event: events.MouseMove) -> None:
        if self._drag is None:
            return
        event.stop()
        x, y, mode = self._drag
        dx, dy = event.screen_x - x, event.screen_y - y
        if not (dx or dy):
            return
        self._drag = (event.screen_x, event.screen_y, mode)
        if mode == "pan":  # the picture follows the pointer: a row is 1/height of the view
            rows = max(1, self.query_one(Viewport).size.height)
            self.action_pan(-dx * CELL_ASPECT / rows, dy / rows)
        else:
            self.action_orbit(dx * DRAG_YAW, -dy * DRAG_PITCH)

    def on_mouse_up(self, event: events.MouseUp) -> None:
        if self._drag is not None:
            event.stop()
            self._drag = None
            self.release_mouse()

    def on_mouse_scroll_up(self, event: events.MouseScrollUp) -> None:
        if self._over_picture(event):
            event.stop()
            self.action_zoom(WHEEL_ZOOM)

    def on_mouse_scroll_down(self, event: events.MouseScrollDown) -> None:
        if self._over_picture(event):
            event.stop()
            self.action_zoom(1 / WHEEL_ZOOM)
