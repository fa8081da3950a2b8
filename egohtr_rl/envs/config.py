"""Environment options: rewards, observations, terminations, reset noise, hardware variant."""

from __future__ import annotations

from dataclasses import dataclass, field

from egohtr_rl.envs.native import usable_cores
from egohtr_rl.envs.pushes import PushConfig
from egohtr_rl.envs.sampling import SamplingConfig


@dataclass(frozen=True)
class RewardConfig:
    """Weights and sigmas (exp(-err^2 / sigma^2)); BeyondMimic values, plus the paper's additions."""

    anchor_pos: float = 0.5
    anchor_pos_sigma_m: float = 0.3
    anchor_ori: float = 0.5
    anchor_ori_sigma_rad: float = 0.4
    body_pos: float = 1.0
    body_pos_sigma_m: float = 0.3
    body_ori: float = 1.0
    body_ori_sigma_rad: float = 0.4
    body_lin_vel: float = 1.0
    body_lin_vel_sigma_m_s: float = 1.0
    body_ang_vel: float = 1.0
    body_ang_vel_sigma_rad_s: float = 3.14
    feet_pos_w: float = 0.5
    feet_pos_w_sigma_m: float = 0.2
    hands_pos_w: float = 0.5
    hands_pos_w_sigma_m: float = 0.3
    contact: float = 0.5  # temporal foot-contact reward; 0 gives pi_0
    contact_window_steps: int = 3
    contact_load_fraction: float = 0.2  # of body weight: a foot carrying this much counts as loaded
    # a loaded foot counts as in contact only within this distance (m, world frame) of its reference
    # foothold, so that a foot pressed on a box's side 40 cm away earns nothing; 0: anywhere (the paper's)
    contact_foothold_radius_m: float = 0.0
    action_rate: float = -0.1
    joint_limit: float = -10.0
    # widen the soft joint limits at each frame to include the reference's own pose, so that tracking a
    # reference that sits near (or at) a joint's limit costs nothing, and going past both costs as before;
    # retargeted clips can lie outside the 90 % soft range (the demo: 290 of 601 frames). On since the
    # demo's one-variable comparison (docs/results/demo_fixes/README.md): SR 0 at 378 M env steps
    # without it, 0.81 at 303 M with it, from scratch on one H100. BeyondMimic's soft limits are fixed
    # (runs recorded before this option read it as off)
    joint_limit_covers_reference: bool = True
    undesired_contacts: float = -0.1  # per touching body that the reference does not touch with
    undesired_contacts_ref_margin_m: float = 0.03  # the reference "touches" within this of the terrain
    # the reward terms (egohtr_rl/envs/terms.py), summed in this order; each weight is the field of its name
    terms: tuple[str, ...] = (
        "anchor_pos",
        "anchor_ori",
        "body_pos",
        "body_ori",
        "body_lin_vel",
        "body_ang_vel",
        "feet_pos_w",
        "hands_pos_w",
        "contact",
        "action_rate",
        "joint_limit",
        "undesired_contacts",
    )


@dataclass(frozen=True)
class TerminationConfig:
    """When an episode fails (BeyondMimic's three, plus a foothold check); a threshold of 0 turns one off
    (a negative one ends every episode at its first step)."""

    anchor_height_m: float = 0.25
    gravity_z: float = 0.8
    end_effector_height_m: float = 0.25
    # a foot farther than this from its reference foothold in xy (world frame) ends the episode: the
    # height check alone lets a foot hover 45 cm beside a box top (0: off)
    foot_pos_xy_m: float = 0.0


