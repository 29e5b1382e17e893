"""The array quaternion helpers (rotations.quat_rotate, quat_inverse, axis_angle_quats)
agree with scipy's `Rotation` (apply, inv, from_rotvec) to rounding, on any batch shape."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from nodes.anim.rotations import axis_angle_quats, quat_inverse, quat_multiply, quat_rotate


def _unit_quats(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    q = rng.normal(size=shape + (4,))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


@pytest.mark.parametrize("shape", [(1,), (7,), (18, 4)])
def test_quat_rotate_is_scipy_apply(shape: tuple[int, ...]) -> None:
    rng = np.random.default_rng(len(shape))
    q = _unit_quats(rng, shape)
    v = rng.normal(size=shape + (3,))
    want = Rotation.from_quat(q.reshape(-1, 4)).apply(v.reshape(-1, 3)).reshape(v.shape)
    assert np.allclose(quat_rotate(q, v), want, rtol=0, atol=1e-14)
    # one vector for every rotation broadcasts
    one = np.array([0.3, -1.0, 2.0])
    assert np.allclose(quat_rotate(q, one), Rotation.from_quat(q.reshape(-1, 4)).apply(one)
                       .reshape(shape + (3,)), rtol=0, atol=1e-14)


def test_quat_inverse_undoes_the_rotation() -> None:
    rng = np.random.default_rng(1)
    q = _unit_quats(rng, (50,))
    inv = quat_inverse(q)
    assert np.allclose(inv, Rotation.from_quat(q).inv().as_quat(), rtol=0, atol=1e-15)
    assert np.allclose(np.abs(quat_multiply(q, inv)[:, 3]), 1.0, rtol=0, atol=1e-15)
    v = rng.normal(size=(50, 3))
    assert np.allclose(quat_rotate(inv, quat_rotate(q, v)), v, rtol=0, atol=1e-13)
    assert not np.shares_memory(inv, q)


@pytest.mark.parametrize("scale", [1e-12, 1e-4, 1.0, np.pi])
def test_axis_angle_quats_are_scipy_rotvec(scale: float) -> None:
    rng = np.random.default_rng(2)
    axes = rng.normal(size=(40, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    ang = rng.uniform(-1, 1, 40) * scale
    q = axis_angle_quats(axes, ang)
    want = Rotation.from_rotvec(axes * ang[:, None]).as_quat()
    assert np.allclose(q, want, rtol=0, atol=1e-15)
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, rtol=0, atol=1e-15)
    # one axis for every angle, and angles of any shape
    one = axis_angle_quats(axes[0], ang.reshape(4, 10))
    assert one.shape == (4, 10, 4)
    assert np.allclose(one.reshape(-1, 4), Rotation.from_rotvec(
        axes[0] * ang[:, None]).as_quat(), rtol=0, atol=1e-15)
