"""Reward terms: each a small pure function of the step's quantities; weights come from the config."""

from __future__ import annotations

import jax.numpy as jnp


def exp_kernel(sq_err, sigma):
    return jnp.exp(-sq_err / sigma**2)


def reward_anchor_pos(anchor_pos_w, ref_anchor_pos_w, sigma):
    return exp_kernel(jnp.sum((anchor_pos_w - ref_anchor_pos_w) ** 2), sigma)


def reward_anchor_ori(anchor_err_rad, sigma):
    return exp_kernel(anchor_err_rad**2, sigma)


def reward_body_pos(body_pos_w, target_pos_w, sigma):
    return exp_kernel(jnp.mean(jnp.sum((body_pos_w - target_pos_w) ** 2, axis=-1)), sigma)


def reward_body_ori(body_err_rad, sigma):
    return exp_kernel(jnp.mean(body_err_rad**2), sigma)


def reward_body_vel(vel_w, ref_vel_w, sigma):
    return exp_kernel(jnp.mean(jnp.sum((vel_w - ref_vel_w) ** 2, axis=-1)), sigma)


def reward_contact(ref_contact, loaded_fraction):
    """Temporal foot-contact agreement in [0, 1], mean over feet.

    ref_contact (2,) {0, 1}: the reference label; loaded_fraction (2,) in [0, 1]: the share of the
    recent window in which the foot carried load. A hovering foot over a reference contact scores 0;
    a loaded foot during a reference swing scores 0 too.
    """
    return jnp.mean(ref_contact * loaded_fraction + (1.0 - ref_contact) * (1.0 - loaded_fraction))


def penalty_action_rate(action, last_action):
    return jnp.sum((action - last_action) ** 2)


def soft_limits_at(lower, upper, ref_joint_pos, covers_reference: bool):
    """The soft joint limits at a frame: (lower, upper) as they are, or with ``covers_reference``
    (``rewards.joint_limit_covers_reference``) widened where the reference's pose lies beyond them."""
    if not covers_reference:
        return lower, upper
    return jnp.minimum(lower, ref_joint_pos), jnp.maximum(upper, ref_joint_pos)


def penalty_joint_limit(qpos_joints, lower, upper):
    return jnp.sum(jnp.maximum(lower - qpos_joints, 0.0) + jnp.maximum(qpos_joints - upper, 0.0))


def touching_bodies(contact_geom, contact_dist, geom_body, num_bodies: int):
    """(num_bodies,) bool: which penalised bodies are in terrain contact.

    contact_geom (C, 2) geom ids and contact_dist (C,) of the step's contacts (negative: active);
    geom_body (ngeom,) the penalised-body index of each geom, -1 for others.
    """
    body = jnp.maximum(geom_body[contact_geom[:, 0]], geom_body[contact_geom[:, 1]])
    active = (contact_dist < 0.0) & (body >= 0)
    return jnp.zeros(num_bodies, bool).at[jnp.where(active, body, 0)].max(active)


def undesired_body_count(contact_geom, contact_dist, geom_body, reference_touch):
    """Number of penalised bodies in terrain contact that the reference does not touch with
    (``reference_touch`` (K,) bool); a body counts once however many of its points touch."""
    return jnp.sum(touching_bodies(contact_geom, contact_dist, geom_body, reference_touch.shape[0]) & ~reference_touch)


def penalty_undesired_contacts(undesired_count):
    return undesired_count.astype(jnp.float32)
