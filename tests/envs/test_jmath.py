"""The JAX quaternion helpers against MuJoCo's own quaternion routines (an independent implementation)."""

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from egohtr_rl.envs import jmath
from egohtr_rl.motion import rotations


@pytest.fixture(scope="module")
def quats():
    q = np.random.default_rng(0).normal(size=(16, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def test_product_rotation_and_matrix_match_mujoco(quats):
    a, b = quats[:8], quats[8:]
    v = np.random.default_rng(1).normal(size=(8, 3))
    prod, rot, mat = np.empty((8, 4)), np.empty((8, 3)), np.empty((8, 9))
    for i in range(8):
        mujoco.mju_mulQuat(prod[i], a[i], b[i])
        mujoco.mju_rotVecQuat(rot[i], v[i], a[i])
        mujoco.mju_quat2Mat(mat[i], a[i])
    np.testing.assert_allclose(jmath.quat_mul(jnp.asarray(a), jnp.asarray(b)), prod, atol=1e-6)
    np.testing.assert_allclose(rotations.quat_mul(a, b), prod, atol=1e-12)
    np.testing.assert_allclose(jmath.quat_rotate(jnp.asarray(a), jnp.asarray(v)), rot, atol=1e-5)
    np.testing.assert_allclose(jmath.quat_rotate_inv(jnp.asarray(a), jnp.asarray(rot)), v, atol=1e-5)
    np.testing.assert_allclose(jmath.quat_to_mat(jnp.asarray(a)).reshape(8, 9), mat, atol=1e-6)


def test_error_angle_yaw_and_euler():
    yaw_rad, pitch_rad = 0.7, 0.2
    qz, qy, q = np.empty(4), np.empty(4), np.empty(4)
    mujoco.mju_axisAngle2Quat(qz, np.array([0.0, 0.0, 1.0]), yaw_rad)
    mujoco.mju_axisAngle2Quat(qy, np.array([0.0, 1.0, 0.0]), pitch_rad)
    mujoco.mju_mulQuat(q, qz, qy)  # intrinsic z-y-x: yaw about z, then pitch about the new y
    np.testing.assert_allclose(jmath.quat_from_euler_small(0.0, pitch_rad, yaw_rad), q, atol=1e-6)
    np.testing.assert_allclose(jmath.yaw(jnp.asarray(q)), yaw_rad, atol=1e-6)
    np.testing.assert_allclose(
        jmath.yaw_quat(jnp.asarray(q)), [np.cos(yaw_rad / 2), 0, 0, np.sin(yaw_rad / 2)], atol=1e-6
    )
    identity = jnp.array([1.0, 0, 0, 0])
    np.testing.assert_allclose(jmath.quat_error_angle(jnp.asarray(q), identity), 2 * np.arccos(abs(q[0])), atol=1e-5)
    np.testing.assert_allclose(
        jmath.quat_error_angle(-jnp.asarray(q), jnp.asarray(q)), 0.0, atol=1e-6
    )  # q and -q agree
