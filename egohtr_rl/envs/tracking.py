"""Motion tracking of one reference clip on its terrain. Pure JAX; brax's Env interface. The physics
is MJX (its JAX or Warp implementation) or MuJoCo's C library (``native``), ``egohtr_rl/envs/physics.py``.

Control at 50 Hz (the reference's rate), physics at 200 Hz. ``reset_at(rng, frame)`` starts an
episode at a reference frame; ``step`` never resets by itself: the batched wrapper in
``egohtr_rl.envs.wrappers`` picks start frames (adaptive sampling) and resets finished episodes.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from brax.envs.base import Env, State
from mujoco import mjx

from egohtr_rl.envs import jmath
from egohtr_rl.envs import pushes as P
from egohtr_rl.envs import rewards as R
from egohtr_rl.envs import terms as T
from egohtr_rl.envs.actuation import pd_command
from egohtr_rl.envs.config import EnvConfig
from egohtr_rl.envs.contacts import penalised_contacts
from egohtr_rl.envs.native import Actuation
from egohtr_rl.envs.physics import Physics, check_physics, resolve_physics
from egohtr_rl.envs.sampling import bin_of_frames, check_sampling
from egohtr_rl.motion.types import RobotMotion
from egohtr_rl.robot import g1
from egohtr_rl.scene.heightmap import Heightmap
from egohtr_rl.scene.scan import ScanPattern


@dataclass(frozen=True)
class Reference:
    """The clip as device arrays, tracked bodies only, MuJoCo joint order."""

    joint_pos: jnp.ndarray  # (T, 29)
    joint_vel: jnp.ndarray
    body_pos_w: jnp.ndarray  # (T, B, 3)
    body_quat_w: jnp.ndarray  # (T, B, 4)
    body_lin_vel_w: jnp.ndarray
    body_ang_vel_w: jnp.ndarray
    contact: jnp.ndarray  # (T, 2) float
    num_frames: int


def reference_from_motion(motion: RobotMotion, joint_names: tuple[str, ...]) -> Reference:
    jidx = [motion.joint_names.index(n) for n in joint_names]
    bidx = [motion.body_index(b) for b in g1.TRACKED_BODIES]
    f32 = lambda a: jnp.asarray(a, dtype=jnp.float32)  # noqa: E731
    return Reference(
        joint_pos=f32(motion.joint_pos[:, jidx]),
        joint_vel=f32(motion.joint_vel[:, jidx]),
        body_pos_w=f32(motion.body_pos_w[:, bidx]),
        body_quat_w=f32(motion.body_quat_w[:, bidx]),
        body_lin_vel_w=f32(motion.body_lin_vel_w[:, bidx]),
        body_ang_vel_w=f32(motion.body_ang_vel_w[:, bidx]),
        contact=f32(motion.contact),
        num_frames=motion.num_frames,
    )


PUSH_STREAM = 7  # fold_in index of the push draws (egohtr_rl/envs/pushes.py) in the env's keys

# The failure conditions, in the order eval.json counts them: TerminationConfig's thresholds (a threshold
# of 0 turns its condition off), then a physics state that blew up.
TERMINATIONS = ("anchor_height", "gravity", "end_effector_height", "foot_pos_xy", "nonfinite")
_THRESHOLD = {
    "anchor_height": "anchor_height_m",
    "gravity": "gravity_z",
    "end_effector_height": "end_effector_height_m",
    "foot_pos_xy": "foot_pos_xy_m",
}
SIDES = ("left", "right")  # g1.FOOT_BODIES' order


def enabled_terminations(t) -> tuple[str, ...]:
    """The failure conditions a TerminationConfig ``t`` turns on (nonfinite always), in TERMINATIONS' order."""
    return tuple(n for n in TERMINATIONS if n == "nonfinite" or float(getattr(t, _THRESHOLD[n])) != 0)


