"""Drive plain MuJoCo (CPU, not MJX) from a policy.onnx file alone: observations are rebuilt from
the file's metadata, the reference comes out of the graph. Used at export (sim-to-sim check) and by
``egohtr-rl play``."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import jax
import mujoco
import numpy as np
import onnxruntime as ort

from egohtr_rl.envs import terms as T
from egohtr_rl.envs.config import RewardConfig
from egohtr_rl.envs.setup import build_parts
from egohtr_rl.errors import InputError
from egohtr_rl.export.policy_file import (
    PolicyMetadata,
    check_graph,
    metadata_of,
    parse_metadata,
    read_metadata,
    read_model,
)
from egohtr_rl.export.step_rewards import StepRewards, StepScorer, step_scorer
from egohtr_rl.motion.rotations import matrix_from_quat
from egohtr_rl.project import resolve_recorded, where_recorded
from egohtr_rl.render import render_qpos
from egohtr_rl.robot import g1
from egohtr_rl.scene.heightmap import Heightmap
from egohtr_rl.scene.scan import ScanPattern
from egohtr_rl.train.config import load_run_config


def _rotate_inv(q, v):
    return matrix_from_quat(q).T @ v


@dataclass
class OnnxPolicy:
    session: object
    metadata: PolicyMetadata  # a dict of the file's metadata fields is parsed on construction
    reference: dict[str, np.ndarray]  # (T, ...) every output but actions
    path: Path | None = None  # the file, named in errors

    def __post_init__(self):
        if not isinstance(self.metadata, PolicyMetadata):
            self.metadata = parse_metadata(self.metadata, self.path)

    @property
    def num_frames(self) -> int:
        return self.metadata.motion_frames

    def act(self, obs: np.ndarray, t: int) -> np.ndarray:
        return self.session.run(
            ["actions"], {"obs": obs[None].astype(np.float32), "time_step": np.array([[t]], np.float32)}
        )[0][0]


def load_onnx_policy(path: Path) -> OnnxPolicy:
    """A policy file, its metadata parsed and checked against its graph, and the clip it holds."""
    model = read_model(path)
    meta = metadata_of(model, path)
    check_graph(meta, model, path)
    try:
        session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    except Exception as err:  # onnxruntime's own exception types
        raise InputError(path, None, f"onnxruntime cannot load the model: {str(err).splitlines()[0][:200]}") from None
    n_obs = session.get_inputs()[0].shape[1]
    names = [o.name for o in session.get_outputs()][1:]
    frames = meta.motion_frames
    ref = {n: [] for n in names}
    for t in range(frames):
        out = session.run(names, {"obs": np.zeros((1, n_obs), np.float32), "time_step": np.array([[t]], np.float32)})
        for n, v in zip(names, out):
            ref[n].append(v[0])
    return OnnxPolicy(session, meta, {n: np.stack(v) for n, v in ref.items()}, path)


def task_of_policy(path: Path) -> Path:
    """The task file a policy was exported from (its ``task_file`` metadata), if it exists here."""
    task = read_metadata(path).task_file
    if task is None:
        raise InputError(
            path, "metadata.task_file", "names no task file (exported before it was recorded); pass --task"
        )
    found = resolve_recorded(task)  # relative to the project root (older files: the exporting machine's path)
    if not found.is_file():
        raise InputError(path, "metadata.task_file", f"{where_recorded(task)} does not exist here; pass --task")
    return found


class Observer:
    """The actor observation of ``TrackingEnv`` without noise, from ``mujoco.MjData``: the same term
    functions (``egohtr_rl/envs/terms.py``), named by the file's ``observation_names``, on inputs
    gathered from plain MuJoCo and the reference baked into the policy file."""

    def __init__(
        self, model: mujoco.MjModel, policy: OnnxPolicy, heightmap: Heightmap | None, scan: ScanPattern | None
    ):
        self.model = model
        self.policy = policy
        meta = policy.metadata
        joints = meta.joint_names
        self.qadr = np.array([model.joint(n).qposadr[0] for n in joints])
        self.vadr = np.array([model.joint(n).dofadr[0] for n in joints])
        self.body_ids = np.array([model.body(b).id for b in meta.body_names])
        self.anchor_ref = meta.anchor_index
        self.anchor_id = model.body(meta.anchor_body_name).id
        self.root_id = int(
            model.body_rootid[self.anchor_id]
        )  # the free-floating base, whose subtree COM cvel refers to
        self.default = meta.default_joint_pos
        by_joint = {model.joint(model.actuator_trnid[i, 0]).name: i for i in range(model.nu)}
        self.act_ids = np.array([by_joint[n] for n in joints])
        self.command_frames = meta.command_frames
        if heightmap is None:
            heightmap = Heightmap(np.zeros((2, 2)), np.zeros(2), 1.0)
        self.heightmap = heightmap
        self.scan_offsets = np.zeros((1, 2)) if scan is None else scan.offsets_b()
        fns = [T.OBSERVATIONS[name].fn for name, _ in meta.observations]
        self._observe = jax.jit(lambda inputs: [fn(inputs) for fn in fns])

    def inputs(self, data: mujoco.MjData, t: int, last_action: np.ndarray):
        """The terms' inputs at control step ``t`` (the reference of frame t + 1, as the env)."""
        ref = self.policy.reference
        last = self.policy.num_frames - 1
        target = min(t + 1, last)  # the frame the next step is tracked against, for every reference term
        frames = np.minimum(target + np.arange(self.command_frames), last)
        pos, quat, lin, ang = T.tracked_body_states(
            data.xpos, data.xquat, data.cvel, data.subtree_com[self.root_id], self.body_ids
        )
        f32 = lambda a: np.asarray(a, np.float32)  # noqa: E731
        return T.ObsInputs(
            qpos=f32(data.qpos),
            qvel=f32(data.qvel),
            joint_pos=f32(data.qpos[self.qadr]),
            joint_vel=f32(data.qvel[self.vadr]),
            default_joint_pos=f32(self.default),
            last_action=f32(last_action),
            body_pos_w=f32(pos),
            body_quat_w=f32(quat),
            body_lin_vel_w=f32(lin),
            body_ang_vel_w=f32(ang),
            command_joint_pos=f32(ref["joint_pos"][frames]),
            command_joint_vel=f32(ref["joint_vel"][frames]),
            ref_anchor_pos_w=f32(ref["body_pos_w"][target, self.anchor_ref]),
            ref_anchor_quat_w=f32(ref["body_quat_w"][target, self.anchor_ref]),
            heights_m=f32(self.heightmap.heights_m),
            heightmap_origin_w=f32(self.heightmap.origin_w),
            scan_offsets_b=f32(self.scan_offsets),
            foot_load_fraction=np.zeros(2, np.float32),  # a critic input; no actor term reads it
            anchor=self.anchor_ref,
            heightmap_resolution_m=float(self.heightmap.resolution_m),
        )

    def __call__(self, data: mujoco.MjData, t: int, last_action: np.ndarray) -> np.ndarray:
        parts = [np.asarray(p, np.float64).ravel() for p in self._observe(self.inputs(data, t, last_action))]
        for (name, size), part in zip(self.policy.metadata.observations, parts):
            if part.size != size:
                raise InputError(
                    self.policy.path,
                    "metadata.observation_names",
                    f"term {name!r} is {part.size} values here, the file says {size}",
                )
        return np.concatenate(parts)


