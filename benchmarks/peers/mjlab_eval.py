"""mjlab's exported G1 tracking policy, replayed in plain MuJoCo and scored as this project scores its own.

``python benchmarks/peers/mjlab.py evaluate`` calls :func:`evaluate`. The policy is the ``RUN.onnx``
that mjlab 1.6.0 writes beside each checkpoint of ``Mjlab-Tracking-Flat-Unitree-G1``; the robot is
mjlab's own G1 (``mjlab/asset_zoo/robots/unitree_g1/xmls/g1.xml``, read from an unpacked mjlab wheel or
``pack``'s site), with mjlab's actuators, collisions, ground plane and physics options rebuilt here from
the facts of its source (cited per item below). mjlab itself is never imported: it needs MuJoCo 3.11 and
PyTorch, and this runs on this project's MuJoCo and onnxruntime.

What is mjlab's, so that its policy sees what it was trained on:

- the model: mjlab's XML with its visual meshes dropped (density 0, no contacts: they change no
  physics); position actuators Kp = armature * w^2, Kd = 2 * zeta * armature * w (w = 2 pi 10 Hz,
  zeta = 2), force-limited at the motors' effort limits, the armatures written into the joints
  (``g1_constants.py``, ``utils/spec.py: create_position_actuator``); every ``*_collision`` geom
  colliding, condim 3 and priority 1 with friction 0.6 for the feet, condim 1 for the rest
  (``FULL_COLLISION``); a plane (``terrains/terrain_entity.py``); 5 ms steps, implicitfast, 10 solver
  and 20 line-search iterations (``tracking_env_cfg.py``, ``sim/sim.py: MujocoCfg``), 4 steps per action;
- the actor observation, term by term in the order the file's ``observation_names`` gives
  (:data:`TERM_SIZES`), computed after a forward pass as mjlab's env does before it observes;
- the command frame: mjlab's reset puts the command at frame 0 and its reset-path command update
  advances it to 1 before the first observation (``tasks/tracking/mdp/commands.py: _update_command``;
  ``envs/manager_based_rl_env.py: reset``), so the policy is shown frame k + 1 before its k-th action and
  that step is judged against frame k + 1, as this project's env does;
- the action: joint target = default pose + scale * action, in mjlab's joint order
  (``envs/mdp/actions/actions.py``), the scale 0.25 * effort limit / Kp (``G1_ACTION_SCALE``).

What is this project's, so that both policies are scored alike (``egohtr_rl/train/evaluate.py``):

- the start: the reference's first frame plus the project's reset noise (``EnvConfig.reset_noise``,
  drawn as ``TrackingEnv.reset_at`` draws it, joints clipped to its soft limits), one noise-free
  episode beside the noisy ones;
- failure: the env's own ``egohtr_rl.envs.tracking.failure_conditions``, through ``replay_failures`` (anchor
  height, gravity, end-effector height and, if on, foot xy, with the thresholds of ``EnvConfig.terminations``) plus a
  non-finite state, judged on the kinematics ``mj_step`` leaves (the last substep's, as the project's env and mjlab's
  termination manager both read them);
- success: the episode reaches the clip's last frame; the body error: the tracked bodies' mean
  distance to the reference re-anchored at the robot's anchor (``terms.relative_targets``), over the
  noisy episodes' steps, as ``body_pos_error_mm`` in ``eval.json``.

Observation noise is off, as in the project's evaluation of a task without the hardware variant;
``obs_noise=True`` adds mjlab's own actor noise (``tracking_env_cfg.py``), as mjlab's ``evaluate.py``
does. mjlab's startup randomisation (encoder bias, foot friction, torso COM) is not drawn: nominal robot.
"""

from __future__ import annotations

import dataclasses
import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from egohtr_rl.errors import InputError
from egohtr_rl.motion import rotations as rot

MJLAB_VERSION = "1.6.0"
G1_XML = Path("asset_zoo") / "robots" / "unitree_g1" / "xmls" / "g1.xml"  # inside the mjlab package

# ---------------------------------------------------------------------------------------------------- the model
# mjlab/utils/actuator.py: reflected_inertia_from_two_stage_planetary; mjlab/asset_zoo/robots/unitree_g1/
# g1_constants.py: the motors' rotor inertias and gear ratios, effort limits, and the PD design


def _two_stage_planetary(rotor: tuple[float, float, float], gear: tuple[float, float, float]) -> float:
    return rotor[0] * (gear[1] * gear[2]) ** 2 + rotor[1] * gear[2] ** 2 + rotor[2]