def failure_conditions(q: dict, t, anchor: int, ee, enabled: tuple[str, ...]) -> dict:
    """Each of the ``enabled`` conditions but nonfinite, as a bool: ``q`` holds the tracked bodies'
    ``pos``/``quat`` and the reference's ``ref_pos``/``ref_quat`` (world frame) and ``foot_xy_err_m``;
    ``anchor`` and ``ee`` index the tracked bodies; ``t`` is the TerminationConfig. Pure: any replay
    of the G1 (the peers' harness included) scores failures with it."""
    g_robot = jmath.quat_rotate_inv(q["quat"][anchor], T.GRAVITY_W)[2]
    g_ref = jmath.quat_rotate_inv(q["ref_quat"][anchor], T.GRAVITY_W)[2]
    conditions = {
        "anchor_height": lambda: jnp.abs(q["pos"][anchor, 2] - q["ref_pos"][anchor, 2]) > t.anchor_height_m,
        "gravity": lambda: jnp.abs(g_robot - g_ref) > t.gravity_z,
        "end_effector_height": lambda: jnp.any(
            jnp.abs(q["pos"][ee, 2] - q["ref_pos"][ee, 2]) > t.end_effector_height_m
        ),
        "foot_pos_xy": lambda: jnp.any(q["foot_xy_err_m"] > t.foot_pos_xy_m),
    }
    return {k: conditions[k]() for k in enabled if k != "nonfinite"}


# where failure_conditions' bodies sit among g1.TRACKED_BODIES (every tracked-body array's order)
ANCHOR_INDEX = g1.TRACKED_BODIES.index(g1.ANCHOR_BODY)
FEET_INDICES = tuple(g1.TRACKED_BODIES.index(b) for b in g1.FOOT_BODIES)
END_EFFECTOR_INDICES = tuple(g1.TRACKED_BODIES.index(b) for b in g1.END_EFFECTOR_BODIES)


def replay_failures(pos, quat, ref_pos, ref_quat, t, enabled: tuple[str, ...]) -> dict:
    """``failure_conditions`` of one frame of a G1 replay: the tracked bodies' world positions (B, 3)
    and wxyz quaternions (B, 4), the robot's and the reference's, in ``g1.TRACKED_BODIES`` order."""
    feet = jnp.array(FEET_INDICES)
    q = {"pos": pos, "quat": quat, "ref_pos": ref_pos, "ref_quat": ref_quat}
    q["foot_xy_err_m"] = jnp.linalg.norm(pos[feet, :2] - ref_pos[feet, :2], axis=-1)
    return failure_conditions(q, t, ANCHOR_INDEX, jnp.array(END_EFFECTOR_INDICES), enabled)