@dataclass(frozen=True)
class Rollout:
    """A closed-loop episode in plain MuJoCo, frame by frame (frame t is the reference's frame t)."""

    success: bool
    qpos: np.ndarray  # (T, nq), T = frames reached, the first frame included
    body_error_m: np.ndarray  # (T,) mean tracked-body position error (0 at the first frame)
    foot_force_n: np.ndarray  # (T, 2) normal contact force on the left and right foot geoms
    end_reason: str  # "clip end", or why the episode terminated
    reward_terms: dict[str, np.ndarray] = field(default_factory=dict)  # (T,) weight x term (0 at the first frame)

    @property
    def body_error_mm(self) -> float:
        return float(np.mean(self.body_error_m[1:]) * 1e3) if len(self.body_error_m) > 1 else 0.0


def foot_forces_n(
    model: mujoco.MjModel, data: mujoco.MjData, feet: tuple[frozenset[int], frozenset[int]]
) -> np.ndarray:
    """(2,) total normal contact force on each foot's geoms."""
    out = np.zeros(2)
    wrench = np.zeros(6)
    for i in range(data.ncon):
        c = data.contact[i]
        for side, geoms in enumerate(feet):
            if c.geom1 in geoms or c.geom2 in geoms:
                mujoco.mj_contactForce(model, data, i, wrench)
                out[side] += abs(wrench[0])
    return out


