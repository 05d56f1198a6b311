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
3. Jumps are hidden by engine.synthesis.blend's inertialization (the synthesis issue's blend):
   the offset between the frame that would have played and the new one, and their
   velocity difference, decay to zero over `blend_time` along its quintic.
4. The character's world ground position and facing advance by the played frame's
   own root motion, then are pulled a bounded amount towards the simulation point
   (Holden's adjustment and clamping), so steering is exact even where the
   database holds few turns.
5. While a blend fades or a correction acted, feet planted in the clips are held
   where they were (engine.synthesis.blend.foot_hold_step, synthesis's foot hold): the
   character's position absorbs the slide, the max_lag bound applied again after it.

Angles are radians inside, heading = atan2(forward_x, forward_z). The springs, the
path goal and the query are free functions in engine/control/goal.py; scripted runs
(`avatar synth --steer / --follow`) are engine/control/runs.py. Every name stays
importable from here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from engine import quat
from engine.synthesis import blend

from .goal import (
    LN2,
    ControllerSettings,
    controller_feet,
    desired_velocity,
    frame_ground_speed,
    path_goal,
    predicted_trajectory,
    spring_angle_step,
    spring_velocity_step,
    start_frame_for,
    steering_query,
)
from .matching import MatchingDatabase, SearchResult, frame_cost, matching_search, rotate_ground, wrap_angle
from .paths import Path, path_project_near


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


def blend_track(db: MatchingDatabase) -> blend.RootTrack:
    """engine.synthesis.blend's per-frame root description, in this controller's terms: joint 0
    blends as the hips' rotation in character space, the height as the hips' height."""
    first = np.zeros(db.num_frames, dtype=bool)
    first[db.range_starts] = True
    zeros = np.zeros(db.num_frames)
    return blend.RootTrack(
        db.heading, db.ground, db.hips_height, db.hips_relative, np.zeros((db.num_frames, 2)), zeros, first
    )


#: what playing on costs, in the search's units, when the next frame is not of the action asked for
WANT_COST = 1e3


def _search_rows(db: MatchingDatabase, rows: np.ndarray, query: np.ndarray, current: int, ignore: int) -> SearchResult:
    """matching_search among `rows` only (a full numpy scan: an action's frames)."""
    d = ((db.features[rows] - np.asarray(query, dtype=np.float32)) ** 2).sum(axis=1)
    near = (db.clip_of[rows] == db.clip_of[current]) & (np.abs(rows - current) < ignore)
    d = np.where(near, np.inf, d) if not near.all() else d
    n = int(np.argmin(d))
    return SearchResult(int(rows[n]), float(d[n]))


class SteeringController:
    """Plays a MatchingDatabase frame by frame towards a goal."""

    def __init__(
        self,
        db: MatchingDatabase,
        settings: ControllerSettings | None = None,
        *,
        start_frame: int | None = None,
        position: npt.ArrayLike = (0.0, 0.0),
        heading: float = 0.0,
        speed: float = 1.2,
        seed: int = 0,
    ) -> None:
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
        self._offset = blend.Offset.none(J)  # the running inertialization (engine.synthesis.blend)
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
        self._feet = controller_feet(db) if self.settings.foot_lock else None
        self._feet_points: np.ndarray | None = None  # the feet of the frame shown last, once computed (foot locking)
        self._shown_frame = self.frame
        self._corrected = False
        self._last_pose: tuple[np.ndarray, np.ndarray] | None = None
        self.wanted: np.ndarray | None = None  # (N,) bool: frames of the action asked for (want)
        self._wanted_rows: np.ndarray | None = None

    def want(self, frames: np.ndarray | None) -> None:
        """Prefer the frames where `frames` (N,) bool holds (an action's label, where and what
        combined): searches land only on them and leaving them costs WANT_COST; None: any."""
        if frames is None or (self.wanted is not None and frames is self.wanted):
            self.wanted = frames
            if frames is None:
                self._wanted_rows = None
            return
        self.wanted = np.asarray(frames, bool)
        rows = self.db.tree_rows[self.wanted[self.db.tree_rows]]
        self._wanted_rows = rows if len(rows) else None
        if not self.wanted[self.frame]:
            self.force_search = True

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
            if self._wanted_rows is not None:
                best = _search_rows(db, self._wanted_rows, query, self.frame, s.ignore_surrounding)
            else:
                best = matching_search(db, query, current=self.frame, ignore_surrounding=s.ignore_surrounding)
            carry_on = np.inf if at_end else frame_cost(db, nxt, query)
            if self.wanted is not None and not at_end and not self.wanted[nxt]:
                carry_on += WANT_COST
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
        pose = self._hold_feet(self._pose())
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
        return predicted_trajectory(
            self.settings,
            self.sim_position,
            self.sim_velocity,
            self.sim_acceleration,
            self.sim_heading,
            self.sim_angular_velocity,
            self.desired_heading,
            self.desired_speed,
            path=self.path if not self.path_done else None,
            path_progress=self.path_progress,
        )

    def query(self) -> np.ndarray:
        """The normalised query for the current state."""
        pos, hdg = self.predicted_trajectory()
        return steering_query(self.db, self.frame, self.position, self.heading, pos, hdg)

    # ---- internals ------------------------------------------------------------------
    def _start_frame_for(self, speed: float, rng: np.random.Generator) -> int:
        """A searchable frame walking forward near `speed`, picked with the seed."""
        return start_frame_for(self.db, speed, rng)

    def _frame_speed(self, frame: int) -> float:
        return frame_ground_speed(self.db, frame)

    def _desired_velocity(self) -> np.ndarray:
        return desired_velocity(self.desired_heading, self.desired_speed)

    def _update_path_goal(self) -> None:
        if self.path is None or self.path_done:
            return
        self.path_progress, done, heading = path_goal(
            self.path, self.settings, self.sim_position, self.path_progress, self.desired_speed, self.dt
        )
        if done:
            self.path_done = True
            self.desired_speed = 0.0
            self.force_search = True
        elif heading is not None:
            self.desired_heading = heading

    def _update_simulation(self, dt: float) -> None:
        s = self.settings
        self.sim_position, self.sim_velocity, self.sim_acceleration = spring_velocity_step(
            self.sim_position,
            self.sim_velocity,
            self.sim_acceleration,
            self._desired_velocity(),
            s.simulation_halflife,
            dt,
        )
        self.sim_heading, self.sim_angular_velocity = spring_angle_step(
            self.sim_heading, self.sim_angular_velocity, self.desired_heading, s.turn_halflife, dt
        )
        self.sim_heading = float(wrap_angle(self.sim_heading))

    def _transition(self, src: int, dst: int) -> None:
        """Inertialize from database frame `src` (what would have played) to `dst`, with
        engine.synthesis.blend.jump_offset: the jump i -> dst with i + 1 = src."""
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
        limit = s.adjust_position_ratio * max(
            self._last_step, 0.2 * dt
        )  # a standing character drifts <= ratio x 0.2 m/s
        n = np.linalg.norm(move)
        if n > limit:
            move *= limit / n
        self.position = self.position + move
        self._clamp_lag()
        self.distance_from_adjustment += float(np.linalg.norm(self.position - before))
        self._corrected = float(turn) != 0.0 or bool(np.any(self.position != before))
        if self.path is None and not s.adjust_position_when_steering:
            self.sim_position = self.position.copy()

    def _clamp_lag(self) -> np.ndarray:
        """Never farther than max_lag from the simulation point: the ground move (2,) it took."""
        d = self.sim_position - self.position
        n = np.linalg.norm(d)
        if n <= self.settings.max_lag:
            return np.zeros(2)
        to = self.sim_position - d * (self.settings.max_lag / n)
        move, self.position = to - self.position, to
        return move

    def _hold_feet(self, pose: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """engine.synthesis.blend's foot hold, the one synthesis uses: while a blend fades or a
        correction turned or moved the character, feet planted at both the database frame
        shown before and this one stay where they were, and the character's ground position
        absorbs it. A turn then pivots about the planted foot, and the position correction
        acts only while no foot is planted; the max_lag bound still holds after the hold."""
        prev, self._shown_frame = self._shown_frame, self.frame
        last, self._last_pose = self._last_pose, pose
        blending = 1 <= self._since_jump < self._blend_frames
        if self._feet is None or last is None or not (blending or self._corrected):
            self._feet_points = None
            return pose
        if self._feet_points is None:  # the previous frame's feet (kept from the last step when it held them)
            self._feet_points = blend.foot_points(self._feet, *last)
        rot, root = pose
        corr, self._feet_points = blend.foot_hold_step(self._feet, self._feet_points, rot, root, self.frame, prev)
        self.position = self.position + corr * self.db.unit
        lag = self._clamp_lag() / self.db.unit  # the hold may undo the position correction: keep the bound
        corr = corr + lag
        self._feet_points = self._feet_points + lag
        if self.path is None and not self.settings.adjust_position_when_steering:
            self.sim_position = self.position.copy()
        self._last_pose = (rot, root + np.array([corr[0], 0.0, corr[1]]))
        return self._last_pose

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
