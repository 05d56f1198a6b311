"""The steering controller: motion matching towards a desired heading and speed, or along a path.

One `SteeringController` per avatar (it has a lifecycle: state carried frame to
frame). Each `step()` plays one database frame:

1. A *simulation* point (Holden's "simulation bone") runs on critically damped
   springs towards the goal: velocity towards speed x heading, facing towards the
   heading; in path mode, heading towards a lookahead point on the path.
2. Every `search_interval` frames, at once when the goal changes, and whenever the
   clip ends, the controller builds a query (the current frame's foot/hip features
   plus the predicted trajectory in character space) and searches the
   MatchingDatabase. It jumps only when the best frame beats carrying on.
3. Jumps are hidden by engine.blend's inertialization (the synthesis issue's blend):
   the offset between the frame that would have played and the new one, and their
   velocity difference, decay to zero over `blend_time` along its quintic.
4. The character's world ground position and facing advance by the played frame's
   own root motion, then are pulled a bounded amount towards the simulation point
   (Holden's adjustment and clamping), so steering is exact even where the
   database holds few turns.

Angles are radians inside, heading = atan2(forward_x, forward_z).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import blend, quat
from .matching import (
    TRAJECTORY_TIMES,
    MatchingDatabase,
    frame_cost,
    matching_search,
    rotate_ground,
    trajectory_query,
    wrap_angle,
)
from .motion import Motion
from .paths import Path, path_heading_at, path_point_at, path_project_near

LN2 = float(np.log(2.0))


@dataclass(frozen=True)
class ControllerSettings:
    search_interval: int = 6  # frames between searches (0.2 s at 30 fps); a goal change searches at once
    blend_time: float = 1.0 / 3.0  # s, engine.blend's inertialization window (the database default)
    simulation_halflife: float = 0.27  # s, the simulation point's velocity spring
    turn_halflife: float = 0.2  # s, its facing spring
    adjust_halflife: float = 0.2  # s, character pulled towards the simulation
    max_adjust_turn: float = np.radians(120.0)  # rad/s of facing correction at most
    adjust_position_ratio: float = 0.25  # position correction at most this x the character's own speed
    max_lag: float = 0.25  # m, the character is never farther than this from the simulation point
    adjust_position_when_steering: bool = False  # in heading mode the simulation follows the character instead
    transition_cost: float = 0.0  # added to a jump's cost: > 0 prefers carrying on
    ignore_surrounding: int = 10  # frames of the current clip a search skips around the current frame
    lookahead: float = 1.0  # s of walking ahead on a path for the pursued point (at least 0.6 m)
    speed_min: float = 0.0
    speed_max: float = 4.0


@dataclass(frozen=True)
class ControllerState:
    """What a screen or a test reads after a step."""

    frame: int
    position: np.ndarray  # (2,) character ground x, z (m)
    heading: float  # character facing
    desired_heading: float
    desired_speed: float
    simulation_position: np.ndarray
    simulation_heading: float
    searched: bool
    jumped: bool
    path_progress: float | None
    path_done: bool


def halflife_to_damping(halflife: float) -> float:
    return 4.0 * LN2 / max(halflife, 1e-5)


def spring_velocity_step(pos, vel, acc, desired_vel, halflife: float, dt: float):
    """Holden's spring character controller: exact update of position, velocity and
    acceleration towards a desired velocity (dt may be an array of times, e.g. (3, 1))."""
    y = halflife_to_damping(halflife) / 2.0
    j0 = vel - desired_vel
    j1 = acc + j0 * y
    e = np.exp(-y * dt)
    new_pos = e * (((-j1) / (y * y)) + ((-j0 - j1 * dt) / y)) + (j1 / (y * y)) + j0 / y + desired_vel * dt + pos
    new_vel = e * (j0 + j1 * dt) + desired_vel
    new_acc = e * (acc - j1 * y * dt)
    return new_pos, new_vel, new_acc


def spring_angle_step(angle: float, angvel: float, goal: float, halflife: float, dt: float) -> tuple[float, float]:
    """Critically damped spring of an angle towards `goal` (the short way round)."""
    y = halflife_to_damping(halflife) / 2.0
    j0 = float(wrap_angle(angle - goal))
    j1 = angvel + j0 * y
    e = np.exp(-y * dt)
    return goal + e * (j0 + j1 * dt), e * (angvel - j1 * y * dt)


def blend_track(db: MatchingDatabase) -> blend.RootTrack:
    """engine.blend's per-frame root description, in this controller's terms: joint 0
    blends as the hips' rotation in character space, the height as the hips' height."""
    first = np.zeros(db.num_frames, dtype=bool)
    first[db.range_starts] = True
    zeros = np.zeros(db.num_frames)
    return blend.RootTrack(db.heading, db.ground, db.hips_height, db.hips_relative, np.zeros((db.num_frames, 2)), zeros, first)


class SteeringController:
    """Plays a MatchingDatabase frame by frame towards a goal."""

    def __init__(
        self,
        db: MatchingDatabase,
        settings: ControllerSettings | None = None,
        *,
        start_frame: int | None = None,
        position=(0.0, 0.0),
        heading: float = 0.0,
        speed: float = 1.2,
        seed: int = 0,
    ):
        self.db = db
        self.settings = settings or ControllerSettings()
        self.dt = 1.0 / db.fps
        rng = np.random.default_rng(seed)
        if start_frame is None:
            start_frame = self._start_frame_for(speed, rng)
        self.frame = int(start_frame)
        self.position = np.array(position, dtype=float)
        self.heading = float(heading)
        self.desired_heading = float(heading)
        self.desired_speed = float(speed)
        self.sim_position = self.position.copy()
        fwd = np.array([np.sin(heading), np.cos(heading)])
        self.sim_velocity = fwd * self._frame_speed(self.frame)
        self.sim_acceleration = np.zeros(2)
        self.sim_heading = float(heading)
        self.sim_angular_velocity = 0.0
        J = db.rotations.shape[1]
        self._track = blend_track(db)
        self._blend_frames = max(0, int(round(self.settings.blend_time * db.fps)))
        self._offset = blend.Offset.none(J)  # the running inertialization (engine.blend)
        self._since_jump = 10**6  # frames since it began
        self._sway0 = np.zeros((2, 2))  # the same for the hips' sway off the ground track: (x0, v0)
        self.frames_since_search = 0
        self.force_search = True
        self.path: Path | None = None
        self.path_progress = 0.0
        self.path_done = False
        self.num_searches = 0
        self.num_jumps = 0
        # how much of the motion came from the clips and how much from the adjustment (for docs and screens)
        self.turn_from_clips = 0.0
        self.turn_from_adjustment = 0.0
        self.distance_from_clips = 0.0
        self.distance_from_adjustment = 0.0
        self._last_searched = False
        self._last_jumped = False
        self._last_step = 0.0

    # ---- goals ------------------------------------------------------------------
    def steer(self, heading: float | None = None, speed: float | None = None) -> None:
        """Hold a heading (radians) at a speed (m/s); leaves path mode."""
        s = self.settings
        if heading is not None:
            self.desired_heading = float(wrap_angle(heading))
        if speed is not None:
            self.desired_speed = float(np.clip(speed, s.speed_min, s.speed_max))
        self.path = None
        self.force_search = True

    def follow(self, path: Path, speed: float | None = None) -> None:
        """Walk along a path (from the point nearest the character)."""
        self.path = path
        self.path_progress = path_project_near(path, self.position, 0.0, 2.0)[0]
        self.path_done = False
        if speed is not None:
            self.desired_speed = float(np.clip(speed, self.settings.speed_min, self.settings.speed_max))
        self.force_search = True

    # ---- one frame ------------------------------------------------------------------
    def step(self) -> tuple[np.ndarray, np.ndarray]:
        """Advance one frame; returns (local rotations (J, 4), root position (3,) in the
        database's file units)."""
        db, s, dt = self.db, self.settings, self.dt
        self._update_path_goal()
        self._update_simulation(dt)
        searched = jumped = False
        nxt = self.frame + 1
        at_end = nxt >= db.range_stop_of(self.frame)
        self.frames_since_search += 1
        if self.force_search or at_end or self.frames_since_search >= s.search_interval:
            searched = True
            self.num_searches += 1
            self.frames_since_search = 0
            self.force_search = False
            query = self.query()
            best = matching_search(db, query, current=self.frame, ignore_surrounding=s.ignore_surrounding)
            carry_on = np.inf if at_end else frame_cost(db, nxt, query)
            if best.cost + s.transition_cost < carry_on:
                # at a clip's end nothing follows: blend from the frame shown now
                self._transition(src=self.frame if at_end else nxt, dst=best.frame)
                jumped = True
                self.num_jumps += 1
                nxt = best.frame
        self._advance_root(nxt, jumped)
        if not jumped:
            self._since_jump = min(self._since_jump + 1, 10**6)
        self.frame = nxt
        self._adjust_towards_simulation(dt)
        pose = self._pose()
        self._last_searched, self._last_jumped = searched, jumped
        return pose

    def state(self) -> ControllerState:
        return ControllerState(
            frame=self.frame,
            position=self.position.copy(),
            heading=self.heading,
            desired_heading=self.desired_heading,
            desired_speed=self.desired_speed,
            simulation_position=self.sim_position.copy(),
            simulation_heading=self.sim_heading,
            searched=self._last_searched,
            jumped=self._last_jumped,
            path_progress=self.path_progress if self.path is not None else None,
            path_done=self.path_done,
        )

    # ---- the query ---------------------------------------------------------------
    def predicted_trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """World (3, 2) positions and (3,) headings the simulation point will have at TRAJECTORY_TIMES."""
        s = self.settings
        if self.path is not None and not self.path_done:
            speed = self.desired_speed
            ss = self.path_progress + speed * np.asarray(TRAJECTORY_TIMES)
            pts = path_point_at(self.path, ss)
            # the path's points, but starting from where the simulation point is now
            lead = self.sim_position - path_point_at(self.path, self.path_progress)
            fade = 1.0 - np.asarray(TRAJECTORY_TIMES)[:, None]
            return pts + lead * fade, path_heading_at(self.path, ss)
        # the springs' exact solutions, evaluated at the three times at once (the goal is held)
        t = np.asarray(TRAJECTORY_TIMES)
        pos, _, _ = spring_velocity_step(self.sim_position, self.sim_velocity, self.sim_acceleration,
                                         self._desired_velocity(), s.simulation_halflife, t[:, None])
        ang, _ = spring_angle_step(self.sim_heading, self.sim_angular_velocity, self.desired_heading, s.turn_halflife, t)
        return pos, ang

    def query(self) -> np.ndarray:
        """The normalised query for the current state."""
        db = self.db
        pos, hdg = self.predicted_trajectory()
        local_pos = rotate_ground(pos - self.position, -self.heading)
        local_hdg = wrap_angle(hdg - self.heading)
        raw = db.denormalise(db.features[self.frame])
        return db.normalise(trajectory_query(raw, local_pos, local_hdg))

    # ---- internals ------------------------------------------------------------------
    def _start_frame_for(self, speed: float, rng) -> int:
        """A searchable frame walking forward near `speed`, picked with the seed."""
        db = self.db
        q = trajectory_query(
            db.denormalise(db.features[db.tree_rows[0]]),
            np.array([[0.0, speed * t] for t in TRAJECTORY_TIMES]),
            np.zeros(3),
        )
        qn = db.normalise(q)
        _, idx = db.tree.query(qn.astype(np.float32), k=min(8, len(db.tree_rows)))
        idx = np.atleast_1d(idx)
        return int(db.tree_rows[idx[rng.integers(len(idx))]])

    def _frame_speed(self, frame: int) -> float:
        db = self.db
        a = frame if frame + 1 < db.range_stop_of(frame) else frame - 1
        return float(np.linalg.norm(db.ground[a + 1] - db.ground[a]) * db.fps)

    def _desired_velocity(self) -> np.ndarray:
        h = self.desired_heading
        return self.desired_speed * np.array([np.sin(h), np.cos(h)])

    def _update_path_goal(self) -> None:
        if self.path is None or self.path_done:
            return
        path, s = self.path, self.settings
        window = max(2.0, 4.0 * self.desired_speed * self.dt * s.search_interval + 1.0)
        # progress follows the simulation point (the character is kept near it)
        self.path_progress = max(self.path_progress, path_project_near(path, self.sim_position, self.path_progress, window)[0])
        if self.path_progress >= path.length - 0.05:
            self.path_done = True
            self.desired_speed = 0.0
            self.force_search = True
            return
        ahead = max(0.6, s.lookahead * self.desired_speed)
        target = path_point_at(path, min(self.path_progress + ahead, path.length))
        d = target - self.sim_position
        if np.linalg.norm(d) > 1e-6:
            self.desired_heading = float(np.arctan2(d[0], d[1]))

    def _update_simulation(self, dt: float) -> None:
        s = self.settings
        self.sim_position, self.sim_velocity, self.sim_acceleration = spring_velocity_step(
            self.sim_position, self.sim_velocity, self.sim_acceleration, self._desired_velocity(), s.simulation_halflife, dt
        )
        self.sim_heading, self.sim_angular_velocity = spring_angle_step(
            self.sim_heading, self.sim_angular_velocity, self.desired_heading, s.turn_halflife, dt
        )
        self.sim_heading = float(wrap_angle(self.sim_heading))

    def _transition(self, src: int, dst: int) -> None:
        """Inertialize from database frame `src` (what would have played) to `dst`, with
        engine.blend.jump_offset: the jump i -> dst with i + 1 = src."""
        db, n = self.db, self._blend_frames
        if n <= 0:
            return
        i = src - 1
        s_prev = self._since_jump + 1
        self._offset = blend.jump_offset(db.rotations, self._track, self._offset, s_prev, n, i, dst)
        o = db.hips_offset
        shown = lambda f, s: o[f] + blend.quintic(self._sway0[0], self._sway0[1], s, n)  # noqa: E731
        old_next, old_prev = shown(i + 1, s_prev), shown(i, s_prev - 1)
        self._sway0 = np.stack((old_next - o[dst], (old_next - old_prev) - (o[dst + 1] - o[dst])))
        self._since_jump = 0

    def _advance_root(self, nxt: int, jumped: bool) -> None:
        """Move the character by the root motion of the frame it now plays."""
        db = self.db
        a = nxt - 1
        if a < db.range_starts[db.clip_of[nxt]]:
            a, nxt = nxt, nxt + 1  # first frame of a clip: borrow the next step's motion
            if nxt >= db.range_stop_of(a):
                return
        d_local = rotate_ground(db.ground[nxt] - db.ground[a], -db.heading[a])
        self.position = self.position + rotate_ground(d_local, self.heading)
        turn = float(db.heading[nxt] - db.heading[a])
        self.heading = float(wrap_angle(self.heading + turn))
        self._last_step = float(np.linalg.norm(d_local))
        self.turn_from_clips += abs(turn)
        self.distance_from_clips += self._last_step

    def _adjust_towards_simulation(self, dt: float) -> None:
        s = self.settings
        if self.path is None and not s.adjust_position_when_steering:
            # steering by heading: only the facing is corrected; the simulation point
            # is synchronised to where the character really is
            self.sim_position = self.position.copy()
        k = 1.0 - np.exp(-LN2 * dt / s.adjust_halflife)
        # facing
        dh = float(wrap_angle(self.sim_heading - self.heading))
        turn = np.clip(dh * k, -s.max_adjust_turn * dt, s.max_adjust_turn * dt)
        self.heading = float(wrap_angle(self.heading + turn))
        self.turn_from_adjustment += abs(float(turn))
        before = self.position.copy()
        # position: bounded by the character's own step, then clamped to max_lag
        d = self.sim_position - self.position
        move = d * k
        limit = s.adjust_position_ratio * max(self._last_step, 0.2 * dt)  # a standing character drifts <= ratio x 0.2 m/s
        n = np.linalg.norm(move)
        if n > limit:
            move *= limit / n
        self.position = self.position + move
        d = self.sim_position - self.position
        n = np.linalg.norm(d)
        if n > s.max_lag:
            self.position = self.sim_position - d * (s.max_lag / n)
        self.distance_from_adjustment += float(np.linalg.norm(self.position - before))
        if self.path is None and not s.adjust_position_when_steering:
            self.sim_position = self.position.copy()

    def _pose(self) -> tuple[np.ndarray, np.ndarray]:
        db, n = self.db, self._blend_frames
        f = self.frame
        rot = blend.local_pose(db.rotations, self._track, f)
        height = float(db.hips_height[f])
        sway = db.hips_offset[f]
        if self._since_jump < n:
            rot, height = blend.apply_offset(self._offset, self._since_jump, n, rot, height)
            sway = sway + blend.quintic(self._sway0[0], self._sway0[1], self._since_jump, n)
        rot[0] = quat.mul(quat.from_yaw(self.heading), rot[0])
        rot = quat.normalize(rot)
        xz = self.position + rotate_ground(sway, self.heading)
        root = np.array([xz[0], float(height), xz[1]]) / db.unit
        return rot, root


@dataclass(frozen=True)
class SteeringRun:
    """A recorded controller run: the motion plus per-frame state for checks and plots."""

    motion: Motion
    positions: np.ndarray  # (F, 2) character ground positions (m)
    headings: np.ndarray  # (F,) character facing
    desired_headings: np.ndarray  # (F,)
    frames: np.ndarray  # (F,) database frame played
    jumps: int
    searches: int
    path_progress: np.ndarray | None = field(default=None)


def parse_steer_schedule(text: str) -> list[tuple[float, float]]:
    """'0:0,4:90,8:-90' -> [(0.0, 0.0), (4.0, pi/2), (8.0, -pi/2)]: from T seconds hold H degrees."""
    out = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        try:
            t, h = part.split(":")
            out.append((float(t), float(np.radians(float(h)))))
        except ValueError:
            raise ValueError(f"--steer wants T:H pairs (seconds:degrees) separated by commas, got {part!r}") from None
    if not out:
        raise ValueError("--steer needs at least one T:H pair")
    return sorted(out)


def _record(ctrl: SteeringController, frames: int, on_frame=None) -> SteeringRun:
    db = ctrl.db
    J = db.rotations.shape[1]
    rots = np.empty((frames, J, 4))
    roots = np.empty((frames, 3))
    pos = np.empty((frames, 2))
    hdg = np.empty(frames)
    des = np.empty(frames)
    fr = np.empty(frames, dtype=np.int64)
    prog = np.full(frames, np.nan)
    for i in range(frames):
        if on_frame is not None:
            on_frame(i, ctrl)
        rots[i], roots[i] = ctrl.step()
        pos[i], hdg[i], des[i], fr[i] = ctrl.position, ctrl.heading, ctrl.desired_heading, ctrl.frame
        if ctrl.path is not None:
            prog[i] = ctrl.path_progress
    motion = db.template.replace(rotations=quat.unroll(rots, axis=0), root=roots, frame_time=1.0 / db.fps, warnings=())
    return SteeringRun(motion, pos, hdg, des, fr, ctrl.num_jumps, ctrl.num_searches, prog if ctrl.path is not None else None)


def steer_run(db: MatchingDatabase, schedule: list[tuple[float, float]], frames: int, *, speed: float = 1.2, seed: int = 0, settings: ControllerSettings | None = None) -> SteeringRun:
    """Play `frames` frames holding each (time s, heading rad) of `schedule` from its time on."""
    first = schedule[0][1] if schedule and schedule[0][0] <= 0.0 else 0.0
    ctrl = SteeringController(db, settings, heading=first, speed=speed, seed=seed)
    times = [t for t, _ in schedule]

    def on_frame(i, c):
        t = i / db.fps
        k = int(np.searchsorted(times, t + 1e-9, side="right")) - 1
        if k >= 0 and abs(wrap_angle(schedule[k][1] - c.desired_heading)) > 1e-9:
            c.steer(heading=schedule[k][1])

    return _record(ctrl, frames, on_frame)


def follow_run(db: MatchingDatabase, path: Path, frames: int, *, speed: float = 1.2, seed: int = 0, settings: ControllerSettings | None = None) -> SteeringRun:
    """Play `frames` frames walking `path` from its first point, facing along it."""
    start = path.points[0]
    heading = float(path_heading_at(path, 0.0))
    ctrl = SteeringController(db, settings, position=start, heading=heading, speed=speed, seed=seed)
    ctrl.follow(path)
    return _record(ctrl, frames)


def scripted_run(source, *, steer: str | None = None, follow=None, frames: int, seed: int = 0, speed: float = 1.2) -> tuple[SteeringRun, list[str]]:
    """What `avatar synth DB --steer ... | --follow PATH.json` runs: `source` is a motion
    database (engine.database.Database), a MatchingDatabase or [(name, Motion)]; `follow` a
    Path, a list of [x, z] points or a JSON file name. Returns the run and report lines."""
    from .matching import matching_database_for
    from .paths import load_path, path_deviation, path_from_points

    if (steer is None) == (follow is None):
        raise ValueError("give exactly one of steer and follow")
    if frames < 1:
        raise ValueError("frames must be at least 1")
    db = matching_database_for(source)
    lines = [f"steering database: {db.num_frames} frames, {len(db.range_starts)} clips (with mirrors), {db.fps:g} fps"]
    if steer is not None:
        schedule = parse_steer_schedule(steer)
        run = steer_run(db, schedule, frames, speed=speed, seed=seed)
        from .matching import MatchingJoints, facing_heading

        measured = facing_heading(run.motion.positions(), MatchingJoints.of(run.motion.names))  # of the output itself
        for k, (t, h) in enumerate(schedule):
            end = schedule[k + 1][0] if k + 1 < len(schedule) else frames / db.fps
            f = min(int(round((end - 0.5) * db.fps)), frames - 1)
            if f >= 0 and end > t:
                got = float(np.degrees(wrap_angle(measured[f])))
                lines.append(f"hold {np.degrees(h):.0f} deg from {t:g} s: heading {got:.1f} deg at {f / db.fps:.2f} s")
    else:
        path = follow
        if isinstance(path, (str, bytes)) or hasattr(path, "__fspath__"):
            path = load_path(path)
        elif not isinstance(path, Path):
            path = path_from_points(path)
        run = follow_run(db, path, frames, speed=speed, seed=seed)
        prog = run.path_progress
        done = np.flatnonzero(np.nan_to_num(prog) >= path.length - 0.05)
        upto = int(done[0]) + 1 if len(done) else frames
        d = path_deviation(path, run.positions[:upto], float(np.nan_to_num(prog)[upto - 1]))
        lines.append(f"path {path.length:.2f} m: covered {100 * d.final_progress:.0f}% in {upto / db.fps:.2f} s; "
                     f"distance from the path mean {d.mean:.3f} m, max {d.max:.3f} m")
    lines.append(f"{run.jumps} jumps in {run.searches} searches over {frames} frames")
    return run, lines


__all__ = [
    "scripted_run",
    "ControllerSettings", "ControllerState", "SteeringController", "SteeringRun", "parse_steer_schedule",
    "steer_run", "follow_run", "spring_velocity_step", "spring_angle_step", "halflife_to_damping",
]