MOTORS = {  # name: (armature kg m^2, effort limit N m)
    "5020": (_two_stage_planetary((0.139e-4, 0.017e-4, 0.169e-4), (1, 1 + 46 / 18, 1 + 56 / 16)), 25.0),
    "7520_14": (_two_stage_planetary((0.489e-4, 0.098e-4, 0.533e-4), (1, 4.5, 1 + 48 / 22)), 88.0),
    "7520_22": (_two_stage_planetary((0.489e-4, 0.109e-4, 0.738e-4), (1, 4.5, 5)), 139.0),
    "4010": (_two_stage_planetary((0.068e-4, 0.0, 0.0), (1, 5, 5)), 5.0),
}
NATURAL_FREQ = 10 * 2.0 * 3.1415926535  # rad/s, as g1_constants.py writes it
DAMPING_RATIO = 2.0
ACTION_SCALE_FRACTION = 0.25  # G1_ACTION_SCALE = 0.25 * effort_limit / stiffness
# G1_ARTICULATION's actuator groups in its order: joint patterns (re.fullmatch), motor, how many motors
# (waist pitch/roll and the ankles are linkages driven by two 5020s: twice the armature, Kp, Kd and effort)
_5020_JOINTS = (r".*_elbow_joint", r".*_shoulder_pitch_joint", r".*_shoulder_roll_joint", r".*_shoulder_yaw_joint")
ACTUATOR_GROUPS = (
    ((*_5020_JOINTS, r".*_wrist_roll_joint"), "5020", 1),
    ((r".*_hip_pitch_joint", r".*_hip_yaw_joint", r"waist_yaw_joint"), "7520_14", 1),
    ((r".*_hip_roll_joint", r".*_knee_joint"), "7520_22", 1),
    ((r".*_wrist_pitch_joint", r".*_wrist_yaw_joint"), "4010", 1),
    ((r"waist_pitch_joint", r"waist_roll_joint"), "5020", 2),
    ((r".*_ankle_pitch_joint", r".*_ankle_roll_joint"), "5020", 2),
)
# g1_constants.py: FULL_COLLISION (re.match on geom names, the first pattern that matches wins)
COLLISION_GEOMS = r".*_collision"
FOOT_GEOMS = r"^(left|right)_foot[1-7]_collision$"
FOOT_FRICTION = 0.6
# tracking_env_cfg.py (SimulationCfg) over sim/sim.py's MujocoCfg defaults
PHYSICS = {
    "timestep": 0.005,
    "iterations": 10,
    "ls_iterations": 20,
    "tolerance": 1e-8,
    "ls_tolerance": 0.01,
    "ccd_iterations": 50,
    "impratio": 1.0,
}
DECIMATION = 4
CONTROL_DT_S = PHYSICS["timestep"] * DECIMATION


@dataclass(frozen=True)
class Actuator:
    joint: str
    stiffness: float
    damping: float
    effort_limit: float
    armature: float

    @property
    def action_scale(self) -> float:
        return ACTION_SCALE_FRACTION * self.effort_limit / self.stiffness


def g1_actuators(joint_names: tuple[str, ...]) -> list[Actuator]:
    """mjlab's G1 actuators in the order it adds them: group by group, each group's joints in model
    order (``entity/entity.py: _add_actuators``)."""
    out, taken = [], set()
    for patterns, motor, count in ACTUATOR_GROUPS:
        armature, effort = MOTORS[motor]
        armature *= count
        for name in joint_names:
            if any(re.fullmatch(p, name) for p in patterns):
                out.append(
                    Actuator(
                        name,
                        armature * NATURAL_FREQ**2,
                        2.0 * DAMPING_RATIO * armature * NATURAL_FREQ,
                        effort * count,
                        armature,
                    )
                )
                taken.add(name)
    missing = [n for n in joint_names if n not in taken]
    if missing:
        raise ValueError(f"mjlab's G1 actuator groups do not cover {missing}")
    return out


def find_g1_xml(src: Path) -> Path:
    """mjlab's G1 XML under ``src``: an unpacked mjlab wheel or ``pack``'s site (``mjlab/`` inside), or
    the ``mjlab`` package directory itself."""
    for candidate in (src / "mjlab" / G1_XML, src / G1_XML):
        if candidate.is_file():
            return candidate
    raise InputError(
        src, None, f"no mjlab/{G1_XML.as_posix()} under it (pass the unpacked mjlab {MJLAB_VERSION} wheel)"
    )


