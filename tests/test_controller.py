"""The steering controller on a real database of the sample archive's walks and runs (30 fps).

Headings and paths are measured on the motion the controller produces (forward =
cross(LeftUpLeg - RightUpLeg, +Y)), not on its internal state.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_matching import archive_clips

from engine import quat
from engine.controller import SteeringController, follow_run, parse_steer_schedule, steer_run
from engine.matching import MatchingJoints, database_build_matching_features, facing_heading
from engine.paths import circle_path, path_deviation, path_from_points


@pytest.fixture(scope="module")
def db():
    motions, names, unit = archive_clips("walk", "run")
    return database_build_matching_features(motions, names, unit=unit)


def headings_deg(motion) -> np.ndarray:
    h = np.degrees(facing_heading(motion.positions(), MatchingJoints.of(motion.names)))
    return (h + 180.0) % 360.0 - 180.0


def angle_diff_deg(a, b):
    return (np.asarray(a) - np.asarray(b) + 180.0) % 360.0 - 180.0


def ground(motion, db) -> np.ndarray:
    return motion.positions()[:, motion.index("Hips")][:, [0, 2]] * db.unit


def assert_no_freeze(motion, db, window: int = 8):
    """Every joint position changes every frame, and no `window` frames repeat one pose."""
    p = motion.positions() * db.unit
    step = np.abs(np.diff(p, axis=0)).max(axis=(1, 2))
    assert step.min() > 1e-4, f"frame {int(step.argmin())} repeats the previous pose"
    local = p - p[:, :1]
    spread = np.array([np.ptp(local[i : i + window], axis=0).max() for i in range(len(p) - window)])
    assert spread.min() > 0.02, f"the pose is frozen around frame {int(spread.argmin())}"


def test_parse_steer_schedule():
    s = parse_steer_schedule("0:0, 4:90,8:-90")
    assert [t for t, _ in s] == [0.0, 4.0, 8.0]
    np.testing.assert_allclose([h for _, h in s], np.radians([0, 90, -90]))
    with pytest.raises(ValueError, match="T:H"):
        parse_steer_schedule("0:0,4")


def test_steered_heading_follows_the_schedule(db):
    run = steer_run(db, parse_steer_schedule("0:0,4:90,8:-90"), frames=int(12 * db.fps), seed=0)
    assert run.motion.num_frames == 360 and run.motion.fps == pytest.approx(30.0, rel=1e-3)
    h = headings_deg(run.motion)
    for t, want in ((3.5, 0.0), (7.5, 90.0), (11.5, -90.0)):
        got = h[int(round(t * db.fps))]
        assert abs(angle_diff_deg(got, want)) <= 30.0, (t, want, got)
    # it walked (about 1.2 m/s), and the turns came mostly from the clips, not from sliding
    dist = np.linalg.norm(np.diff(ground(run.motion, db), axis=0), axis=1).sum()
    assert 8.0 < dist < 25.0
    assert run.jumps >= 3
    assert_no_freeze(run.motion, db)


def test_steering_answers_within_a_quarter_second(db):
    ctrl = SteeringController(db, heading=0.0, seed=2)
    for _ in range(45):
        ctrl.step()
    before = ctrl.heading
    ctrl.steer(heading=np.radians(90.0))
    ctrl.step()
    assert ctrl.state().searched  # the goal change forces a decision at once
    for _ in range(int(0.25 * db.fps) - 1):
        ctrl.step()
    turned = np.degrees(ctrl.heading - before)
    assert turned > 10.0, f"turned only {turned:.1f} degrees in 0.25 s"


@pytest.mark.parametrize("turn", ["left", "right"])
def test_following_a_circle_stays_on_it(db, turn):
    path = path_from_points(circle_path(3.0, turn=turn))
    run = follow_run(db, path, frames=int(18 * db.fps), seed=1)
    g = ground(run.motion, db)
    progress = np.nan_to_num(run.path_progress)
    lap = int(np.argmax(progress >= path.length - 0.05)) or len(g)
    assert progress.max() >= path.length - 0.05, "did not finish the lap"
    dev = path_deviation(path, g[:lap], progress[lap - 1])
    assert dev.mean <= 0.3, dev
    assert dev.max <= 0.8, dev
    # it went round: the facing swept a full turn
    h = np.unwrap(np.radians(headings_deg(run.motion.slice(0, lap))))
    assert abs(np.degrees(h[-1] - h[0])) > 300.0
    assert_no_freeze(run.motion.slice(0, lap), db)


def test_speed_changes_gait(db):
    speeds = {}
    for sp in (1.0, 3.2):
        ctrl = SteeringController(db, seed=0, speed=1.2)
        ctrl.steer(speed=sp)
        pts = []
        for _ in range(120):
            ctrl.step()
            pts.append(ctrl.position.copy())
        v = np.linalg.norm(np.diff(np.array(pts)[-45:], axis=0), axis=1) * db.fps
        speeds[sp] = float(v.mean())
    assert speeds[1.0] < 1.8 < 2.4 < speeds[3.2], speeds


def test_transitions_are_blended(db):
    """At a jump the output pose moves no more than the captured motion does in a frame."""
    run = steer_run(db, parse_steer_schedule("0:0,2:120,4:-60,6:170"), frames=240, seed=4)
    jumps = np.flatnonzero(np.diff(run.frames) != 1) + 1
    assert len(jumps) >= 3
    q = run.motion.rotations
    names = run.motion.names
    body = [i for i, n in enumerate(names) if i > 0 and not any(k in n for k in ("Hand", "Finger", "Thumb"))]
    step = np.degrees(quat.angle_between(q[1:, body], q[:-1, body])).max(axis=1)
    raw = db.rotations[:, body]
    same_clip = np.diff(db.clip_of) == 0
    raw_step = np.degrees(quat.angle_between(raw[1:], raw[:-1])).max(axis=1)[same_clip]
    assert step[jumps - 1].max() <= np.percentile(raw_step, 99.9) + 5.0
    # without blending the same jumps would pop: the database poses differ by more
    unblended = np.degrees(quat.angle_between(raw[run.frames[jumps] - 0], db.rotations[run.frames[jumps - 1]][:, body])).max(axis=1)
    assert unblended.max() > step[jumps - 1].max()
