"""Task files (``tasks/*.toml``): which motion, which terrain. One expert = one task."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

from egohtr_rl.errors import InputError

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


def load_task(path: str | Path) -> TaskSpec:
    """Paths in the file are relative to the repository root (the task directory's parent)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, None, "task file not found")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise InputError(path, None, f"not valid TOML: {err}") from None
    root = path.resolve().parent.parent
    motion = raw.get("motion", {})
    terrain = raw.get("terrain", {})
    if "reference" not in motion:
        raise InputError(path, "motion.reference", "required: the G1 reference motion npz")
    scale = terrain.get("scale", "scaled")
    if scale not in ("scaled", "real"):
        raise InputError(path, "terrain.scale", f"expected 'scaled' or 'real', got '{scale}'")
    margin = terrain.get("pair_margin_m", DEFAULT_PAIR_MARGIN_M)
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) or margin < 0:
        raise InputError(path, "terrain.pair_margin_m", f"expected a distance >= 0 in metres (0 keeps every pair), got {margin!r}")
    return TaskSpec(
        name=str(raw.get("name", path.stem)),
        path=str(path),
        motion_source=root / motion["source"] if "source" in motion else None,
        skeleton=str(motion.get("skeleton", "auto")),
        reference=root / motion["reference"],
        terrain_mesh=root / terrain["mesh"] if "mesh" in terrain else None,
        terrain_scale=scale,
        pair_margin_m=float(margin),
    )