def build_model(xml: Path) -> mujoco.MjModel:
    """mjlab's tracking scene for one G1 on its ground plane, in this MuJoCo (module docstring)."""
    try:
        spec = mujoco.MjSpec.from_file(str(xml))
    except Exception as err:  # MuJoCo's parser error
        raise InputError(xml, None, f"MuJoCo cannot read it: {str(err).splitlines()[0][:200]}") from None
    for geom in [g for g in spec.geoms if g.type == mujoco.mjtGeom.mjGEOM_MESH]:
        spec.delete(geom)
    for mesh in list(spec.meshes):
        spec.delete(mesh)
    for geom in spec.geoms:
        if re.match(COLLISION_GEOMS, geom.name):
            foot = re.match(FOOT_GEOMS, geom.name) is not None
            geom.contype, geom.conaffinity = 1, 1
            geom.condim, geom.priority = (3, 1) if foot else (1, 0)
            if foot:
                geom.friction[0] = FOOT_FRICTION
        else:
            geom.contype, geom.conaffinity = 0, 0
    joints = tuple(j.name for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_HINGE)
    try:
        actuators = g1_actuators(joints)
    except ValueError as err:
        raise InputError(xml, None, f"not mjlab's G1: {err}") from None
    for a in actuators:
        act = spec.add_actuator(name=a.joint, target=a.joint)
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.dyntype = mujoco.mjtDyn.mjDYN_NONE
        act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        act.gainprm[0] = a.stiffness
        act.biasprm[1] = -a.stiffness
        act.biasprm[2] = -a.damping
        act.inheritrange = 0.0
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE  # targets beyond the joint range are allowed
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange[:] = [-a.effort_limit, a.effort_limit]
        spec.joint(a.joint).armature = a.armature
    spec.worldbody.add_body(name="terrain").add_geom(
        name="terrain", type=mujoco.mjtGeom.mjGEOM_PLANE, size=(0, 0, 0.01)
    )
    model = spec.compile()
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    model.opt.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    model.opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    model.opt.jacobian = mujoco.mjtJacobian.mjJAC_AUTO
    model.opt.gravity[:] = (0.0, 0.0, -9.81)
    for name, value in PHYSICS.items():
        setattr(model.opt, name, value)
    return model


# ---------------------------------------------------------------------------------------------------- the policy
# mjlab/rl/exporter_utils.py (get_base_metadata, attach_metadata_to_onnx: lists as comma-separated text,
# numbers with 3 decimals, nested lists joined by ";") and tasks/tracking/rl/runner.py (anchor_body_name,
# body_names; inputs obs (1, n) and time_step (1, 1); outputs actions and the clip's frame at time_step)
METADATA = (
    "joint_names",
    "default_joint_pos",
    "action_scale",
    "joint_stiffness",
    "joint_damping",
    "observation_names",
    "anchor_body_name",
    "body_names",
)
MOTION_OUTPUTS = ("joint_pos", "joint_vel", "body_pos_w", "body_quat_w", "body_lin_vel_w", "body_ang_vel_w")
METADATA_DECIMALS = 3  # list_to_csv_str's precision: the gains in the file are rounded to it


def term_sizes(num_joints: int) -> dict[str, int]:
    """The actor terms of mjlab's tracking task (``tasks/tracking/tracking_env_cfg.py``, ``actor_terms``)
    and their sizes; the file's ``observation_names`` says which of them, in which order."""
    j = num_joints
    return {
        "command": 2 * j,  # generated_commands: the reference joint positions, then velocities
        "motion_anchor_pos_b": 3,  # the reference anchor's position in the robot anchor's frame
        "motion_anchor_ori_b": 6,  # first two columns of the rotation robot anchor -> reference anchor
        "base_lin_vel": 3,  # builtin_sensor robot/imu_lin_vel: velocimeter at imu_in_pelvis
        "base_ang_vel": 3,  # builtin_sensor robot/imu_ang_vel: gyro at imu_in_pelvis
        "joint_pos": j,  # joint_pos_rel: relative to the default pose
        "joint_vel": j,  # joint_vel_rel: relative to the default velocity (0)
        "actions": j,  # last_action: the raw action of the previous step
    }


# the half-widths of mjlab's actor noise (tracking_env_cfg.py, Unoise), only with obs_noise
MJLAB_OBS_NOISE = {
    "motion_anchor_pos_b": 0.25,
    "motion_anchor_ori_b": 0.05,
    "base_lin_vel": 0.5,
    "base_ang_vel": 0.2,
    "joint_pos": 0.01,
    "joint_vel": 0.5,
}


def _csv(text: str) -> list[str]:
    return [x.strip() for x in text.split(",")] if text.strip() else []


