"""The tracking env's observation and reward terms, each declared once.

An observation term is a pure function of :class:`ObsInputs` (the robot's state and the reference at
the frame the next step is rewarded against) returning a vector, with the groups it feeds (actor,
critic) and, for the hardware variant, the ``HardwareConfig`` field holding its noise half-width.
A reward term is a pure function of :class:`RewardInputs` and the reward config returning a scalar;
its weight is the reward config's field of the same name.

Everything that needs the terms loops over these declarations: the env's observation vectors (sizes
from the functions' output shapes), its reward sum and ``reward/<name>`` metrics, the exported
``observation_names`` metadata and the plain-MuJoCo observer of ``export.sim2sim``. A term
registered with :func:`observation` or :func:`reward` and named in ``EnvConfig.observations`` or
``RewardConfig.terms`` appears in all of them with no other edit. The functions use ``jax.numpy``
only, so they run on MJX data in the env and on NumPy arrays from ``mujoco.MjData`` in sim2sim.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

from egohtr_rl.envs import jmath
from egohtr_rl.envs import rewards as R
from egohtr_rl.errors import ConfigFieldError
from egohtr_rl.scene.scan import height_scan

GRAVITY_W = np.array([0.0, 0.0, -1.0], np.float32)  # NumPy: importing the module runs no XLA computation
ACTOR, CRITIC = "actor", "critic"


@flax.struct.dataclass
class ObsInputs:
    """What observation terms read, for one env. Bodies are the tracked ones (``TRACKED_BODIES``)."""

    qpos: jax.Array  # (nq,): free root (pos_w, quat_w wxyz) first
    qvel: jax.Array  # (nv,): root lin vel (world), root ang vel (body), joints
    joint_pos: jax.Array  # (J,) actuated joints, MuJoCo order
    joint_vel: jax.Array  # (J,)
    default_joint_pos: jax.Array  # (J,)
    last_action: jax.Array  # (J,)
    body_pos_w: jax.Array  # (K, 3)
    body_quat_w: jax.Array  # (K, 4)
    body_lin_vel_w: jax.Array  # (K, 3)
    body_ang_vel_w: jax.Array  # (K, 3)
    command_joint_pos: jax.Array  # (C, J): the reference at the tracked frame and the C - 1 after it
    command_joint_vel: jax.Array  # (C, J)
    ref_anchor_pos_w: jax.Array  # (3,) the reference anchor at the tracked frame
    ref_anchor_quat_w: jax.Array  # (4,)
    heights_m: jax.Array  # (H, W) the terrain's heightmap
    heightmap_origin_w: jax.Array  # (2,)
    scan_offsets_b: jax.Array  # (P, 2) height-scan points in the yaw frame
    foot_load_fraction: jax.Array  # (2,) vertical load on each foot / body weight (the critic's)
    anchor: int = flax.struct.field(pytree_node=False)  # index of the anchor among the bodies
    heightmap_resolution_m: float = flax.struct.field(pytree_node=False)


@flax.struct.dataclass
class RewardInputs:
    """What reward terms read, for one env at one step (robot after the step, reference at its frame)."""

    body_pos_w: jax.Array  # (K, 3) robot
    body_quat_w: jax.Array  # (K, 4)
    body_lin_vel_w: jax.Array  # (K, 3)
    body_ang_vel_w: jax.Array  # (K, 3)
    target_pos_w: jax.Array  # (K, 3) reference bodies re-anchored at the robot's anchor xy and yaw
    target_quat_w: jax.Array  # (K, 4)
    ref_pos_w: jax.Array  # (K, 3) reference, world frame
    ref_quat_w: jax.Array  # (K, 4)
    ref_lin_vel_w: jax.Array  # (K, 3)
    ref_ang_vel_w: jax.Array  # (K, 3)
    ref_contact: jax.Array  # (2,) reference foot-contact labels
    load_fraction: jax.Array  # (2,) share of the recent window in which each foot carried load
    joint_pos: jax.Array  # (J,)
    joint_soft_lower: jax.Array  # (J,)
    joint_soft_upper: jax.Array  # (J,)
    action: jax.Array  # (J,)
    last_action: jax.Array  # (J,)
    undesired_contacts: jax.Array  # () penalised bodies touching the terrain where the reference does not
    anchor: int = flax.struct.field(pytree_node=False)
    feet: tuple[int, ...] = flax.struct.field(pytree_node=False)
    hands: tuple[int, ...] = flax.struct.field(pytree_node=False)


@dataclass(frozen=True)
class ObsTerm:
    name: str
    fn: Callable[[ObsInputs], jax.Array]
    groups: tuple[str, ...] = (ACTOR, CRITIC)
    noise: str | None = None  # HardwareConfig field: uniform noise half-width added in the actor


@dataclass(frozen=True)
class RewardTerm:
    name: str  # also the RewardConfig field holding its weight
    fn: Callable[[RewardInputs, object], jax.Array]


OBSERVATIONS: dict[str, ObsTerm] = {}
REWARDS: dict[str, RewardTerm] = {}


def observation(name: str, groups: tuple[str, ...] = (ACTOR, CRITIC), noise: str | None = None):
    """Register an observation term under ``name`` (decorator)."""

    def register(fn):
        if name in OBSERVATIONS:
            raise ValueError(f"observation term {name!r} is already registered")
        OBSERVATIONS[name] = ObsTerm(name, fn, groups, noise)
        return fn

    return register


def reward(name: str):
    """Register a reward term under ``name`` (decorator); its weight is ``RewardConfig.<name>``."""

    def register(fn):
        if name in REWARDS:
            raise ValueError(f"reward term {name!r} is already registered")
        REWARDS[name] = RewardTerm(name, fn)
        return fn

    return register


def relative_targets(pos_w, quat_w, ref_pos_w, ref_quat_w, anchor: int):
    """Reference bodies re-anchored at the robot's anchor (its xy, the reference's height) and yaw:
    the targets of the body terms. All (K, 3) / (K, 4), world frame."""
    delta = jmath.yaw_quat(jmath.quat_mul(quat_w[anchor], jmath.quat_conj(ref_quat_w[anchor])))
    base = jnp.array([pos_w[anchor, 0], pos_w[anchor, 1], ref_pos_w[anchor, 2]])
    t_pos = base + jmath.quat_rotate(jnp.broadcast_to(delta, ref_quat_w.shape), ref_pos_w - ref_pos_w[anchor])
    t_quat = jmath.quat_mul(jnp.broadcast_to(delta, ref_quat_w.shape), ref_quat_w)
    return t_pos, t_quat


def reward_inputs(
    *,
    body_states_w,
    ref_states_w,
    ref_contact,
    load_fraction,
    joint_pos,
    joint_soft_limits,
    action,
    last_action,
    undesired_contacts,
    anchor: int,
    feet: tuple[int, ...],
    hands: tuple[int, ...],
) -> RewardInputs:
    """The reward terms' inputs, with the body targets re-anchored here (one place for the env and the
    rollout scorer). ``body_states_w`` and ``ref_states_w``: (pos, quat, lin_vel, ang_vel) of the tracked
    bodies, robot and reference frame; ``joint_soft_limits``: (lower, upper)."""
    pos, quat, lin, ang = body_states_w
    ref_pos, ref_quat, ref_lin, ref_ang = ref_states_w
    t_pos, t_quat = relative_targets(pos, quat, ref_pos, ref_quat, anchor)
    return RewardInputs(
        body_pos_w=pos,
        body_quat_w=quat,
        body_lin_vel_w=lin,
        body_ang_vel_w=ang,
        target_pos_w=t_pos,
        target_quat_w=t_quat,
        ref_pos_w=ref_pos,
        ref_quat_w=ref_quat,
        ref_lin_vel_w=ref_lin,
        ref_ang_vel_w=ref_ang,
        ref_contact=ref_contact,
        load_fraction=load_fraction,
        joint_pos=joint_pos,
        joint_soft_lower=joint_soft_limits[0],
        joint_soft_upper=joint_soft_limits[1],
        action=action,
        last_action=last_action,
        undesired_contacts=undesired_contacts,
        anchor=anchor,
        feet=feet,
        hands=hands,
    )


def tracked_body_states(xpos, xquat, cvel, root_com_w, body_ids):
    """(pos_w, quat_w, lin_vel_w, ang_vel_w) of ``body_ids`` from MuJoCo's (MJX's) data fields: ``cvel``
    holds (angular, linear) velocities at the root subtree's centre of mass ``root_com_w``."""
    pos = xpos[body_ids]
    quat = xquat[body_ids]
    ang = cvel[body_ids, :3]
    lin = cvel[body_ids, 3:] + jnp.cross(ang, pos - root_com_w)
    return pos, quat, lin, ang


