"""Random pushes during training episodes, as BeyondMimic trains its trackers: every 1-3 s (drawn per
push) the root's velocity gets a uniform draw added, linear in the world frame and angular about the
world axes. BeyondMimic's ``push_robot`` event (mjlab's tracking task, ``tracking_env_cfg.py``:
``push_by_setting_velocity``, ``interval_range_s=(1.0, 3.0)``, ``VELOCITY_RANGE`` x, y +-0.5 m/s, z
+-0.2 m/s, roll and pitch +-0.52 rad/s, yaw +-0.78 rad/s). Evaluation never pushes.

Pure functions of a key: the env draws a push's timing and size from the step's RNG, so the physics
input (the pushed velocity) and the bookkeeping after the step agree without carrying the draw.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from egohtr_rl.errors import ConfigFieldError


@dataclass(frozen=True)
class PushConfig:
    enabled: bool = False
    interval_s: tuple[float, float] = (1.0, 3.0)  # time to the next push, drawn uniformly
    lin_vel_m_s: float = 0.5  # x and y, world frame
    lin_vel_z_m_s: float = 0.2
    ang_vel_rad_s: tuple[float, float, float] = (0.52, 0.52, 0.78)  # about the world's x, y, z


class PushError(ConfigFieldError):
    """A push option out of range, at ``field`` of the env config."""


def check_pushes(cfg: PushConfig) -> None:
    lo, hi = cfg.interval_s if len(cfg.interval_s) == 2 else (None, None)
    if lo is None or not 0 < lo <= hi:
        got = list(cfg.interval_s)
        raise PushError("env.pushes.interval_s", f"expected [min, max] seconds with 0 < min <= max, got {got}")
    if len(cfg.ang_vel_rad_s) != 3:
        got = list(cfg.ang_vel_rad_s)
        raise PushError("env.pushes.ang_vel_rad_s", f"expected 3 ranges (roll, pitch, yaw), got {got}")
    for name in ("lin_vel_m_s", "lin_vel_z_m_s", "ang_vel_rad_s"):
        v = getattr(cfg, name)
        if min(v if isinstance(v, tuple) else (v,)) < 0:
            raise PushError(f"env.pushes.{name}", f"expected ranges >= 0, got {v!r}")


def steps_to_next_push(key: jax.Array, cfg: PushConfig, dt_s: float) -> jax.Array:
    """Control steps until the next push (int32, >= 1), drawn uniformly over ``cfg.interval_s``."""
    seconds = jax.random.uniform(key, (), minval=cfg.interval_s[0], maxval=cfg.interval_s[1])
    return jnp.maximum(jnp.round(seconds / dt_s), 1).astype(jnp.int32)


def push_velocity_w(key: jax.Array, cfg: PushConfig) -> tuple[jax.Array, jax.Array]:
    """(linear m/s, angular rad/s), each (3,) in the world frame: one push's uniform draw."""
    k_lin, k_ang = jax.random.split(key)
    lin = jnp.array([cfg.lin_vel_m_s, cfg.lin_vel_m_s, cfg.lin_vel_z_m_s])
    ang = jnp.asarray(cfg.ang_vel_rad_s, jnp.float32)
    return (
        jax.random.uniform(k_lin, (3,), minval=-1, maxval=1) * lin,
        jax.random.uniform(k_ang, (3,), minval=-1, maxval=1) * ang,
    )