@dataclass(frozen=True)
class MjlabPolicy:
    path: Path
    session: object
    joint_names: tuple[str, ...]
    default_joint_pos: np.ndarray
    action_scale: np.ndarray  # the file's, 3 decimals
    stiffness: np.ndarray
    damping: np.ndarray
    observation_names: tuple[str, ...]
    term_scale: np.ndarray  # per term
    term_clip: np.ndarray  # (terms, 2)
    anchor_body_name: str
    body_names: tuple[str, ...]
    obs_size: int
    outputs: tuple[str, ...]

    def run(self, obs: np.ndarray, time_step: int, outputs=("actions",)) -> list[np.ndarray]:
        feed = {"obs": obs[None].astype(np.float32), "time_step": np.array([[time_step]], np.float32)}
        return [o[0] for o in self.session.run(list(outputs), feed)]

    def act(self, obs: np.ndarray, time_step: int) -> np.ndarray:
        return self.run(obs, time_step)[0].astype(np.float64)


def _floats(path: Path, meta: dict, key: str, n: int | None) -> np.ndarray:
    try:
        values = np.array([float(x) for x in _csv(meta[key])])
    except ValueError:
        raise InputError(
            path, f"metadata.{key}", f"not a comma-separated list of numbers: {meta[key][:80]!r}"
        ) from None
    if n is not None and len(values) != n:
        raise InputError(path, f"metadata.{key}", f"{len(values)} values, expected {n} (one per joint_names entry)")
    return values


def load_policy(path: Path) -> MjlabPolicy:
    """An mjlab tracking policy (its ``RUN.onnx``): its metadata parsed and checked against its graph."""
    import onnx
    import onnxruntime as ort

    if not path.is_file():
        raise InputError(path, None, "no such file")
    try:
        model = onnx.load(str(path))
    except Exception as err:  # onnx's protobuf decode error
        raise InputError(path, None, f"not an ONNX model: {str(err).splitlines()[0][:200]}") from None
    meta = {p.key: p.value for p in model.metadata_props}
    for key in METADATA:
        if key not in meta:
            raise InputError(
                path,
                f"metadata.{key}",
                f"missing (mjlab {MJLAB_VERSION}'s tracking export writes it: mjlab/rl/exporter_utils.py, "
                "mjlab/tasks/tracking/rl/runner.py)",
            )
    joints = tuple(_csv(meta["joint_names"]))
    n = len(joints)
    names = tuple(_csv(meta["observation_names"]))
    sizes = term_sizes(n)
    unknown = [t for t in names if t not in sizes]
    if unknown:
        raise InputError(
            path,
            "metadata.observation_names",
            f"{', '.join(unknown)}: not a term of mjlab's tracking actor ({', '.join(sizes)})",
        )
    k = len(names)
    scale = np.ones(k)
    clip = np.tile([-np.inf, np.inf], (k, 1))
    # the per-term options mjlab's exporter also writes: scale (a number), clip (min;max)
    for key, width in (("observation_terms_scale", 1), ("observation_terms_clip", 2)):
        if key not in meta:
            continue
        try:
            values = np.array([[float(x) for x in p.split(";")] for p in _csv(meta[key])])
        except ValueError:
            values = np.zeros((0, 0))
        if values.shape != (k, width):
            raise InputError(path, f"metadata.{key}", f"expected {k} entries of {width} number(s), one per term")
        if width == 1:
            scale = values[:, 0]
        else:
            clip = values
    history = _csv(meta.get("observation_terms_history_length", ""))
    if any(h not in ("0", "0.000") for h in history):
        raise InputError(path, "metadata.observation_terms_history_length", "observation history is not supported")
    inputs = {i.name: i for i in model.graph.input}
    outputs = tuple(o.name for o in model.graph.output)
    if set(inputs) != {"obs", "time_step"} or "actions" not in outputs:
        raise InputError(
            path,
            "graph",
            f"inputs {sorted(inputs)}, outputs {list(outputs)}: expected inputs obs and time_step and an "
            "actions output (mjlab's tracking export)",
        )
    dims = [d.dim_value for d in inputs["obs"].type.tensor_type.shape.dim]
    expected = sum(sizes[t] for t in names)
    if len(dims) != 2 or dims[1] not in (0, expected):  # 0: a symbolic size (mjlab exports fixed ones)
        raise InputError(
            path, "graph.obs", f"shape {dims}, but observation_names ({', '.join(names)}) add up to {expected}"
        )
    try:
        options = ort.SessionOptions()
        options.intra_op_num_threads = 1  # one small MLP a step: threads cost more than they give
        session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    except Exception as err:  # onnxruntime's own exception types
        raise InputError(path, None, f"onnxruntime cannot load the model: {str(err).splitlines()[0][:200]}") from None
    return MjlabPolicy(
        path=path,
        session=session,
        joint_names=joints,
        default_joint_pos=_floats(path, meta, "default_joint_pos", n),
        action_scale=_floats(path, meta, "action_scale", n),
        stiffness=_floats(path, meta, "joint_stiffness", n),
        damping=_floats(path, meta, "joint_damping", n),
        observation_names=names,
        term_scale=scale,
        term_clip=clip,
        anchor_body_name=meta["anchor_body_name"].strip(),
        body_names=tuple(_csv(meta["body_names"])),
        obs_size=expected,
        outputs=outputs,
    )


