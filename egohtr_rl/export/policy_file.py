"""A policy .onnx file written by ``export``: its model read, and every metadata field parsed, in one place.

``play``, ``view`` and export's sim-to-sim replay read a policy file only through here, so a field
that is missing or does not parse is an ``InputError`` naming ``metadata.<key>`` and what was expected
(exit 2, one line), never an ``IndexError`` later. ``check_graph`` then checks the graph against the
metadata (observation size, joints, bodies, frames), before anything runs.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import onnx

from egohtr_rl.envs import terms as T
from egohtr_rl.errors import InputError
from egohtr_rl.export.onnx_policy import REFERENCE_OUTPUTS
from egohtr_rl.readers import head
from egohtr_rl.robot import g1
from egohtr_rl.scene.scan import ScanPattern

REQUIRED = (
    "joint_names",
    "observation_names",
    "default_joint_pos",
    "action_scale",
    "body_names",
    "anchor_body_name",
    "motion_frames",
    "control_dt",
)
OPTIONAL = (
    "joint_names_sdk_order",
    "joint_stiffness",
    "joint_damping",
    "command_frames",
    "height_scan_size_m",
    "height_scan_spacing_m",
    "task_file",
    "task_file_sha256",
    "motion_sha256",
)
# Written for people and deployment code; any text is accepted.
TEXT = ("task", "motion", "package", "height_scan")
GRAPH_OUTPUTS = ("actions", *REFERENCE_OUTPUTS)


@dataclass(frozen=True)
class PolicyMetadata:
    """Every metadata field of a policy file, parsed (``raw``: the fields as written)."""

    joint_names: tuple[str, ...]  # the action's and the reference's joint order
    default_joint_pos: np.ndarray  # (J,) rad
    action_scale: np.ndarray  # (J,) rad per unit action
    body_names: tuple[str, ...]  # the reference's tracked bodies
    anchor_body_name: str  # one of body_names
    observations: tuple[tuple[str, int], ...]  # the actor observation's terms and their sizes, in order
    command_frames: int  # reference frames in the command term
    control_dt_s: float
    motion_frames: int
    scan: ScanPattern | None  # the height-scan grid, when the file describes one
    task_file: Path | None  # the task it was exported from, relative to the project root (older files: none)
    joint_names_sdk_order: tuple[str, ...] | None  # for deployment; not read by play
    joint_stiffness: np.ndarray | None  # (J,) N m / rad, for deployment
    joint_damping: np.ndarray | None  # (J,) N m s / rad, for deployment
    raw: dict[str, str]

    @property
    def anchor_index(self) -> int:
        return self.body_names.index(self.anchor_body_name)

    def substeps(self, timestep_s: float, path: str | Path | None) -> int:
        """Physics steps per control step on a model of ``timestep_s``."""
        n = int(round(self.control_dt_s / timestep_s))
        if n < 1:
            raise InputError(
                path,
                "metadata.control_dt",
                f"{self.control_dt_s:g} s is shorter than the physics step ({timestep_s:g} s)",
            )
        return n


def _shown(value: str) -> str:
    return repr(value) if len(value) <= 60 else repr(value[:57]) + "..."


class _Fields:
    """The raw fields of one file; each method parses one kind of value or raises naming the field."""

    def __init__(self, raw: dict[str, str], path: str | Path | None):
        self.raw, self.path = raw, path

    def error(self, key: str, problem: str) -> InputError:
        return InputError(self.path, f"metadata.{key}", problem)

    def bad(self, key: str, expected: str) -> InputError:
        return self.error(key, f"expected {expected}, got {_shown(self.raw[key])}")

    def names(self, key: str, known: tuple[str, ...], what: str, exactly: bool) -> tuple[str, ...]:
        """Comma-separated names, each of ``known`` and once (with ``exactly``: all of them)."""
        names = tuple(n.strip() for n in self.raw[key].split(","))
        unknown = [n for n in names if n not in known]
        count = f"the {len(known)} {what} once each" if exactly else f"{what} once each"
        if unknown or len(set(names)) != len(names) or (exactly and len(names) != len(known)):
            detail = f" (not G1 names: {', '.join(unknown[:3])})" if unknown else ""
            raise self.error(key, f"expected {count}, comma-separated; got {_shown(self.raw[key])}{detail}")
        return names

    def numbers(self, key: str, count: int, what: str, minimum: float | None = None, strict: bool = False):
        """``count`` comma-separated finite numbers (``>= minimum``, or ``>`` with ``strict``)."""
        bound = "" if minimum is None else f" {'>' if strict else '>='} {minimum:g}"
        expected = (f"{count} comma-separated finite {what}" if count > 1 else f"a finite {what}") + bound
        try:
            values = np.array([float(v) for v in self.raw[key].split(",")])
        except ValueError:
            raise self.bad(key, expected) from None
        if len(values) != count or not np.all(np.isfinite(values)):
            raise self.bad(key, expected)
        if minimum is not None and not np.all(values > minimum if strict else values >= minimum):
            raise self.bad(key, expected)
        return values

    def integer(self, key: str, minimum: int) -> int:
        text = self.raw[key].strip()
        if not text.isdigit() or int(text) < minimum:
            raise self.bad(key, f"a whole number >= {minimum}")
        return int(text)

    def seconds(self, key: str) -> float:
        try:
            value = float(self.raw[key])
        except ValueError:
            value = math.nan
        if not math.isfinite(value) or value <= 0:
            raise self.bad(key, "a positive number of seconds")
        return value

    def layout(self, key: str) -> tuple[tuple[str, int], ...]:
        """``term:size`` entries: registered observation terms, each once, with positive sizes."""
        expected = "comma-separated term:size entries (e.g. 'base_lin_vel:3,joint_pos:29')"
        entries = []
        for entry in self.raw[key].split(","):
            name, sep, size = entry.strip().partition(":")
            if not sep or not name or not size.strip().isdigit() or int(size) < 1:
                raise self.error(key, f"{expected}; entry {_shown(entry)} has no positive size")
            entries.append((name, int(size)))
        names = [n for n, _ in entries]
        unknown = [n for n in names if n not in T.OBSERVATIONS]
        if unknown:
            raise self.error(
                key, f"unknown observation term(s) {', '.join(unknown)} (registered: {', '.join(T.OBSERVATIONS)})"
            )
        if len(set(names)) != len(names):
            raise self.error(key, f"expected each term once, got {', '.join(names)}")
        return tuple(entries)


def parse_metadata(raw: dict[str, str], path: str | Path | None = None) -> PolicyMetadata:
    """Every field of a policy file's metadata (``raw``: its ``metadata_props``), checked together;
    ``path`` names the file in errors."""
    f = _Fields(raw, path)
    for key in REQUIRED:
        if key not in raw:
            raise f.error(key, "missing: not an egohtr-rl policy file")
    joints = f.names("joint_names", tuple(g1.SDK_JOINT_ORDER), "G1 joint names", exactly=True)
    n = len(joints)
    bodies = f.names("body_names", g1.body_names(), "G1 body names", exactly=False)
    anchor = raw["anchor_body_name"].strip()
    if anchor not in bodies:
        raise f.bad("anchor_body_name", f"one of body_names ({', '.join(bodies[:3])}, ...)")
    layout = f.layout("observation_names")
    sizes = dict(layout)
    if "command_frames" in raw:
        command_frames = f.integer("command_frames", 1)
        if "command" in sizes and sizes["command"] != 2 * n * command_frames:
            raise f.error(
                "command_frames",
                f"{command_frames} frames of {n} joint positions and velocities are {2 * n * command_frames} "
                f"values, but observation_names gives the command term {sizes['command']}",
            )
    else:  # files exported before the metadata carried it: positions and velocities of every joint per frame
        if sizes.get("command", 2 * n) % (2 * n):
            raise f.error(
                "observation_names", f"the command term's {sizes['command']} values are not frames of 2 x {n} joints"
            )
        command_frames = sizes.get("command", 2 * n) // (2 * n)
    scan = None
    if "height_scan_size_m" in raw or "height_scan_spacing_m" in raw:
        for key, other in (
            ("height_scan_size_m", "height_scan_spacing_m"),
            ("height_scan_spacing_m", "height_scan_size_m"),
        ):
            if key not in raw:
                raise f.error(key, f"missing: {other} is given, and a height scan needs both")
        sx, sy = f.numbers("height_scan_size_m", 2, "lengths in metres", 0.0, strict=True)
        (spacing,) = f.numbers("height_scan_spacing_m", 1, "spacing in metres", 0.0, strict=True)
        scan = ScanPattern((float(sx), float(sy)), float(spacing))
        if "height_scan" in sizes and sizes["height_scan"] != scan.num_points:
            raise f.error(
                "height_scan_size_m",
                f"a {sx:g} x {sy:g} m grid at {spacing:g} m has {scan.num_points} points, but observation_names "
                f"gives the height_scan term {sizes['height_scan']}",
            )
    elif "height_scan" in sizes:
        raise f.error(
            "height_scan_size_m", "the policy observes a height scan but the file does not describe it; re-export it"
        )
    task_file = None
    if "task_file" in raw:  # relative to the project root (files before it: the exporting machine's path)
        if not raw["task_file"].strip():
            raise f.bad("task_file", "the path of a task file")
        task_file = Path(raw["task_file"])
    for key in ("task_file_sha256", "motion_sha256"):
        if key in raw and not re.fullmatch(r"[0-9a-f]{64}", raw[key]):
            raise f.bad(key, "a SHA-256 of 64 hexadecimal digits")
    optional_numbers = {
        key: f.numbers(key, n, "values", 0.0) if key in raw else None for key in ("joint_stiffness", "joint_damping")
    }
    sdk_order = None
    if "joint_names_sdk_order" in raw:
        sdk_order = f.names("joint_names_sdk_order", tuple(g1.SDK_JOINT_ORDER), "G1 joint names", exactly=True)
    return PolicyMetadata(
        joint_names=joints,
        default_joint_pos=f.numbers("default_joint_pos", n, "joint angles in radians"),
        action_scale=f.numbers("action_scale", n, "scales", 0.0, strict=True),
        body_names=bodies,
        anchor_body_name=anchor,
        observations=layout,
        command_frames=command_frames,
        control_dt_s=f.seconds("control_dt"),
        motion_frames=f.integer("motion_frames", 1),
        scan=scan,
        task_file=task_file,
        joint_names_sdk_order=sdk_order,
        joint_stiffness=optional_numbers["joint_stiffness"],
        joint_damping=optional_numbers["joint_damping"],
        raw=dict(raw),
    )


def read_model(path: Path, with_weights: bool = True) -> onnx.ModelProto:
    """The ONNX model of a policy file (``with_weights=False``: without external tensor data)."""
    if not head(path):
        raise InputError(path, None, "empty file (expected a policy .onnx)")
    try:
        return onnx.load(str(path), load_external_data=with_weights)
    except Exception as err:  # protobuf raises DecodeError and others for text or truncated files
        raise InputError(
            path, None, f"not a readable ONNX model (text, truncated or corrupt?): {type(err).__name__}"
        ) from None


def metadata_of(model: onnx.ModelProto, path: Path | None) -> PolicyMetadata:
    return parse_metadata({p.key: p.value for p in model.metadata_props}, path)


def read_metadata(path: Path) -> PolicyMetadata:
    """The parsed metadata of the policy file at ``path``, its weights left unread."""
    return metadata_of(read_model(path, with_weights=False), path)


def _dims(value_info) -> list[int | None]:
    return [d.dim_value if d.HasField("dim_value") else None for d in value_info.type.tensor_type.shape.dim]


def check_graph(meta: PolicyMetadata, model: onnx.ModelProto, path: Path) -> None:
    """The graph's inputs and outputs are the ones ``export`` writes, sized as the metadata says."""
    inputs = {i.name: _dims(i) for i in model.graph.input}
    outputs = {o.name: _dims(o) for o in model.graph.output}
    if [o.name for o in model.graph.output] != list(GRAPH_OUTPUTS) or set(inputs) != {"obs", "time_step"}:
        raise InputError(
            path,
            "graph",
            f"expected inputs obs, time_step and outputs {', '.join(GRAPH_OUTPUTS)}; got inputs "
            f"{', '.join(inputs)} and outputs {', '.join(outputs)}",
        )
    n_obs = sum(size for _, size in meta.observations)
    if inputs["obs"][-1] != n_obs:
        raise InputError(
            path,
            "metadata.observation_names",
            f"the terms add up to {n_obs} values, but the graph's obs input has {inputs['obs'][-1]}",
        )
    for name in ("actions", "joint_pos", "joint_vel"):
        if outputs[name][-1] != len(meta.joint_names):
            raise InputError(
                path,
                "metadata.joint_names",
                f"{len(meta.joint_names)} joints, but the graph's {name} output has {outputs[name][-1]}",
            )
    for name in ("body_pos_w", "body_quat_w", "body_lin_vel_w", "body_ang_vel_w"):
        if len(outputs[name]) < 2 or outputs[name][1] != len(meta.body_names):
            raise InputError(
                path,
                "metadata.body_names",
                f"{len(meta.body_names)} bodies, but the graph's {name} output is shaped {outputs[name]}",
            )
    baked = {t.name: list(t.dims) for t in model.graph.initializer}.get("ref_joint_pos")
    if baked and baked[0] != meta.motion_frames:
        raise InputError(
            path, "metadata.motion_frames", f"{meta.motion_frames} frames, but the graph holds a clip of {baked[0]}"
        )