# ---------------------------------------------------------------------- observation terms


@observation("base_ang_vel_b", noise="gyro_noise")
def base_ang_vel_b(o: ObsInputs):
    return o.qvel[3:6]


@observation("projected_gravity_b", noise="gravity_noise")
def projected_gravity_b(o: ObsInputs):
    return jmath.quat_rotate_inv(o.qpos[3:7], GRAVITY_W)


@observation("joint_pos_rel", noise="joint_pos_noise")
def joint_pos_rel(o: ObsInputs):
    return o.joint_pos - o.default_joint_pos


@observation("joint_vel", noise="joint_vel_noise")
def joint_vel(o: ObsInputs):
    return o.joint_vel


@observation("last_action")
def last_action(o: ObsInputs):
    return o.last_action


@observation("command")
def command(o: ObsInputs):
    """Reference joint positions then velocities of the command frames (BeyondMimic's command term)."""
    return jnp.concatenate([o.command_joint_pos.ravel(), o.command_joint_vel.ravel()])


@observation("anchor_pos_b")
def anchor_pos_b(o: ObsInputs):
    a = o.anchor
    return jmath.quat_rotate_inv(o.body_quat_w[a], o.ref_anchor_pos_w - o.body_pos_w[a])


@observation("anchor_rot_b")
def anchor_rot_b(o: ObsInputs):
    """First two columns of the rotation from the robot's anchor to the reference's."""
    q = jmath.quat_mul(jmath.quat_conj(o.body_quat_w[o.anchor]), o.ref_anchor_quat_w)
    return jmath.quat_to_mat(q)[:, :2].ravel()