# ---------------------------------------------------------------------------------------------------- the clip
# mjlab/tasks/tracking/mdp/commands.py: MotionLoader reads these arrays, frames first, the joints in the
# robot's joint order and the bodies in its body order (robot.body_names: the model's, world left out)
MOTION_ARRAYS = ("joint_pos", "joint_vel", "body_pos_w", "body_quat_w", "body_lin_vel_w", "body_ang_vel_w")


def load_motion(path: Path, num_joints: int, num_bodies: int) -> dict[str, np.ndarray]:
    """mjlab's motion npz, checked: every array the loader reads, their shapes, 50 fps where it says."""
    if not path.is_file():
        raise InputError(path, None, "no such file")
    try:
        with np.load(path) as z:
            arrays = {k: np.asarray(z[k]) for k in z.files}
    except Exception as err:  # not an npz
        raise InputError(path, None, f"not an npz archive: {str(err).splitlines()[0][:200]}") from None
    widths = {"joint_pos": (num_joints,), "joint_vel": (num_joints,), "body_quat_w": (num_bodies, 4)}
    frames = None
    for key in MOTION_ARRAYS:
        if key not in arrays:
            raise InputError(path, key, f"missing (mjlab's motion loader reads {', '.join(MOTION_ARRAYS)})")
        a = arrays[key]
        want = widths.get(key, (num_bodies, 3))
        if a.ndim != len(want) + 1 or a.shape[1:] != want or (frames is not None and len(a) != frames):
            raise InputError(
                path, key, f"shape {a.shape}, expected ({frames or 'frames'}, {', '.join(map(str, want))})"
            )
        if not np.issubdtype(a.dtype, np.number) or not np.all(np.isfinite(a)):
            raise InputError(path, key, "holds non-finite or non-numeric values")
        frames = len(a)
    if frames < 2:
        raise InputError(path, "joint_pos", f"{frames} frame(s): a clip needs at least 2")
    if "fps" in arrays:
        fps = np.asarray(arrays["fps"]).reshape(-1)
        fps = float(fps[0]) if fps.size and np.issubdtype(fps.dtype, np.number) else float("nan")
        if not abs(fps - 1.0 / CONTROL_DT_S) <= 1e-6:
            raise InputError(path, "fps", f"{fps:g}: mjlab's tracking task reads one frame per 0.02 s step (50)")
    return {k: arrays[k].astype(np.float64) for k in MOTION_ARRAYS}


# ---------------------------------------------------------------------------------------------------- the replay


