import numpy as np
import pytest
from scipy.spatial.transform import Rotation as R

from engine import quat
from engine.conventions import EULER_ORDERS

rng = np.random.default_rng(7)


def same_rotation(a, b):
    return np.abs(np.abs(np.sum(a * b, axis=-1)) - 1.0).max()


@pytest.mark.parametrize("order", EULER_ORDERS)
def test_from_euler_matches_scipy_intrinsic(order):
    a = rng.uniform(-np.pi, np.pi, (500, 3))
    ours = quat.from_euler(a, order)
    ref = quat.from_scipy(R.from_euler(order, a).as_quat())
    assert same_rotation(ours, ref) < 1e-12


@pytest.mark.parametrize("order", EULER_ORDERS)
def test_to_euler_round_trips_including_gimbal_lock(order):
    a = rng.uniform(-np.pi, np.pi, (500, 3))
    a[:100, 1] = np.pi / 2
    a[100:200, 1] = -np.pi / 2
    q = quat.from_euler(a, order)
    e = quat.to_euler(q, order)
    assert np.all(np.abs(e[:, 1]) <= np.pi / 2 + 1e-12)
    assert quat.angle_between(q, quat.from_euler(e, order)).max() < 1e-7
    # and scipy agrees on the rotation our angles describe
    ref = quat.from_scipy(R.from_euler(order, e).as_quat())
    assert same_rotation(q, ref) < 1e-12


def test_matrix_rotate_log_match_scipy():
    r = R.random(300, random_state=3)
    q = quat.from_scipy(r.as_quat())
    v = rng.normal(size=(300, 3))
    assert np.abs(quat.to_matrix(q) - r.as_matrix()).max() < 1e-12
    assert same_rotation(quat.from_matrix(r.as_matrix()), q) < 1e-12
    assert np.abs(quat.rotate(q, v) - r.apply(v)).max() < 1e-12
    assert np.abs(quat.log(q) - r.as_rotvec()).max() < 1e-9
    assert same_rotation(quat.exp(r.as_rotvec()), q) < 1e-12


def test_mul_composes_like_matrices():
    a, b = R.random(2, random_state=5)
    qa, qb = quat.from_scipy(a.as_quat()), quat.from_scipy(b.as_quat())
    assert same_rotation(quat.mul(qa, qb), quat.from_scipy((a * b).as_quat())) < 1e-12


def test_slerp_endpoints_and_midpoint():
    a = quat.from_axis_angle([0, 1, 0], 0.0)
    b = quat.from_axis_angle([0, 1, 0], 1.0)
    mid = quat.slerp(a, b, 0.5)
    assert abs(quat.angle(mid) - 0.5) < 1e-12
    assert same_rotation(quat.slerp(a, b, 1.0), b) < 1e-12


def test_between_and_yaw():
    u = rng.normal(size=(50, 3))
    v = rng.normal(size=(50, 3))
    q = quat.between(u, v)
    out = quat.rotate(q, u)
    cos = np.sum(out * v, -1) / np.linalg.norm(out, axis=-1) / np.linalg.norm(v, axis=-1)
    assert np.all(cos > 1 - 1e-12)
    assert np.allclose(quat.yaw(quat.from_yaw(np.array([0.3, -2.0]))), [0.3, -2.0])