@dataclass(frozen=True)
class ResetNoise:
    """Uniform ranges added to the reference state at a reset (BeyondMimic)."""

    pos_xy_m: float = 0.05
    pos_z_m: float = 0.01
    rot_rad: float = 0.1
    yaw_rad: float = 0.2
    joint_pos_rad: float = 0.1
    lin_vel_m_s: float = 0.5  # x and y (world frame)
    # z; BeyondMimic's range is +-0.2 m/s (mjlab's tracking task, VELOCITY_RANGE), this project's has
    # been 0.5 on all three axes. On the demo only x and y matter (docs/results/demo_fixes/README.md)
    lin_vel_z_m_s: float = 0.5
    ang_vel_rad_s: float = 0.5

    # each drawn vector's per-axis half-width, as every reset draws it (the env's, the peers' harness)
    @property
    def pos_range_m(self) -> tuple[float, float, float]:
        return (self.pos_xy_m, self.pos_xy_m, self.pos_z_m)

    @property
    def rpy_range_rad(self) -> tuple[float, float, float]:
        return (self.rot_rad, self.rot_rad, self.yaw_rad)

    @property
    def lin_vel_range_m_s(self) -> tuple[float, float, float]:
        return (self.lin_vel_m_s, self.lin_vel_m_s, self.lin_vel_z_m_s)


@dataclass(frozen=True)
class HardwareConfig:
    """Sim-to-real variant: observation noise, per-episode randomisation, no base linear velocity in
    the actor. Gains are randomised exactly by rewriting the PD target and adding a damping force
    (the model's position actuators are shared by all envs); added base mass acts as its weight on the
    pelvis; the sliding friction of every geom and contact pair (robot-terrain contacts are explicit
    pairs) is drawn per episode and set in that env's view of the MJX model."""

    enabled: bool = False
    obs_noise_scale: float = 1.0  # multiplies the per-term noise ranges below
    gyro_noise: float = 0.2
    gravity_noise: float = 0.05
    joint_pos_noise: float = 0.01
    joint_vel_noise: float = 0.5
    kp_scale: tuple[float, float] = (0.9, 1.1)
    kd_scale: tuple[float, float] = (0.9, 1.1)
    base_mass_kg: tuple[float, float] = (-1.0, 3.0)
    foot_push_n: float = 20.0  # random horizontal force on each foot, redrawn per episode
    friction: tuple[float, float] = (0.3, 1.6)  # sliding friction range (BeyondMimic's static friction range)
    actor_hidden: tuple[str, ...] = ("base_lin_vel_b",)  # observation terms the real robot cannot measure


@dataclass(frozen=True)
class EnvConfig:
    rewards: RewardConfig = field(default_factory=RewardConfig)
    terminations: TerminationConfig = field(default_factory=TerminationConfig)
    reset_noise: ResetNoise = field(default_factory=ResetNoise)
    hardware: HardwareConfig = field(default_factory=HardwareConfig)
    sampling: SamplingConfig = field(default_factory=SamplingConfig)
    pushes: PushConfig = field(default_factory=PushConfig)  # random pushes in training (BeyondMimic's)
    height_scan: bool = True
    scan_size_m: tuple[float, float] = (1.6, 1.0)
    scan_spacing_m: float = 0.1
    command_frames: int = 1  # future reference frames in the actor's joint command
    # observation terms (egohtr_rl/envs/terms.py) in vector order; each term says whether it feeds
    # the actor, the critic or both; the height scan only with height_scan = true
    observations: tuple[str, ...] = (
        "base_ang_vel_b",
        "projected_gravity_b",
        "joint_pos_rel",
        "joint_vel",
        "last_action",
        "command",
        "anchor_pos_b",
        "anchor_rot_b",
        "height_scan",
        "base_lin_vel_b",
        "body_pos_b",
        "body_rot_b",
        "body_lin_vel_w",
        "body_ang_vel_w",
        "foot_loads",
    )
    max_episode_s: float = 10.0  # episodes also end at the clip's last frame
    # MJX constraint solver caps as mjlab's tracking task sets them (MuJoCo's defaults: 100 and 50)
    solver_iterations: int = 10
    solver_ls_iterations: int = 20
    # the physics: "auto" (MJX-Warp on a CUDA GPU with warp-lang, MuJoCo's C library without a GPU),
    # MJX's "jax" or "warp" implementation (MuJoCo Warp; pip install -e .[gpu]), or "native", MuJoCo's C
    # library on native_threads CPU threads; egohtr_rl/envs/physics.py
    physics: str = "auto"
    native_threads: int = field(default_factory=usable_cores)  # default: the cores this process may use
    warp_contacts_per_env: int = 0  # 0: the task's contact pairs' most contacts x 1.5
    warp_constraint_rows_per_env: int = 0  # 0: 4 per contact + 2 per joint
