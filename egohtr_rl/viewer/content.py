"""What one view shows, from each kind of input: a G1 motion file, a task, or a policy on its task.

Every input becomes one ``ViewContent``: the G1 trajectory to pose, the terrain meshes, and the
per-frame overlays that input has (contact labels, the crop box, valid start frames and bins, the
height-scan points, a reference ghost, the body error and foot forces of a rollout).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import trimesh

from egohtr_rl.errors import InputError
from egohtr_rl.motion.types import RobotMotion
from egohtr_rl.robot import g1
from egohtr_rl.robot.fk import qpos_from_motion, qpos_from_root_joints
from egohtr_rl.scene.build import CropOptions, footprint_from_motion
from egohtr_rl.scene.heightmap import Heightmap, bilinear
from egohtr_rl.scene.scan import ScanPattern
from egohtr_rl.schema import load_json_object
from egohtr_rl.viewer.geometry import body_positions, retarget_qpos, visual_model, world_geoms


@dataclass(frozen=True, eq=False)
class ViewContent:
    title: str
    fps: float
    model: mujoco.MjModel  # the visual G1 whose qpos layout ``qpos`` uses
    qpos: np.ndarray  # (T, nq) the G1 shown
    terrain: tuple[trimesh.Trimesh, ...] = ()  # world frame
    ghost_qpos: np.ndarray | None = None  # (T', nq) the reference under a rollout
    contact: np.ndarray | None = None  # (T, 2) left/right foot-contact labels
    foot_force_n: np.ndarray | None = None  # (T, 2) normal force on each foot (rollouts)
    valid_start: np.ndarray | None = None  # (T,) frames an episode may start from
    bin_start_frames: tuple[int, ...] = ()  # first frame of each start bin
    scan_points_w: np.ndarray | None = None  # (T, P, 3) the height-scan points on the terrain
    crop_box_w: np.ndarray | None = None  # (2, 3) the footprint and height band the terrain is cropped to
    skeleton_w: np.ndarray | None = None  # (T, J, 3) every joint of the scaled human the G1 was retargeted from
    targets_w: np.ndarray | None = None  # (T, N, 3) the IK's targets (human joints, feet locked)
    target_bodies_w: np.ndarray | None = None  # (T, N, 3) the G1 bodies they drive, as retargeted
    target_bones: tuple[tuple[int, int], ...] = ()  # targets joined along the G1's kinematic tree
    series: dict[str, np.ndarray] = field(default_factory=dict)  # per-frame curves shown under the timeline
    reward_terms: dict[str, np.ndarray] = field(default_factory=dict)  # (T,) weight x term per step, one plot
    end_frame: int | None = None  # where a rollout stopped
    end_reason: str | None = None
    notes: tuple[str, ...] = ()  # lines for the side panel
    first_frame: int = 0  # the clip's frame number of qpos[0] (a window of a longer clip)

    @property
    def num_frames(self) -> int:
        return len(self.qpos)


def frame_window(content: ViewContent, start: int, end: int | None) -> ViewContent:
    """Frames ``start`` to ``end`` (exclusive; None: the last) of every per-frame array; frame numbers
    shown stay those of the whole clip (``first_frame``)."""
    n = content.num_frames
    stop = n if end is None else min(end, n)
    if not 0 <= start < stop:
        raise InputError(None, "--frames", f"expected START:END within the clip's {n} frames, got {start}:{end}")
    cut = lambda a: None if a is None else a[start:stop]  # noqa: E731
    return dataclasses.replace(
        content,
        qpos=content.qpos[start:stop],
        ghost_qpos=cut(content.ghost_qpos),
        contact=cut(content.contact),
        foot_force_n=cut(content.foot_force_n),
        valid_start=cut(content.valid_start),
        scan_points_w=cut(content.scan_points_w),
        skeleton_w=cut(content.skeleton_w),
        targets_w=cut(content.targets_w),
        target_bodies_w=cut(content.target_bodies_w),
        series={k: v[start:stop] for k, v in content.series.items()},
        reward_terms={k: v[start:stop] for k, v in content.reward_terms.items()},
        bin_start_frames=tuple(b - start for b in content.bin_start_frames),
        end_frame=None if content.end_frame is None else content.end_frame - start,
        first_frame=content.first_frame + start,
    )


def crop_box(motion: RobotMotion, options: CropOptions = CropOptions()) -> np.ndarray:
    """(2, 3) the box the scene stage crops a terrain to for this clip (footprint + margin, height band)."""
    fp = footprint_from_motion(motion)
    lo = [fp.xy_min[0] - options.margin_m, fp.xy_min[1] - options.margin_m, fp.z_min - options.below_m]
    hi = [fp.xy_max[0] + options.margin_m, fp.xy_max[1] + options.margin_m, fp.z_max + options.above_m]
    return np.array([lo, hi])


def scan_points(model: mujoco.MjModel, qpos: np.ndarray, heightmap: Heightmap, pattern: ScanPattern) -> np.ndarray:
    """(T, P, 3) the yaw-aligned scan grid around the pelvis at each frame, on the terrain surface:
    the points whose heights the policy observes (``egohtr_rl.scene.scan``)."""
    pelvis = body_positions(model, qpos, g1.ROOT_BODY)
    adr = model.joint(g1.ROOT_JOINT).qposadr[0]
    w, x, y, z = qpos[:, adr + 3 : adr + 7].T
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    off = pattern.offsets_b()
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    px = pelvis[:, None, 0] + c * off[:, 0] - s * off[:, 1]
    py = pelvis[:, None, 1] + s * off[:, 0] + c * off[:, 1]
    xy = np.stack([px, py], axis=-1)
    h = bilinear(heightmap.heights_m, heightmap.origin_w, heightmap.resolution_m, xy, xp=np)
    return np.concatenate([xy, h[..., None]], axis=-1)


def from_motion_file(path: Path, terrain_path: Path | None = None) -> ViewContent:
    """A G1 motion in any accepted format on the mesh it was retargeted onto (if given)."""
    # lazy: the scene and motion stacks only for this input kind
    from egohtr_rl.g1motion.reference import load_reference
    from egohtr_rl.scene.mesh import load_mesh

    motion = load_reference(path, terrain_path)
    model = visual_model()
    terrain = () if terrain_path is None else (load_mesh(terrain_path, transform=motion.terrain_transform_w),)
    notes = [f"{motion.num_frames} frames at {motion.fps:g} fps ({(motion.num_frames - 1) / motion.fps:.1f} s)"]
    series, report_notes = report_series(path.with_suffix(".report.json"), motion.num_frames)
    return ViewContent(
        title=path.name,
        fps=motion.fps,
        model=model,
        qpos=qpos_from_motion(motion, model),
        terrain=terrain,
        contact=np.asarray(motion.contact, bool),
        crop_box_w=crop_box(motion) if terrain else None,
        series=series,
        notes=(*notes, *report_notes),
    )


def tree_bones(model: mujoco.MjModel, bodies: tuple[str, ...]) -> tuple[tuple[int, int], ...]:
    """Each of ``bodies`` joined to its nearest ancestor among them in ``model``'s kinematic tree:
    a stick figure of the retarget's targets that follows the G1's limbs."""
    index = {model.body(b).id: i for i, b in enumerate(bodies)}
    bones = []
    for i, name in enumerate(bodies):
        parent = model.body_parentid[model.body(name).id]
        while parent > 0 and parent not in index:
            parent = model.body_parentid[parent]
        if parent in index:
            bones.append((index[parent], i))
    return tuple(bones)


def from_human(path: Path, skeleton: str, load_options, retarget_options, terrain_path: Path | None) -> ViewContent:
    """A human motion retargeted onto the G1 (as ``retarget`` does, nothing written), shown with the
    scaled human: every joint, the IK's targets joined along the G1's limbs, and per target a line
    to the robot body it drives, so that the retarget can be judged joint by joint."""
    # lazy: the retarget stack (mink, coacd) only for this input kind
    from egohtr_rl.motion.load import load_human, pick_skeleton_map
    from egohtr_rl.retarget.pipeline import retarget
    from egohtr_rl.scene.mesh import load_mesh

    smap = pick_skeleton_map(skeleton, path)
    human = load_human(path, smap, load_options)
    mesh = None if terrain_path is None else load_mesh(terrain_path)
    result = retarget(human, smap, mesh, retarget_options, progress=True)
    motion, scaled, report = result.motion, result.human, result.report
    model = visual_model()
    robot_w = motion.body_pos_w[:, [motion.body_index(b) for b in scaled.target_bodies]]
    error_mm = 1e3 * np.linalg.norm(robot_w - scaled.target_pos_w, axis=-1)
    terrain = () if mesh is None else (mesh.copy().apply_transform(motion.terrain_transform_w),)
    return ViewContent(
        title=f"{path.name} retargeted ({smap.name})",
        fps=motion.fps,
        model=model,
        qpos=qpos_from_motion(motion, model),
        terrain=terrain,
        contact=np.asarray(motion.contact, bool),
        skeleton_w=scaled.pos_w,
        targets_w=scaled.target_pos_w,
        target_bodies_w=robot_w,
        target_bones=tree_bones(model, scaled.target_bodies),
        series={
            "target error, mean (mm)": error_mm.mean(axis=1),
            "penetration (mm)": np.asarray(report["penetration_mm_per_frame"], float),
        },
        notes=(
            f"{motion.num_frames} frames at {motion.fps:g} fps; human {report['human_height_m']} m, scale "
            f"{report['scale']}",
            f"body error mean {report['body_error_mm']['mean']} mm; max penetration {report['max_penetration_mm']} "
            f"mm at frame {report['max_penetration_frame']}",
            "grey dots: the scaled human's joints; yellow: the IK targets; red lines: target to G1 body",
        ),
    )


def report_series(report_path: Path, num_frames: int) -> tuple[dict[str, np.ndarray], list[str]]:
    """The per-frame penetration of a motion's retarget report (``OUT.report.json`` beside it), as a
    plot under the timeline, and the report's headline figures for the side panel."""
    if not report_path.is_file():
        return {}, []
    report = load_json_object(report_path, "retarget report").raw
    notes = [
        f"retarget report ({report_path.name}): body error mean {report.get('body_error_mm', {}).get('mean')} mm, "
        f"max penetration {report.get('max_penetration_mm')} mm at frame {report.get('max_penetration_frame')}"
    ]
    per_frame = report.get("penetration_mm_per_frame")
    if per_frame is None:
        notes.append("the report has no per-frame penetration (written before it was recorded): retarget again")
        return {}, notes
    try:
        values = np.asarray(per_frame, float)
    except (TypeError, ValueError):
        values = np.zeros(0)
    if values.shape != (num_frames,) or not np.all(np.isfinite(values)):
        raise InputError(
            report_path,
            "penetration_mm_per_frame",
            f"expected {num_frames} finite numbers (one per frame of the motion), got {_what(per_frame)}",
        )
    return {"penetration (mm)": values}, notes


