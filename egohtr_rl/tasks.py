"""Task files (``tasks/*.toml``): which motion, which terrain. One expert = one task."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from egohtr_rl.errors import InputError
from egohtr_rl.g1motion.reference import load_reference
from egohtr_rl.motion.types import RobotMotion
from egohtr_rl.schema import load_toml

# MJX training drops robot-terrain pairs whose geoms stay this far apart along the whole clip (m).
DEFAULT_PAIR_MARGIN_M = 0.5


@dataclass(frozen=True)
class TaskSpec:
    name: str
    path: str
    motion_source: Path | None
    skeleton: str
    reference: Path
    terrain_mesh: Path | None
    terrain_scale: str
    pair_margin_m: float = DEFAULT_PAIR_MARGIN_M
    # the clip whose footprint crops the terrain and whose poses choose the contact pairs, when it is
    # not the reference itself (a noisy copy of a clip trains in the clean clip's world)
    world_reference: Path | None = None
    # seconds [start, end] of the reference the expert tracks (None: the whole clip)
    window_s: tuple[float, float] | None = None


# Top-level keys of a task file; [env] and [ppo] are read by ``egohtr_rl.train.config``.
TASK_KEYS = ("name", "seed", "motion", "terrain", "env", "ppo")
MOTION_KEYS = ("source", "skeleton", "reference", "window_s")
TERRAIN_KEYS = ("mesh", "scale", "pair_margin_m")


def load_task(path: str | Path) -> TaskSpec:
    """Relative paths in the file resolve against the task file's own directory."""
    path = Path(path)
    raw = load_toml(path, "task file")
    if "task" in raw and isinstance(raw.raw["task"], list):
        raise raw.error(
            "task", "this is a suite manifest, not a task file: `egohtr-rl suite build` makes its task files"
        )
    raw = raw.only(TASK_KEYS)
    raw.number("seed", None, minimum=0, integer=True)
    raw.table("env")
    raw.table("ppo")
    base = path.resolve().parent
    rel = lambda p: Path(os.path.normpath(base / p))  # noqa: E731
    motion = raw.table("motion", required=True).only(MOTION_KEYS)
    terrain = raw.table("terrain").only(TERRAIN_KEYS)
    reference = motion.string("reference")
    source = motion.string("source", None)
    mesh = terrain.string("mesh", None)
    window = motion.raw.get("window_s")
    if window is not None and not (
        isinstance(window, list)
        and len(window) == 2
        and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in window)
        and 0 <= window[0] < window[1]
    ):
        raise motion.error("window_s", f"expected [start, end] in seconds with 0 <= start < end, got {window!r}")
    return TaskSpec(
        name=raw.string("name", path.stem),
        path=str(path),
        motion_source=None if source is None else rel(source),
        skeleton=motion.string("skeleton", "auto"),
        reference=rel(reference),
        terrain_mesh=None if mesh is None else rel(mesh),
        terrain_scale=terrain.string("scale", "scaled", choices=("scaled", "real")),
        pair_margin_m=float(
            terrain.number("pair_margin_m", DEFAULT_PAIR_MARGIN_M, minimum=0, unit="metres; 0 keeps every pair")
        ),
        window_s=None if window is None else (float(window[0]), float(window[1])),
    )


def task_motion(task: TaskSpec, path: Path | None = None) -> RobotMotion:
    """The clip ``path`` (default: the task's reference) as the task trains on it: loaded (converted
    and cached if it is a peer format) and cut to the task's ``window_s``."""
    return task_window(task, load_reference(task.reference if path is None else path, task.terrain_mesh))


def task_window(task: TaskSpec, motion: RobotMotion) -> RobotMotion:
    """``motion`` (a whole clip) cut to the task's ``window_s``."""
    if task.window_s is None:
        return motion
    start, end = (int(round(t * motion.fps)) for t in task.window_s)
    if end > motion.num_frames - 1:
        raise InputError(
            task.path,
            "motion.window_s",
            f"ends at {task.window_s[1]:g} s, after the clip's last frame ({(motion.num_frames - 1) / motion.fps:g} s)",
        )
    if end - start < 2:
        raise InputError(
            task.path, "motion.window_s", f"{task.window_s} holds fewer than 3 frames at {motion.fps:g} fps"
        )
    return motion.window(start, end)
