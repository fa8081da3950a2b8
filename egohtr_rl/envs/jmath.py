"""JAX helpers: quaternions (wxyz), shaped (..., 4), and a select by a mask over leading axes."""

from __future__ import annotations

import jax.numpy as jnp

from egohtr_rl.motion import rotations


def quat_conj(q):
    return rotations.quat_conj(q, xp=jnp)


def quat_mul(a, b):
    """Hamilton product a*b (wxyz), broadcasting."""
    return rotations.quat_mul(a, b, xp=jnp)


def quat_rotate(q, v):
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4)."""
    qv = jnp.concatenate([jnp.zeros(v.shape[:-1] + (1,)), v], axis=-1)
    return quat_mul(quat_mul(q, qv), quat_conj(q))[..., 1:]


def quat_rotate_inv(q, v):
    return quat_rotate(quat_conj(q), v)


def quat_to_mat(q):
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return jnp.stack(
        [
            jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def quat_angle(q):
    """Rotation angle (rad) of unit quaternions, in [0, pi]."""
    return 2.0 * jnp.arctan2(jnp.linalg.norm(q[..., 1:], axis=-1), jnp.abs(q[..., 0]))


def quat_error_angle(a, b):
    return quat_angle(quat_mul(quat_conj(b), a))


def yaw(q):
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def yaw_quat(q):
    half = 0.5 * yaw(q)
    zero = jnp.zeros_like(half)
    return jnp.stack([jnp.cos(half), zero, zero, jnp.sin(half)], axis=-1)


def quat_from_euler_small(roll, pitch, yaw_):
    """wxyz from intrinsic z-y-x Euler angles (rad)."""
    cr, sr = jnp.cos(roll / 2), jnp.sin(roll / 2)
    cp, sp = jnp.cos(pitch / 2), jnp.sin(pitch / 2)
    cy, sy = jnp.cos(yaw_ / 2), jnp.sin(yaw_ / 2)
    return jnp.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def where_leading(mask, a, b):
    """``a`` where ``mask`` (its axes the leading ones of ``a`` and ``b``: one env's scalar, or a batch
    axis), else ``b``."""
    return jnp.where(jnp.reshape(mask, mask.shape + (1,) * (a.ndim - mask.ndim)), a, b)