def rollout(
    model: mujoco.MjModel,
    policy: OnnxPolicy,
    heightmap: Heightmap | None,
    scan: ScanPattern | None,
    substeps: int = 4,
    max_anchor_err_m: float = 0.25,
    scorer: StepScorer | None = None,
) -> Rollout:
    """From the clip's first frame to its end, or to the first frame whose anchor height is off the
    reference by more than ``max_anchor_err_m`` (the env's termination). With ``scorer``, every step's
    reward terms as the env computes them."""
    data = mujoco.MjData(model)
    ref = policy.reference
    mujoco.mj_resetData(model, data)
    observer = Observer(model, policy, heightmap, scan)
    data.qpos[0:3] = ref["body_pos_w"][0, 0]
    data.qpos[3:7] = ref["body_quat_w"][0, 0]
    data.qpos[observer.qadr] = ref["joint_pos"][0]
    data.qvel[0:3] = ref["body_lin_vel_w"][0, 0]
    data.qvel[3:6] = _rotate_inv(ref["body_quat_w"][0, 0], ref["body_ang_vel_w"][0, 0])
    data.qvel[observer.vadr] = ref["joint_vel"][0]
    mujoco.mj_forward(model, data)
    body_ids = np.array([model.body(b).id for b in policy.metadata.body_names])
    feet = tuple(frozenset(model.geom(name).id for name in side) for side in g1.FOOT_GEOMS)
    scale, default = policy.metadata.action_scale, policy.metadata.default_joint_pos
    action = np.zeros(len(default))
    errors, forces, traj = [0.0], [foot_forces_n(model, data, feet)], [data.qpos.copy()]
    rewards = None if scorer is None else StepRewards(scorer)
    scored = {name: [0.0] for name in (() if scorer is None else scorer.term_names)}
    reason = "clip end"
    for t in range(policy.num_frames - 1):
        obs = observer(data, t, action)
        last_action, action = action, policy.act(obs, t)
        data.ctrl[observer.act_ids] = default + scale * action
        for _ in range(substeps):
            mujoco.mj_step(model, data)
        traj.append(data.qpos.copy())
        errors.append(float(np.linalg.norm(data.xpos[body_ids] - ref["body_pos_w"][t + 1], axis=-1).mean()))
        forces.append(foot_forces_n(model, data, feet))
        if rewards is not None:
            for name, value in rewards(data, t + 1, action, last_action, forces[-1]).items():
                scored[name].append(value)
        anchor_err = abs(data.xpos[observer.anchor_id][2] - ref["body_pos_w"][t + 1, observer.anchor_ref][2])
        if not np.all(np.isfinite(data.qpos)):
            reason = "the simulation diverged (non-finite state)"
            break
        if anchor_err > max_anchor_err_m:
            reason = f"anchor height off the reference by {anchor_err * 100:.0f} cm (> {max_anchor_err_m * 100:.0f} cm)"
            break
    terms = {name: np.array(values) for name, values in scored.items()}
    return Rollout(reason == "clip end", np.array(traj), np.array(errors), np.array(forces), reason, terms)


@dataclass(frozen=True)
class PolicyRollout:
    """``rollout`` of a policy file on a task, with what it ran on."""

    run: Rollout
    policy: OnnxPolicy
    model: mujoco.MjModel  # the task's scene with every robot-terrain pair
    control_dt_s: float


def policy_rollout(
    policy_path: Path, task_path: Path, rewards: RewardConfig | None = None, score: bool = False
) -> PolicyRollout:
    """The sim-to-sim episode of ``policy_path`` on the task's terrain (``play`` and the viewer); with
    ``score``, each step's reward terms under ``rewards`` (default: the task's reward config)."""
    policy = load_onnx_policy(policy_path)
    config = load_run_config(task_path)
    # Plain MuJoCo has a broadphase: keep every robot-terrain pair, as the robot's world would.
    parts = build_parts(replace(config.task, pair_margin_m=0.0))
    meta = policy.metadata
    dt = meta.control_dt_s
    substeps = meta.substeps(parts.model.opt.timestep, policy_path)
    scorer = None
    if score:
        if parts.motion.num_frames != policy.num_frames:
            raise InputError(
                policy_path,
                "metadata.motion_frames",
                f"{policy.num_frames} frames, but the task {task_path} has {parts.motion.num_frames}: another clip",
            )
        scorer = step_scorer(
            parts.model,
            policy.reference,
            list(meta.body_names),
            list(meta.joint_names),
            parts.motion,
            rewards or config.env.rewards,
        )
    run = rollout(parts.model, policy, parts.heightmap, meta.scan, substeps, scorer=scorer)
    return PolicyRollout(run, policy, parts.model, dt)


def play(policy_path: Path, task_path: Path, video: Path | None = None, keep_rollout: bool = False) -> dict:
    """Sim-to-sim rollout of ``policy_path`` on the task's terrain; optional MP4; with
    ``keep_rollout`` the ``PolicyRollout`` itself under ``"rollout"``."""
    done = policy_rollout(policy_path, task_path)
    run = done.run
    out = {
        "success": run.success,
        "body_error_mm": run.body_error_mm,
        "frames": len(run.qpos),
        "of": done.policy.num_frames,
    }
    out["end"] = run.end_reason
    if video is not None:
        render_qpos(done.model, run.qpos, 1.0 / done.control_dt_s, video)
        out["video"] = str(video)
    if keep_rollout:
        out["rollout"] = done
    return out
