"""``egohtr-rl task new``: one command from a motion file to a trainable task.

Human input (BVH, joint positions, SMPL-X) is retargeted, G1 input (any layout ``convert`` reads) is
converted; the scene is built (cached) and the start frames checked; then the reference npz, its
report and the task file are written together beside each other (or nothing is written).
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from pathlib import Path

from egohtr_rl.atomic import atomic_paths
from egohtr_rl.envs.setup import build_parts
from egohtr_rl.errors import InputError
from egohtr_rl.g1motion.convert import convert_g1_motion
from egohtr_rl.g1motion.detect import FORMATS
from egohtr_rl.g1motion.robot_io import write_npz
from egohtr_rl.motion.kinds import HUMAN_KINDS, file_kind
from egohtr_rl.motion.load import LoadOptions, load_human, pick_skeleton_map
from egohtr_rl.retarget.pipeline import RetargetOptions, retarget
from egohtr_rl.scene.mesh import load_mesh
from egohtr_rl.tasks import TaskSpec

NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]*$")


@dataclass(frozen=True)
class NewTask:
    task_path: Path
    reference_path: Path
    report: dict  # retarget report or conversion summary, plus the scene and start-frame checks


def _rel(path: Path, start: Path) -> str:
    return Path(os.path.relpath(Path(path).resolve(), Path(start).resolve())).as_posix()


def task_toml(
    name: str,
    task_dir: Path,
    reference: Path,
    source: Path | None,
    skeleton: str | None,
    mesh: Path | None,
    scale: str,
    window_s: tuple[float, float] | None = None,
) -> str:
    """The task file's text; paths relative to the task file's directory; ``window_s``: the seconds of
    the reference the expert tracks (None: all of it)."""
    q = json.dumps  # a TOML basic string is a JSON string
    lines = [
        "# Made by `egohtr-rl task new`.",
        f"name = {q(name)}",
        "",
        "[motion]",
        f"reference = {q(_rel(reference, task_dir))}",
    ]
    if source is not None:
        lines += [f"source = {q(_rel(source, task_dir))}", f"skeleton = {q(skeleton)}"]
    if window_s is not None:
        lines += [f"window_s = [{float(window_s[0])!r}, {float(window_s[1])!r}]"]
    if mesh is not None:
        lines += ["", "[terrain]", f"mesh = {q(_rel(mesh, task_dir))}", f"scale = {q(scale)}"]
    return "\n".join(lines) + "\n"


def _motion(motion_path: Path, skeleton: str, mesh_path: Path | None, terrain_scale: str, progress: bool):
    """(G1 motion, report, skeleton map name or None) from a human or G1 input file."""

    mesh = None if mesh_path is None else load_mesh(mesh_path)
    if file_kind(motion_path) in HUMAN_KINDS:
        smap = pick_skeleton_map(skeleton, motion_path)
        result = retarget(
            load_human(motion_path, smap, LoadOptions()),
            smap,
            mesh,
            RetargetOptions(terrain_scale=terrain_scale),
            progress=progress,
        )
        return result.motion, dict(result.report), smap.name

    converted = convert_g1_motion(motion_path, terrain_mesh=mesh)
    report = {
        "source": str(motion_path),
        "format": FORMATS[converted.format],
        "contacts_derived": converted.contacts_derived,
        "terrain_transform_in_file": converted.has_terrain_transform,
    }
    return converted.motion, report, None


def new_task(
    name: str,
    motion_path: Path,
    out_path: Path | None = None,
    skeleton: str = "auto",
    terrain_mesh: Path | None = None,
    terrain_scale: str = "scaled",
    progress: bool = True,
    window_s: tuple[float, float] | None = None,
) -> NewTask:
    """Make ``out_path`` (default ``tasks/NAME.toml``) and ``NAME_g1.npz`` (+ ``.report.json``) beside it;
    ``window_s``: the task tracks only those seconds of the clip (its start frames are checked there)."""

    if not NAME_RE.match(name):
        raise InputError(None, "NAME", f"expected letters, digits, '_' or '-' (a file name), got {name!r}")
    if not Path(motion_path).is_file():
        raise InputError(motion_path, "--motion", "file not found")
    task_path = Path(out_path) if out_path is not None else Path("tasks") / f"{name}.toml"
    if task_path.suffix != ".toml":
        raise InputError(task_path, "--out", "expected a .toml path")
    reference = task_path.with_name(f"{name}_g1.npz")
    report_path = reference.with_suffix(".report.json")
    for path in (task_path, reference, report_path):
        if path.exists():
            raise InputError(path, None, "already exists; choose another NAME or --out, or remove it")
    motion, report, smap_name = _motion(Path(motion_path), skeleton, terrain_mesh, terrain_scale, progress)
    with atomic_paths(task_path, reference, report_path) as (task_tmp, ref_tmp, report_tmp):
        write_npz(ref_tmp, motion)
        spec = TaskSpec(
            name, str(task_path), None, smap_name or "auto", ref_tmp, terrain_mesh, terrain_scale, window_s=window_s
        )
        parts = build_parts(spec)  # the scene (cached) and the start frames the env would use
        valid = int(parts.valid_start.sum())
        if valid == 0:
            raise InputError(
                motion_path, None, "no frame of the reference is a valid start (every pose interpenetrates the terrain)"
            )
        report["valid_start_frames"] = f"{valid}/{len(parts.valid_start)}"
        if parts.terrain is not None:
            report["scene"] = {
                k: parts.terrain.report[k] for k in ("pieces", "volume_iou") if k in parts.terrain.report
            }
        source = Path(motion_path) if smap_name is not None else None
        task_tmp.write_text(
            task_toml(name, task_path.parent, reference, source, smap_name, terrain_mesh, terrain_scale, window_s)
        )
        report_tmp.write_text(json.dumps(report, indent=2, default=str) + "\n")
    return NewTask(task_path, reference, report)