class Replay:
    """mjlab's policy on mjlab's G1 in plain MuJoCo, one episode at a time, scored by this project's rules."""

    def __init__(self, model: mujoco.MjModel, policy: MjlabPolicy, motion: dict[str, np.ndarray], env_config=None):
        import jax
        import jax.numpy as jnp

        from egohtr_rl.envs import jmath
        from egohtr_rl.envs import terms as T
        from egohtr_rl.envs.config import EnvConfig
        from egohtr_rl.envs.tracking import ANCHOR_INDEX, enabled_terminations, replay_failures
        from egohtr_rl.robot import g1

        self.model, self.policy, self.motion = model, policy, motion
        self.cfg = env_config or EnvConfig()
        self.g1 = g1
        self.joints = g1.actuated_joint_names(model)  # mjlab's robot.joint_names: the hinges in model order
        self.bodies = g1.body_names(model)  # mjlab's robot.body_names: the motion's body axis
        p = policy
        if p.joint_names != self.joints:
            raise InputError(
                p.path, "metadata.joint_names", f"{list(p.joint_names)} is not the G1's joint order {list(self.joints)}"
            )
        for name in (*p.body_names, p.anchor_body_name):
            if name not in self.bodies:
                raise InputError(p.path, "metadata.body_names", f"{name!r} is not a body of mjlab's G1")
        self.actuators = g1_actuators(self.joints)
        by_joint = {a.joint: a for a in self.actuators}
        tol = 0.5 * 10.0**-METADATA_DECIMALS + 1e-9
        for key, field, mine in (
            ("joint_stiffness", "stiffness", p.stiffness),
            ("joint_damping", "damping", p.damping),
            ("action_scale", "action_scale", p.action_scale),
        ):
            ours = np.array([getattr(by_joint[j], field) for j in self.joints])
            bad = np.flatnonzero(np.abs(ours - mine) > tol)
            if bad.size:
                j = bad[0]
                raise InputError(
                    p.path,
                    f"metadata.{key}",
                    f"{self.joints[j]}: {mine[j]:g} in the file, {ours[j]:.6g} in mjlab {MJLAB_VERSION}'s G1 "
                    f"(g1_constants.py): a policy of another robot configuration",
                )
        # the gains and scale at full precision (the file rounds them to 3 decimals); the default pose the file's
        self.action_scale = np.array([by_joint[j].action_scale for j in self.joints])
        self.default = p.default_joint_pos
        self.qadr = g1.joint_qpos_indices(model, self.joints)
        self.vadr = g1.joint_dof_indices(model, self.joints)
        self.ctrl_of_joint = np.array([model.actuator(j).id for j in self.joints])
        self.anchor_id = model.body(p.anchor_body_name).id
        self.motion_anchor = self.bodies.index(p.anchor_body_name)
        self.sensor = {}
        for key, sensor in (("base_lin_vel", "imu_lin_vel"), ("base_ang_vel", "imu_ang_vel")):
            try:
                s = model.sensor(sensor)
            except KeyError:
                raise InputError(
                    p.path, "metadata.observation_names", f"{key} needs the G1's {sensor} sensor"
                ) from None
            self.sensor[key] = slice(int(s.adr[0]), int(s.adr[0]) + int(s.dim[0]))
        self.frames = len(motion["joint_pos"])
        self.check_clip()

        # this project's scoring: its tracked bodies, anchor and end effectors, its terminations
        self.tracked = np.array([model.body(b).id for b in g1.TRACKED_BODIES])
        motion_index = [self.bodies.index(b) for b in g1.TRACKED_BODIES]
        self.ref_pos = motion["body_pos_w"][:, motion_index]
        self.ref_quat = motion["body_quat_w"][:, motion_index]
        self.anchor = ANCHOR_INDEX
        self.terminations = enabled_terminations(self.cfg.terminations)
        soft = g1.soft_joint_limits(model, self.joints)
        self.soft_lower, self.soft_upper = soft

        def score(pos, quat, ref_pos, ref_quat):
            # the quantities as the env's _reward_inputs makes them, scored by the env's own conditions
            t_pos, _ = T.relative_targets(pos, quat, ref_pos, ref_quat, self.anchor)
            causes = replay_failures(pos, quat, ref_pos, ref_quat, self.cfg.terminations, self.terminations)
            return jnp.mean(jnp.linalg.norm(pos - t_pos, axis=-1)), causes

        self._score = jax.jit(score)
        self._quat_from_euler = jmath.quat_from_euler_small

    def check_clip(self) -> None:
        """The clip the policy file carries (mjlab bakes it into the graph) is the one given: its first
        and last frame, and a time step past the end clamped to the last."""
        p = self.policy
        if not all(o in p.outputs for o in ("joint_pos", "body_pos_w")):
            return
        obs = np.zeros(p.obs_size)
        motion_bodies = [self.bodies.index(b) for b in p.body_names]
        for t, frame in ((0, 0), (self.frames - 1, self.frames - 1), (self.frames + 10**6, self.frames - 1)):
            joint_pos, body_pos = p.run(obs, t, ("joint_pos", "body_pos_w"))
            diff = max(
                float(np.abs(joint_pos - self.motion["joint_pos"][frame]).max()),
                float(np.abs(body_pos - self.motion["body_pos_w"][frame, motion_bodies]).max()),
            )
            if diff > 1e-4:
                raise InputError(
                    p.path,
                    "joint_pos",
                    f"the clip in the policy file differs from the motion given at frame {frame} (by {diff:.3g}): "
                    "it was trained on another clip",
                )

    # ------------------------------------------------------------------ start

    def reset(self, data: mujoco.MjData, rng: np.random.Generator | None) -> None:
        """``data`` at the clip's first frame plus the project's reset noise (``TrackingEnv.reset_at``:
        the same components and ranges, uniform); ``rng`` None: no noise."""
        from egohtr_rl.envs import rewards as R

        n, m, frame = self.cfg.reset_noise, self.motion, 0
        root = self.bodies.index(self.g1.ROOT_BODY)

        def noise(shape, scale):
            return np.zeros(shape) if rng is None else rng.uniform(-1.0, 1.0, shape) * scale

        pos = m["body_pos_w"][frame, root] + noise(3, np.array(n.pos_range_m))
        rpy = noise(3, np.array(n.rpy_range_rad))
        quat = rot.quat_mul(np.asarray(self._quat_from_euler(*rpy), np.float64), m["body_quat_w"][frame, root])
        lower, upper = R.soft_limits_at(
            self.soft_lower, self.soft_upper, m["joint_pos"][frame], self.cfg.rewards.joint_limit_covers_reference
        )
        joints = np.clip(
            m["joint_pos"][frame] + noise(len(self.joints), n.joint_pos_rad), np.asarray(lower), np.asarray(upper)
        )
        lin = m["body_lin_vel_w"][frame, root] + noise(3, np.array(n.lin_vel_range_m_s))
        ang_w = m["body_ang_vel_w"][frame, root] + noise(3, n.ang_vel_rad_s)
        mujoco.mj_resetData(self.model, data)
        data.qpos[0:3], data.qpos[3:7], data.qpos[self.qadr] = pos, quat, joints
        data.qvel[0:3] = lin
        data.qvel[3:6] = rot.matrix_from_quat(quat).T @ ang_w  # the free joint's angular velocity: body frame
        data.qvel[self.vadr] = m["joint_vel"][frame]
        data.ctrl[self.ctrl_of_joint] = self.default
        mujoco.mj_forward(self.model, data)

    # ------------------------------------------------------------------ observe

    def terms(self, data: mujoco.MjData, frame: int, last_action: np.ndarray) -> dict[str, np.ndarray]:
        """Every actor term of mjlab's tracking task for ``data`` (after a forward pass) and the
        command at ``frame``, clean (``tasks/tracking/mdp/observations.py``, ``envs/mdp/observations.py``)."""
        m = self.motion
        p_robot, q_robot = data.xpos[self.anchor_id], data.xquat[self.anchor_id]
        p_ref, q_ref = m["body_pos_w"][frame, self.motion_anchor], m["body_quat_w"][frame, self.motion_anchor]
        r_robot = rot.matrix_from_quat(q_robot)
        rel = rot.matrix_from_quat(rot.quat_mul(rot.quat_conj(q_robot), q_ref))
        return {
            "command": np.concatenate([m["joint_pos"][frame], m["joint_vel"][frame]]),
            "motion_anchor_pos_b": r_robot.T @ (p_ref - p_robot),
            "motion_anchor_ori_b": rel[:, :2].reshape(-1),
            "base_lin_vel": data.sensordata[self.sensor["base_lin_vel"]].copy(),
            "base_ang_vel": data.sensordata[self.sensor["base_ang_vel"]].copy(),
            "joint_pos": data.qpos[self.qadr] - self.default,
            "joint_vel": data.qvel[self.vadr].copy(),
            "actions": np.asarray(last_action, np.float64).copy(),
        }

    def observe(
        self, data: mujoco.MjData, frame: int, last_action: np.ndarray, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """The actor vector in the file's term order: noise (``rng``: mjlab's), clip, scale, as mjlab's
        observation manager applies them (``managers/observation_manager.py``)."""
        terms = self.terms(data, frame, last_action)
        parts = []
        for i, name in enumerate(self.policy.observation_names):
            v = terms[name]
            if rng is not None and name in MJLAB_OBS_NOISE:
                v = v + rng.uniform(-1.0, 1.0, v.shape) * MJLAB_OBS_NOISE[name]
            parts.append(np.clip(v, *self.policy.term_clip[i]) * self.policy.term_scale[i])
        return np.concatenate(parts)

    # ------------------------------------------------------------------ one episode

    def episode(self, rng: np.random.Generator | None, obs_rng: np.random.Generator | None = None) -> dict:
        """From the clip's first frame (noise from ``rng``) until a termination or the last frame: its end
        frame, termination (None: it reached the end), steps alive, summed body errors and start speed."""
        model, data = self.model, mujoco.MjData(self.model)
        self.reset(data, rng)
        start_speed = float(np.linalg.norm(data.qvel[0:2]))
        action = np.zeros(len(self.joints))
        body_err = world_err = 0.0
        steps, end, cause = 0, self.frames - 1, None
        bad = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL)
        for frame in range(1, self.frames):
            obs = self.observe(data, frame, action, obs_rng)
            action = self.policy.act(obs, frame)
            data.ctrl[self.ctrl_of_joint] = self.default + self.action_scale * action
            warnings = sum(data.warning[w].number for w in bad)
            mujoco.mj_step(model, data, DECIMATION)
            steps += 1
            finite = np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
            if not finite or sum(data.warning[w].number for w in bad) > warnings:
                end, cause = frame, "nonfinite"  # MuJoCo reset a blown-up state to the model's defaults
                break
            pos, quat = data.xpos[self.tracked].copy(), data.xquat[self.tracked].copy()
            err, causes = self._score(pos, quat, self.ref_pos[frame], self.ref_quat[frame])
            body_err += float(err)
            world_err += float(np.linalg.norm(pos - self.ref_pos[frame], axis=-1).mean())
            fired = [k for k in self.terminations if k != "nonfinite" and bool(causes[k])]
            if fired:
                end, cause = frame, fired[0]
                break
            mujoco.mj_forward(model, data)  # mjlab observes after a forward pass (envs/manager_based_rl_env.py)
        return {
            "end_frame": end,
            "termination": cause,
            "steps": steps,
            "body_err_sum_m": body_err,
            "world_err_sum_m": world_err,
            "start_speed_xy_m_s": round(start_speed, 4),
        }


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def evaluate(
    onnx_path: Path,
    motion_path: Path,
    mjlab_src: Path,
    trials: int = 64,
    seed: int = 0,
    task: Path | None = None,
    obs_noise: bool = False,
) -> dict:
    """``trials`` noisy episodes from the clip's first frame and one noise-free, scored as
    ``egohtr_rl/train/evaluate.py`` scores the project's (``success_rate``, ``body_pos_error_mm``,
    ``mean_episode_fraction``, ...); ``task``: take the reset noise and terminations from that task's
    ``[env]`` (default: the project's defaults)."""
    import onnxruntime  # noqa: F401 (fail here, not mid-run, where it is missing)

    if trials < 1:
        raise InputError(None, "--trials", f"{trials}: at least 1")
    env_config = None
    if task is not None:
        from egohtr_rl.train.config import load_run_config

        env_config = load_run_config(task).env
    xml = find_g1_xml(mjlab_src)
    model = build_model(xml)
    policy = load_policy(onnx_path)
    from egohtr_rl.robot import g1

    motion = load_motion(motion_path, len(g1.actuated_joint_names(model)), len(g1.body_names(model)))
    replay = Replay(model, policy, motion, env_config)
    rng = np.random.default_rng(seed)
    obs_rng = np.random.default_rng(seed + 1) if obs_noise else None
    noisy = [replay.episode(rng, obs_rng) for _ in range(trials)]
    clean = replay.episode(None)  # the reference state itself, clean observations
    needed = replay.frames - 1
    steps = sum(e["steps"] for e in noisy)
    counts: dict[str, int] = {}
    for e in noisy:
        key = e["termination"] or "reached_end"
        counts[key] = counts.get(key, 0) + 1
    return {
        "policy": str(onnx_path),
        "policy_sha256": _sha256(onnx_path),
        "motion": str(motion_path),
        "motion_sha256": _sha256(motion_path),
        "mjlab_g1_xml": str(xml),
        "mujoco": mujoco.__version__,
        "frames": replay.frames,
        "trials": trials,
        "seed": seed,
        "observation_names": list(policy.observation_names),
        "mjlab_obs_noise": obs_noise,
        "reset_noise": dataclasses.asdict(replay.cfg.reset_noise),
        "terminations": dataclasses.asdict(replay.cfg.terminations),
        "success_rate": sum(e["termination"] is None for e in noisy) / trials,
        "success_noise_free": float(clean["termination"] is None),
        "body_pos_error_mm": 1e3 * sum(e["body_err_sum_m"] for e in noisy) / max(steps, 1),
        "body_pos_error_world_mm": 1e3 * sum(e["world_err_sum_m"] for e in noisy) / max(steps, 1),
        "mean_episode_fraction": sum(e["steps"] for e in noisy) / (trials * needed),
        "mean_end_frame": sum(e["end_frame"] for e in noisy) / trials,
        "noise_free_end_frame": clean["end_frame"],
        "noise_free_termination": clean["termination"],
        "terminations_first_frame": dict(sorted(counts.items())),
        "episodes": [
            {"trial": i, **{k: e[k] for k in ("end_frame", "termination", "start_speed_xy_m_s")}}
            for i, e in enumerate(noisy)
        ],
    }