@observation("height_scan")
def height_scan_m(o: ObsInputs):
    """Pelvis height above the terrain at the yaw-aligned scan points (m)."""
    root_pos, root_quat = o.qpos[0:3], o.qpos[3:7]
    return height_scan(
        o.heights_m, o.heightmap_origin_w, o.heightmap_resolution_m, root_pos, jmath.yaw(root_quat), o.scan_offsets_b
    )


@observation("base_lin_vel_b")
def base_lin_vel_b(o: ObsInputs):
    return jmath.quat_rotate_inv(o.qpos[3:7], o.qvel[0:3])


@observation("body_pos_b", groups=(CRITIC,))
def body_pos_b(o: ObsInputs):
    q = o.body_quat_w[o.anchor]
    return jmath.quat_rotate_inv(
        jnp.broadcast_to(q, o.body_quat_w.shape), o.body_pos_w - o.body_pos_w[o.anchor]
    ).ravel()


@observation("body_rot_b", groups=(CRITIC,))
def body_rot_b(o: ObsInputs):
    conj = jnp.broadcast_to(jmath.quat_conj(o.body_quat_w[o.anchor]), o.body_quat_w.shape)
    return jmath.quat_to_mat(jmath.quat_mul(conj, o.body_quat_w))[..., :2].ravel()


@observation("body_lin_vel_w", groups=(CRITIC,))
def body_lin_vel_w(o: ObsInputs):
    return o.body_lin_vel_w.ravel()


@observation("body_ang_vel_w", groups=(CRITIC,))
def body_ang_vel_w(o: ObsInputs):
    return o.body_ang_vel_w.ravel()


@observation("foot_loads", groups=(CRITIC,))
def foot_loads(o: ObsInputs):
    return o.foot_load_fraction


# ---------------------------------------------------------------------- reward terms


@reward("anchor_pos")
def anchor_pos(r: RewardInputs, c):
    return R.reward_anchor_pos(r.body_pos_w[r.anchor], r.ref_pos_w[r.anchor], c.anchor_pos_sigma_m)


@reward("anchor_ori")
def anchor_ori(r: RewardInputs, c):
    return R.reward_anchor_ori(
        jmath.quat_error_angle(r.body_quat_w[r.anchor], r.ref_quat_w[r.anchor]), c.anchor_ori_sigma_rad
    )