def _what(value) -> str:
    return f"{len(value)} values" if isinstance(value, list) else f"a {type(value).__name__}"


def from_task(task_path: Path) -> ViewContent:
    """A task: its reference on the terrain pieces the robot trains on, with the valid start frames,
    the start bins and the height-scan points the policy sees."""
    # lazy: the env stack (JAX) only for this input kind
    from egohtr_rl.envs.sampling import bin_bounds, bin_of_frames
    from egohtr_rl.envs.setup import build_parts
    from egohtr_rl.train.config import load_run_config

    cfg = load_run_config(task_path)
    parts = build_parts(cfg.task)
    motion = parts.motion
    model = visual_model()
    qpos = qpos_from_motion(motion, model)
    starts, _ = bin_bounds(bin_of_frames(motion.num_frames, motion.fps, cfg.env.sampling.bin_s))
    pattern = ScanPattern(cfg.env.scan_size_m, cfg.env.scan_spacing_m)
    valid = np.asarray(parts.valid_start, bool)
    return ViewContent(
        title=f"task {cfg.task.name}",
        fps=motion.fps,
        model=model,
        qpos=qpos,
        terrain=tuple(world_geoms(parts.model)),
        contact=np.asarray(motion.contact, bool),
        valid_start=valid,
        bin_start_frames=tuple(int(s) for s in starts),
        scan_points_w=scan_points(model, qpos, parts.heightmap, pattern),
        crop_box_w=crop_box(motion) if cfg.task.terrain_mesh is not None else None,
        notes=(
            f"{motion.num_frames} frames at {motion.fps:g} fps; {int(valid.sum())} valid start frames",
            f"{len(starts)} start bins of {cfg.env.sampling.bin_s:g} s; scan {pattern.num_points} points",
        ),
    )