class TrackingEnv(Env):
    """One expert's environment: a G1 model with terrain geoms, a reference clip, a heightmap."""

    def __init__(
        self,
        mj_model: mujoco.MjModel,
        motion: RobotMotion,
        heightmap: Heightmap,
        valid_start: np.ndarray,
        config: EnvConfig = EnvConfig(),
        num_worlds: int = 1,
    ):
        """``num_worlds``: the most envs stepped at once (Warp sizes its contact buffers for them)."""
        config = resolve_physics(config)
        T.check_terms(config)
        check_physics(config)
        check_sampling(config.sampling)
        P.check_pushes(config.pushes)
        self.cfg = config
        self.physics = Physics(
            config.physics,
            config.warp_contacts_per_env,
            config.warp_constraint_rows_per_env,
            num_worlds,
            config.native_threads,
        )
        self.mj_model = with_solver_options(mj_model, config)
        if config.physics == "jax":  # the JAX implementation reads contacts from its internals, not sensors
            self.mj_model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
        self.dt_s = g1.CONTROL_DT_S
        self.substeps = g1.DECIMATION
        if abs(motion.fps * self.dt_s - 1.0) > 1e-6:
            raise ValueError(f"reference must be at {1 / self.dt_s:g} fps (the control rate), got {motion.fps}")
        self.joint_names = g1.actuated_joint_names(mj_model)
        targets = [mj_model.joint(mj_model.actuator_trnid[i, 0]).name for i in range(mj_model.nu)]
        if targets != list(self.joint_names):
            raise ValueError(f"actuators must drive the joints in MuJoCo order; got {targets}")
        self.ref = reference_from_motion(motion, self.joint_names)
        self.body_ids = jnp.array([mj_model.body(b).id for b in g1.TRACKED_BODIES])
        self.anchor = ANCHOR_INDEX
        self.feet = FEET_INDICES
        self.hands = tuple(g1.TRACKED_BODIES.index(b) for b in g1.HAND_BODIES)
        self.ee = jnp.array(END_EFFECTOR_INDICES)
        self.root_body = mj_model.body(g1.ROOT_BODY).id
        self.qadr = jnp.array(g1.joint_qpos_indices(mj_model, self.joint_names))
        self.vadr = jnp.array(g1.joint_dof_indices(mj_model, self.joint_names))
        gains = g1.gains(mj_model)
        self.default_joint_pos = jnp.asarray(g1.default_joint_pos(self.joint_names), jnp.float32)
        self.action_scale = jnp.asarray(gains.action_scale, jnp.float32)
        self.kd = jnp.asarray(gains.damping, jnp.float32)
        actuation = Actuation(
            self.substeps,
            np.asarray(self.qadr),
            np.asarray(self.vadr),
            np.asarray(gains.damping),
            config.hardware.enabled,
        )
        self.mx = self.physics.put_model(self.mj_model, actuation)
        # The physics of a reset and of a control step, each traced once per process: every program that
        # uses them (the learner's iteration, its resets, the evaluation) takes the same jaxpr from a nested
        # jit (XLA inlines it), where MJX's Python would be traced again for each program and argument form.
        self._forward = jax.jit(lambda data: self.physics.forward(self.mx, data))
        self._step_physics = jax.jit(self._advance)
        self.foot_body_ids = [mj_model.body(b).id for b in g1.FOOT_BODIES]
        lower, upper = g1.soft_joint_limits(mj_model, self.joint_names)
        self.soft_lower, self.soft_upper = jnp.asarray(lower, jnp.float32), jnp.asarray(upper, jnp.float32)
        self.body_weight_n = float(mj_model.body_subtreemass[self.root_body] * 9.81)
        self.penalised = penalised_contacts(
            mj_model, motion, g1.SUPPORT_GEOMS, config.rewards.undesired_contacts_ref_margin_m
        )
        self.reference_touch = jnp.asarray(self.penalised.reference_touch)
        self.contacts = self.physics.reader(self.mj_model, self.penalised.geom_body, len(self.penalised.body_names))
        self.heights = jnp.asarray(heightmap.heights_m, jnp.float32)
        self.hm_origin = jnp.asarray(heightmap.origin_w, jnp.float32)
        self.hm_res = float(heightmap.resolution_m)
        self.scan = ScanPattern(config.scan_size_m, config.scan_spacing_m)
        self.scan_offsets = jnp.asarray(self.scan.offsets_b(), jnp.float32)
        self.valid_start = jnp.asarray(valid_start)
        self.frame_bins = jnp.asarray(bin_of_frames(motion.num_frames, motion.fps, config.sampling.bin_s))
        self.num_bins = int(self.frame_bins.max()) + 1
        self.max_episode_steps = int(round(config.max_episode_s / self.dt_s))
        self.actor_terms = T.observation_terms(config, T.ACTOR)
        self.critic_terms = T.observation_terms(config, T.CRITIC)
        self._obs_terms = list(
            {t.name: t for t in (*self.actor_terms, *self.critic_terms)}.values()
        )  # each computed once
        self.reward_terms = T.active_rewards(config.rewards)
        self.terminations = enabled_terminations(config.terminations)
        self._reset_shape = None
        self._obs_sizes = None
        self._term_sizes = None

    # ------------------------------------------------------------------ brax interface

    @property
    def action_size(self) -> int:
        return len(self.joint_names)

    @property
    def observation_size(self):
        if self._obs_sizes is None:
            self._obs_sizes = {k: v.shape for k, v in self._reset_spec().obs.items()}
        return self._obs_sizes

    def _reset_spec(self) -> State:
        """Shapes and dtypes of one env's reset state, traced once for ``observation_size`` and
        ``observation_names``."""
        if self._reset_shape is None:
            self._reset_shape = jax.eval_shape(lambda: self.reset(jax.random.PRNGKey(0)))
        return self._reset_shape

    @property
    def backend(self) -> str:
        return "mjx"

    def reset(self, rng: jax.Array) -> State:
        """An episode from a uniformly drawn valid frame (the wrapper uses ``reset_at`` instead)."""
        k1, k2 = jax.random.split(rng)
        p = self.valid_start / self.valid_start.sum()
        frame = jax.random.choice(k1, self.ref.num_frames, p=p)
        return self.reset_at(k2, frame)

    # ------------------------------------------------------------------ reset

    def reset_at(
        self,
        rng: jax.Array,
        frame: jax.Array,
        noise_scale: float | jax.Array = 1.0,
        hardware_scale: float | jax.Array = 1.0,
        push_scale: float | jax.Array = 1.0,
    ) -> State:
        """An episode at reference ``frame``: the reference state plus the reset noise times
        ``noise_scale`` (0: exactly the reference state). With the hardware variant,
        ``hardware_scale`` 1 draws the episode's randomisation and observation noise, 0 gives the
        nominal robot with clean observations; ``push_scale`` multiplies the foot pushes (0: none,
        as evaluation runs)."""
        n = self.cfg.reset_noise
        keys = jax.random.split(rng, 8)
        frame = jnp.asarray(frame, jnp.int32)
        root = g1.TRACKED_BODIES.index(g1.ROOT_BODY)
        pos = self.ref.body_pos_w[frame, root]
        quat = self.ref.body_quat_w[frame, root]

        def noise(key, shape, scale):
            return noise_scale * jax.random.uniform(key, shape, minval=-1, maxval=1) * scale

        pos = pos + noise(keys[0], (3,), jnp.array(n.pos_range_m))
        rpy = noise(keys[1], (3,), jnp.array(n.rpy_range_rad))
        quat = jmath.quat_mul(jmath.quat_from_euler_small(rpy[0], rpy[1], rpy[2]), quat)
        joints = jnp.clip(
            self.ref.joint_pos[frame] + noise(keys[2], (self.action_size,), n.joint_pos_rad), *self._soft_limits(frame)
        )
        lin = self.ref.body_lin_vel_w[frame, root] + noise(keys[3], (3,), jnp.array(n.lin_vel_range_m_s))
        ang_w = self.ref.body_ang_vel_w[frame, root] + noise(keys[4], (3,), n.ang_vel_rad_s)
        qpos = jnp.asarray(self.mj_model.qpos0, jnp.float32)
        qpos = qpos.at[0:3].set(pos).at[3:7].set(quat).at[self.qadr].set(joints)
        qvel = jnp.zeros(self.mj_model.nv, jnp.float32)
        qvel = (
            qvel.at[0:3]
            .set(lin)
            .at[3:6]
            .set(jmath.quat_rotate_inv(quat, ang_w))
            .at[self.vadr]
            .set(self.ref.joint_vel[frame])
        )
        data = self.physics.make_data(self.mx, self.mj_model).replace(qpos=qpos, qvel=qvel, ctrl=self.default_joint_pos)
        data = self._forward(data)
        info = {
            "dr": self._draw_randomisation(keys[7], hardware_scale, push_scale),
            "rng": keys[5],
            "frame": frame,
            "start_frame": frame,
            "steps": jnp.zeros((), jnp.float32),
            "last_action": jnp.zeros(self.action_size),
            "load_history": jnp.zeros((self.cfg.rewards.contact_window_steps, 2)),
            # its own stream of keys[7], so that the other draws stay as they were before pushes existed
            "push_in_steps": P.steps_to_next_push(jax.random.fold_in(keys[7], PUSH_STREAM), self.cfg.pushes, self.dt_s),
            "truncation": jnp.zeros(()),
            "terminated": jnp.zeros(()),
            "nonfinite": jnp.zeros(()),
        }
        obs = self._observe(data, info, keys[6])
        metrics = {k: jnp.zeros(()) for k in self.metric_names()}
        return State(data, obs, jnp.zeros(()), jnp.zeros(()), metrics, info)

    # ------------------------------------------------------------------ step

    def step(self, state: State, action: jax.Array) -> State:
        return self.after_physics(state, action, self.advance_physics(state, action))

    def advance_physics(self, state: State, action: jax.Array):
        """The physics state after one control step of ``action`` from ``state``, nothing else: the
        physics share of ``step`` (benchmarks time it alone)."""
        data0, target = self.physics_inputs(state, action)
        return self._step_physics(data0, target, state.info["dr"])

    def physics_inputs(self, state: State, action: jax.Array):
        """(physics state to step from, joint target): what a control step hands the physics."""
        target = self.default_joint_pos + self.action_scale * action
        data0 = self.physics.clear_flags(state.pipeline_state)
        if self.cfg.pushes.enabled:
            data0 = data0.replace(qvel=self._pushed_qvel(data0, state.info))
        return data0.replace(xfrc_applied=self._applied_wrenches(state.info["dr"])), target

    def _push_now(self, info) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
        """(whether this step pushes, linear and angular push velocity in the world frame, control
        steps to the next push): drawn from the step's key, so that the physics input and
        ``after_physics`` draw the same push. The episode's ``dr["velocity_push"]`` scales it (0 in
        evaluation)."""
        key = jax.random.fold_in(info["rng"], PUSH_STREAM)
        k_vel, k_next = jax.random.split(key)
        due = info["push_in_steps"] <= 1
        lin_w, ang_w = P.push_velocity_w(k_vel, self.cfg.pushes)
        scale = jnp.where(due, info["dr"]["velocity_push"], 0.0)
        return due, scale * lin_w, scale * ang_w, P.steps_to_next_push(k_next, self.cfg.pushes, self.dt_s)

    def _pushed_qvel(self, data, info) -> jax.Array:
        """The free joint's velocity with this step's push added (its angular part is in the body frame)."""
        _, lin_w, ang_w, _ = self._push_now(info)
        ang_b = jmath.quat_rotate_inv(data.qpos[3:7], ang_w)
        return data.qvel.at[0:3].add(lin_w).at[3:6].add(ang_b)

    def after_physics(self, state: State, action: jax.Array, data) -> State:
        """The control step's result from the physics state ``data`` it ended in: rewards, terminations,
        observations and the episode's bookkeeping."""
        info = dict(state.info)
        rng, k_obs = jax.random.split(info["rng"])
        frame = jnp.minimum(info["frame"] + 1, self.ref.num_frames - 1)
        states = self._body_states(data)
        loaded = self._loaded_feet(data, states[0], frame)
        history = jnp.concatenate([info["load_history"][1:], loaded[None]], axis=0)
        inputs, quantities = self._reward_inputs(data, states, frame, action, info["last_action"], history)
        terms = {t.name: t.fn(inputs, self.cfg.rewards) for t in self.reward_terms}
        reward = sum(self._weight(k) * v for k, v in terms.items()) * self.dt_s
        finite = jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel))
        # a blown-up state ends the episode as "nonfinite" alone (its other conditions read garbage)
        causes = {k: v & finite for k, v in self._terminations(quantities).items()} | {"nonfinite": ~finite}
        terminated = jnp.any(jnp.stack([causes[k] for k in self.terminations]))
        reward = jnp.where(finite & jnp.isfinite(reward), reward, 0.0)
        steps = info["steps"] + 1
        truncated = ((frame >= self.ref.num_frames - 1) | (steps >= self.max_episode_steps)) & ~terminated
        # a non-finite state never leaves the env: it goes back to the last finite one (the wrapper resets it)
        data = self.physics.revert_nonfinite(finite, data, state.pipeline_state)
        if self.cfg.pushes.enabled:
            due, _, _, next_push = self._push_now(state.info)
            info["push_in_steps"] = jnp.where(due, next_push, state.info["push_in_steps"] - 1)
        info.update(
            rng=rng,
            frame=frame,
            steps=steps,
            last_action=action,
            load_history=history,
            truncation=truncated.astype(jnp.float32),
            terminated=terminated.astype(jnp.float32),
            nonfinite=(~finite).astype(jnp.float32),
        )
        obs = self._observe(data, info, k_obs)
        obs = jax.tree_util.tree_map(lambda x: jnp.where(jnp.isfinite(x), x, 0.0), obs)  # never feed NaN to the policy
        metrics = {f"reward/{k}": jnp.where(finite, v, 0.0) for k, v in terms.items()}
        metrics.update(
            body_pos_error_m=quantities["body_pos_err_m"],
            contact_agreement=quantities["contact_agreement"],
            terminated=terminated.astype(jnp.float32),
            nonfinite=(~finite).astype(jnp.float32),
            **{f"termination/{k}": causes[k].astype(jnp.float32) for k in self.terminations if k != "nonfinite"},
            **{f"foot_xy_error_m/{side}": quantities["foot_xy_err_m"][i] for i, side in enumerate(SIDES)},
            **{f"foot_z_error_m/{side}": quantities["foot_z_err_m"][i] for i, side in enumerate(SIDES)},
            **{f"foot_loaded/{side}": loaded[i] for i, side in enumerate(SIDES)},
        )
        if self.physics.impl == "warp":  # contacts or constraint rows dropped: the buffers are too small
            metrics["physics_overflow"] = self.physics.overflowed(data).astype(jnp.float32)
            # the solver stopped at its iteration cap (expected now and then: the caps are set low on purpose)
            metrics["solver_iteration_cap"] = self.physics.solver_capped(data).astype(jnp.float32)
        done = (terminated | truncated).astype(jnp.float32)
        return State(data, obs, reward, done, metrics, info)

    def metric_names(self) -> list[str]:
        names = [f"reward/{k}" for k in self._term_names()]
        names += ["body_pos_error_m", "contact_agreement", "terminated", "nonfinite"]
        names += [f"termination/{k}" for k in self.terminations if k != "nonfinite"]
        names += [f"{q}/{side}" for q in ("foot_xy_error_m", "foot_z_error_m", "foot_loaded") for side in SIDES]
        return names + (["physics_overflow", "solver_iteration_cap"] if self.physics.impl == "warp" else [])

    def _term_names(self) -> list[str]:
        """The active reward terms (non-zero weight), in the config's order."""
        return [t.name for t in self.reward_terms]

    def _weight(self, name: str) -> float:
        return float(getattr(self.cfg.rewards, name))

    # ------------------------------------------------------------------ hardware randomisation

    def _draw_randomisation(
        self, rng, hardware_scale: float | jax.Array = 1.0, push_scale: float | jax.Array = 1.0
    ) -> dict:
        """One episode's hardware randomisation: the nominal robot plus ``hardware_scale`` times the
        drawn deviation (observation noise scaled alike), foot pushes also times ``push_scale``."""
        hw = self.cfg.hardware
        n = self.action_size
        nominal = {
            "kp": jnp.ones(n),
            "kd": jnp.ones(n),
            "mass_kg": jnp.zeros(()),
            "push_n": jnp.zeros((2, 2)),
            "friction": jnp.ones(()),
        }
        # velocity pushes (``env.pushes``) scaled like the foot pushes: 0 in evaluation
        velocity_push = {"velocity_push": push_scale * jnp.ones(())}
        if not hw.enabled:
            return nominal | {"obs_noise": jnp.zeros(())} | velocity_push
        k = jax.random.split(rng, 5)
        drawn = {
            "kp": jax.random.uniform(k[0], (n,), minval=hw.kp_scale[0], maxval=hw.kp_scale[1]),
            "kd": jax.random.uniform(k[1], (n,), minval=hw.kd_scale[0], maxval=hw.kd_scale[1]),
            "mass_kg": jax.random.uniform(k[2], (), minval=hw.base_mass_kg[0], maxval=hw.base_mass_kg[1]),
            "push_n": push_scale * jax.random.uniform(k[3], (2, 2), minval=-hw.foot_push_n, maxval=hw.foot_push_n),
            "friction": jax.random.uniform(k[4], (), minval=hw.friction[0], maxval=hw.friction[1]),
        }
        out = {name: nominal[name] + hardware_scale * (drawn[name] - nominal[name]) for name in nominal}
        return out | {"obs_noise": hardware_scale * jnp.ones(())} | velocity_push

    def _sim_model(self, dr):
        """The MJX model one env steps: the shared one, or (hardware variant) with its drawn sliding
        friction in every geom and every explicit contact pair (robot-terrain contacts are pairs)."""
        if not self.cfg.hardware.enabled:
            return self.mx
        mu = dr["friction"]
        return self.mx.replace(
            geom_friction=self.mx.geom_friction.at[:, 0].set(mu), pair_friction=self.mx.pair_friction.at[:, 0:2].set(mu)
        )

    def _advance(self, data, target, dr):
        """One control step: ``substeps`` physics steps towards the joint ``target``."""
        if self.physics.impl == "native":  # the C stepper runs the substeps (and the scaled gains) itself
            return self.mx.step(data, target, dr["kp"], dr["kd"], dr["friction"])
        mx = self._sim_model(dr)
        return jax.lax.fori_loop(0, self.substeps, lambda _, d: mjx.step(mx, self._actuate(d, target, dr)), data)

    def _actuate(self, data, target, dr):
        """Position control with gains scaled by ``dr`` (``actuation.pd_command``)."""
        if not self.cfg.hardware.enabled:
            return data.replace(ctrl=target)
        ctrl, torque = pd_command(data.qpos[self.qadr], data.qvel[self.vadr], target, dr["kp"], dr["kd"], self.kd)
        return data.replace(ctrl=ctrl, qfrc_applied=jnp.zeros(self.mj_model.nv).at[self.vadr].set(torque))

    def _applied_wrenches(self, dr):
        """Added base mass as its weight on the pelvis; a constant horizontal push on each foot."""
        xfrc = jnp.zeros((self.mj_model.nbody, 6))
        xfrc = xfrc.at[self.root_body, 2].set(-9.81 * dr["mass_kg"])
        for i, foot in enumerate(self.foot_body_ids):
            xfrc = xfrc.at[foot, 0:2].set(dr["push_n"][i])
        return xfrc

    # ------------------------------------------------------------------ quantities

    def _body_states(self, data):
        return T.tracked_body_states(data.xpos, data.xquat, data.cvel, data.subtree_com[self.root_body], self.body_ids)

    def _foot_loads(self, data) -> jnp.ndarray:
        """Vertical load (N) on each foot: summed normal forces of its active contacts."""
        return self.contacts.foot_loads_n(data)

    def _loaded_feet(self, data, body_pos_w, frame) -> jnp.ndarray:
        """(2,) 1.0 where a foot carries ``contact_load_fraction`` of the body weight and, with
        ``contact_foothold_radius_m``, is that close to its reference foothold."""
        c = self.cfg.rewards
        loaded = self._foot_loads(data) > c.contact_load_fraction * self.body_weight_n
        if c.contact_foothold_radius_m > 0:
            feet = jnp.array(self.feet)
            off_m = jnp.linalg.norm(body_pos_w[feet] - self.ref.body_pos_w[frame][feet], axis=-1)
            loaded = loaded & (off_m <= c.contact_foothold_radius_m)
        return loaded.astype(jnp.float32)

    def _undesired_contacts(self, data, frame) -> jnp.ndarray:
        """Penalised bodies touching the terrain that the reference does not touch it with at ``frame``."""
        return jnp.sum(self.contacts.touching(data) & ~self.reference_touch[frame])

    def _soft_limits(self, frame):
        """(lower, upper) soft joint limits at reference ``frame`` (``rewards.soft_limits_at``)."""
        covers = self.cfg.rewards.joint_limit_covers_reference
        return R.soft_limits_at(self.soft_lower, self.soft_upper, self.ref.joint_pos[frame], covers)

    def _reward_inputs(self, data, states, frame, action, last_action, history):
        """What the reward terms read after a step at reference ``frame`` (``states``: the tracked
        bodies' ``_body_states``), and the quantities that terminations and metrics use."""
        ref = self.ref
        ref_states = tuple(a[frame] for a in (ref.body_pos_w, ref.body_quat_w, ref.body_lin_vel_w, ref.body_ang_vel_w))
        load_fraction = history.mean(axis=0)
        inputs = T.reward_inputs(
            body_states_w=states,
            ref_states_w=ref_states,
            ref_contact=ref.contact[frame],
            load_fraction=load_fraction,
            joint_pos=data.qpos[self.qadr],
            joint_soft_limits=self._soft_limits(frame),
            action=action,
            last_action=last_action,
            undesired_contacts=self._undesired_contacts(data, frame),
            anchor=self.anchor,
            feet=self.feet,
            hands=self.hands,
        )
        pos, ref_pos = inputs.body_pos_w, inputs.ref_pos_w
        feet = jnp.array(self.feet)
        quantities = {
            "foot_xy_err_m": jnp.linalg.norm(pos[feet, :2] - ref_pos[feet, :2], axis=-1),
            "foot_z_err_m": jnp.abs(pos[feet, 2] - ref_pos[feet, 2]),
            "pos": pos,
            "quat": inputs.body_quat_w,
            "ref_pos": ref_pos,
            "ref_quat": inputs.ref_quat_w,
            "body_pos_err_m": jnp.mean(jnp.linalg.norm(pos - inputs.target_pos_w, axis=-1)),
            "contact_agreement": R.reward_contact(ref.contact[frame], load_fraction),  # logged even for pi_0
        }
        return inputs, quantities

    def _terminations(self, q) -> dict:
        """Each enabled failure condition (``self.terminations`` but nonfinite) of a step's quantities."""
        return failure_conditions(q, self.cfg.terminations, self.anchor, self.ee, self.terminations)

    # ------------------------------------------------------------------ observations

    def _obs_inputs(self, data, info) -> T.ObsInputs:
        # every reference term is of the frame the next step is rewarded against (as BeyondMimic's command)
        target = jnp.minimum(info["frame"] + 1, self.ref.num_frames - 1)
        pos, quat, lin, ang = self._body_states(data)
        cmd_frames = jnp.minimum(target + jnp.arange(self.cfg.command_frames), self.ref.num_frames - 1)
        return T.ObsInputs(
            qpos=data.qpos,
            qvel=data.qvel,
            joint_pos=data.qpos[self.qadr],
            joint_vel=data.qvel[self.vadr],
            default_joint_pos=self.default_joint_pos,
            last_action=info["last_action"],
            body_pos_w=pos,
            body_quat_w=quat,
            body_lin_vel_w=lin,
            body_ang_vel_w=ang,
            command_joint_pos=self.ref.joint_pos[cmd_frames],
            command_joint_vel=self.ref.joint_vel[cmd_frames],
            ref_anchor_pos_w=self.ref.body_pos_w[target, self.anchor],
            ref_anchor_quat_w=self.ref.body_quat_w[target, self.anchor],
            heights_m=self.heights,
            heightmap_origin_w=self.hm_origin,
            scan_offsets_b=self.scan_offsets,
            foot_load_fraction=self._foot_loads(data) / self.body_weight_n,
            anchor=self.anchor,
            heightmap_resolution_m=self.hm_res,
        )

    def _observe(self, data, info, rng) -> dict:
        inputs = self._obs_inputs(data, info)
        clean = {t.name: t.fn(inputs) for t in self._obs_terms}
        actor = {t.name: clean[t.name] for t in self.actor_terms}
        hw = self.cfg.hardware
        noisy = [t for t in self.actor_terms if t.noise is not None] if hw.enabled else []
        for t, key in zip(noisy, jax.random.split(rng, max(len(noisy), 1))):
            scale = hw.obs_noise_scale * info["dr"]["obs_noise"] * float(getattr(hw, t.noise))
            actor[t.name] = clean[t.name] + scale * jax.random.uniform(key, clean[t.name].shape, minval=-1, maxval=1)
        return {
            "state": jnp.concatenate([v.ravel() for v in actor.values()]),
            "privileged_state": jnp.concatenate([clean[t.name].ravel() for t in self.critic_terms]),
        }

    def observation_names(self) -> list[tuple[str, int]]:
        """Actor observation terms and sizes, in order (for export): sizes from the terms' outputs."""
        if self._term_sizes is None:
            state = self._reset_spec()
            shapes = jax.eval_shape(
                lambda s: {t.name: t.fn(self._obs_inputs(s.pipeline_state, s.info)) for t in self.actor_terms}, state
            )
            self._term_sizes = [(t.name, int(np.prod(shapes[t.name].shape))) for t in self.actor_terms]
        return list(self._term_sizes)


def with_solver_options(model: mujoco.MjModel, config: EnvConfig) -> mujoco.MjModel:
    """A copy of ``model`` with the config's constraint-solver iteration caps."""
    out = copy.deepcopy(model)
    out.opt.iterations = config.solver_iterations
    out.opt.ls_iterations = config.solver_ls_iterations
    return out