@reward("body_pos")
def body_pos(r: RewardInputs, c):
    return R.reward_body_pos(r.body_pos_w, r.target_pos_w, c.body_pos_sigma_m)


@reward("body_ori")
def body_ori(r: RewardInputs, c):
    return R.reward_body_ori(jmath.quat_error_angle(r.body_quat_w, r.target_quat_w), c.body_ori_sigma_rad)


@reward("body_lin_vel")
def body_lin_vel(r: RewardInputs, c):
    return R.reward_body_vel(r.body_lin_vel_w, r.ref_lin_vel_w, c.body_lin_vel_sigma_m_s)


@reward("body_ang_vel")
def body_ang_vel(r: RewardInputs, c):
    return R.reward_body_vel(r.body_ang_vel_w, r.ref_ang_vel_w, c.body_ang_vel_sigma_rad_s)


@reward("feet_pos_w")
def feet_pos_w(r: RewardInputs, c):
    feet = jnp.array(r.feet)
    return R.reward_body_pos(r.body_pos_w[feet], r.ref_pos_w[feet], c.feet_pos_w_sigma_m)


@reward("hands_pos_w")
def hands_pos_w(r: RewardInputs, c):
    hands = jnp.array(r.hands)
    return R.reward_body_pos(r.body_pos_w[hands], r.ref_pos_w[hands], c.hands_pos_w_sigma_m)


@reward("contact")
def contact(r: RewardInputs, c):
    """The temporal foot-contact reward (the paper's addition); weight 0 gives pi_0."""
    return R.reward_contact(r.ref_contact, r.load_fraction)


@reward("action_rate")
def action_rate(r: RewardInputs, c):
    return R.penalty_action_rate(r.action, r.last_action)


@reward("joint_limit")
def joint_limit(r: RewardInputs, c):
    return R.penalty_joint_limit(r.joint_pos, r.joint_soft_lower, r.joint_soft_upper)


@reward("undesired_contacts")
def undesired_contacts(r: RewardInputs, c):
    return R.penalty_undesired_contacts(r.undesired_contacts)


# ---------------------------------------------------------------------- selection


def active_rewards(rewards_cfg) -> list[RewardTerm]:
    """The config's reward terms with a non-zero weight, in the config's order."""
    return [REWARDS[name] for name in rewards_cfg.terms if float(getattr(rewards_cfg, name)) != 0.0]


class TermError(ConfigFieldError):
    """An unknown term name or a reward term without a weight, at ``field`` of the env config."""


def check_terms(env_cfg) -> None:
    """A :class:`TermError` for the first unknown term or reward term without a weight field."""
    for name in env_cfg.observations:
        if name not in OBSERVATIONS:
            raise TermError("env.observations", f"unknown term {name!r} (registered: {', '.join(OBSERVATIONS)})")
    for name in env_cfg.rewards.terms:
        if name not in REWARDS:
            raise TermError("env.rewards.terms", f"unknown term {name!r} (registered: {', '.join(REWARDS)})")
        if not hasattr(env_cfg.rewards, name):
            raise TermError("env.rewards.terms", f"term {name!r} has no weight (expected a field env.rewards.{name})")


def observation_terms(env_cfg, group: str) -> list[ObsTerm]:
    """The terms of ``group`` in the config's order: the height scan only when ``env.height_scan``,
    and in the hardware variant's actor none of ``hardware.actor_hidden``."""
    out = []
    for name in env_cfg.observations:
        term = OBSERVATIONS[name]
        if group not in term.groups or (name == "height_scan" and not env_cfg.height_scan):
            continue
        if group == ACTOR and env_cfg.hardware.enabled and name in env_cfg.hardware.actor_hidden:
            continue
        out.append(term)
    return out


def observation_layout(env_cfg) -> tuple:
    """What fixes the layout of the actor's and the critic's vectors for one task: each group's terms in
    order, and the options that size the joint command and the height scan. Two env configs with the
    same layout feed the same networks."""
    terms = tuple(tuple(t.name for t in observation_terms(env_cfg, g)) for g in (ACTOR, CRITIC))
    return terms, env_cfg.command_frames, tuple(env_cfg.scan_size_m), env_cfg.scan_spacing_m