def from_policy(policy_path: Path, task_path: Path, rewards=None) -> ViewContent:
    """A closed-loop rollout of an exported policy in plain MuJoCo (the loop of ``play``), beside a
    ghost of the reference it tracks, with each step's reward terms under ``rewards`` (a
    ``RewardConfig``; default: the task's)."""
    # lazy: the export stack only for this input kind
    from egohtr_rl.export.sim2sim import policy_rollout

    done = policy_rollout(policy_path, task_path, rewards, score=True)
    run = done.run
    model = visual_model()
    qpos = retarget_qpos(run.qpos, done.model, model)
    ref = done.policy.reference
    joints = list(done.policy.metadata.joint_names)
    ghost = qpos_from_root_joints(ref["body_pos_w"][:, 0], ref["body_quat_w"][:, 0], ref["joint_pos"], joints, model)
    end = len(qpos) - 1
    status = "reached the clip's end" if run.success else f"terminated at frame {end}: {run.end_reason}"
    return ViewContent(
        title=f"{policy_path.name} on {task_path.name}",
        fps=1.0 / done.control_dt_s,
        model=model,
        qpos=qpos,
        terrain=tuple(world_geoms(done.model)),
        ghost_qpos=ghost,
        foot_force_n=run.foot_force_n,
        series={"body error (mm)": 1e3 * run.body_error_m},
        reward_terms=run.reward_terms,
        end_frame=end,
        end_reason=None if run.success else run.end_reason,
        notes=(f"rollout: {status}; body error {run.body_error_mm:.0f} mm",),
    )


def policy_of_run(run_dir: Path):
    """The exported policy of a run directory, the task file it trained on and the reward config it
    trained with (an ablation's may differ from the task's)."""
    policy = run_dir / "policy.onnx"
    if not policy.is_file():
        raise InputError(
            run_dir, None, f"no exported policy ({policy.name}); export it first: egohtr-rl export {run_dir}"
        )
    # lazy: the run record reader only for this input kind
    from egohtr_rl.train.config import read_run_config

    config = read_run_config(run_dir)
    task = Path(config.task.path)
    if not task.is_file():
        raise InputError(task, None, f"the task file {run_dir} trained on is gone; pass --task")
    return policy, task, config.env.rewards
