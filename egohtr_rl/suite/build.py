"""``egohtr-rl suite build``: every task of a suite manifest (``tasks/suite.toml``) from public inputs.

Holosoma entries are read from the ``holosoma-retargeting`` 0.1.0 wheel (PyPI, Apache-2.0), which is
downloaded with pip unless ``wheel`` names a local copy; its clip and boxes are extracted beside the
task (``<out>/data/<name>/``) and retargeted with ``task new``. Reference entries use a G1 clip as it
is, or lifted onto a terrain fitted to its footholds. A task whose files already exist is kept.
"""

from __future__ import annotations

import subprocess
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from egohtr_rl.atomic import atomic_open, atomic_path
from egohtr_rl.cache import cache_base
from egohtr_rl.errors import InputError
from egohtr_rl.g1motion.reference import load_reference
from egohtr_rl.g1motion.robot_io import write_npz
from egohtr_rl.scene import fitted
from egohtr_rl.schema import load_toml
from egohtr_rl.task_new import NAME_RE, new_task, task_toml

HOLOSOMA = "holosoma-retargeting==0.1.0"
HOLOSOMA_CLIMB = "holosoma_retargeting/demo_data/climb/mocap_climb_seq_{}/"
FITS = ("stones", "beam", "stairs")


@dataclass(frozen=True)
class SuiteEntry:
    name: str
    holosoma: int | None = None  # sequence number
    reference: Path | None = None  # G1 clip
    fit: str | None = None  # one of FITS
    height_m: float = 0.3
    rise_m: float = 0.12
    window_s: tuple[float, float] | None = None  # the seconds of the clip the task tracks (an atomic motion)


def load_manifest(path: Path) -> list[SuiteEntry]:
    raw = load_toml(path, "suite manifest").only(("task",))
    entries, names = [], set()
    for t in raw.tables("task"):
        t.only(("name", "holosoma", "reference", "fit", "height_m", "rise_m", "window_s"))
        name = t.string("name")
        if not NAME_RE.match(name) or name in names:
            raise t.error("name", f"expected a new file name (letters, digits, '_' or '-'), got {name!r}")
        names.add(name)
        seq = t.number("holosoma", None, minimum=0, integer=True)
        ref = t.string("reference", None)
        if (seq is None) == (ref is None):
            raise t.error(None, "expected exactly one of `holosoma` (a sequence number) or `reference` (a G1 clip)")
        fit = t.string("fit", None, choices=FITS)
        if fit is not None and ref is None:
            raise t.error("fit", "a fitted terrain needs a `reference` clip")
        entries.append(
            SuiteEntry(
                name,
                None if seq is None else int(seq),
                None if ref is None else (path.resolve().parent / ref),
                fit,
                float(t.number("height_m", 0.3, positive=True, unit="m")),
                float(t.number("rise_m", 0.12, positive=True, unit="m")),
                _window(t),
            )
        )
    if not entries:
        raise raw.error("task", "the manifest lists no [[task]]")
    return entries


def _window(t) -> tuple[float, float] | None:
    """A manifest entry's ``window_s = [start, end]`` (seconds, 0 <= start < end), or None."""
    window = t.raw.get("window_s")
    if window is None:
        return None
    ok = isinstance(window, list) and len(window) == 2 and all(isinstance(v, (int, float)) for v in window)
    if not ok or not 0 <= window[0] < window[1]:
        raise t.error("window_s", f"expected [start, end] in seconds with 0 <= start < end, got {window!r}")
    return float(window[0]), float(window[1])


def holosoma_wheel(cache_dir: Path) -> Path:
    """The wheel in ``cache_dir``, downloaded with pip on first use."""
    found = sorted(cache_dir.glob("holosoma_retargeting-0.1.0-*.whl"))
    if found:
        return found[0]
    cache_dir.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "pip", "download", "--no-deps", "--quiet", HOLOSOMA, "-d", str(cache_dir)]
    done = subprocess.run(cmd, capture_output=True, text=True)
    found = sorted(cache_dir.glob("holosoma_retargeting-0.1.0-*.whl"))
    if done.returncode != 0 or not found:
        raise InputError(
            None,
            "--wheel",
            f"could not download {HOLOSOMA} with pip ({done.stderr.strip()[-300:]}); "
            "download it elsewhere and pass --wheel PATH",
        )
    return found[0]


def extract_holosoma(wheel: Path, seq: int, dest: Path) -> tuple[Path, Path]:
    """(human joint positions .npy, multi_boxes.obj) of climbing sequence ``seq``, copied into ``dest``."""
    prefix = HOLOSOMA_CLIMB.format(seq)
    try:
        with zipfile.ZipFile(wheel) as z:
            names = [n for n in z.namelist() if n.startswith(prefix)]
            clip = [n for n in names if n.endswith(".npy") and "joint_positions" in n]
            mesh = [n for n in names if n == prefix + "multi_boxes.obj"]
            if len(clip) != 1 or not mesh:
                raise InputError(
                    wheel, prefix, "expected one *joint_positions*.npy and multi_boxes.obj in this folder of the wheel"
                )
            dest.mkdir(parents=True, exist_ok=True)
            out = []
            for member, target in ((clip[0], dest / Path(clip[0]).name), (mesh[0], dest / "multi_boxes.obj")):
                with atomic_open(target) as f:
                    f.write(z.read(member))
                out.append(target)
    except zipfile.BadZipFile:
        raise InputError(wheel, None, "not a wheel (zip) file") from None
    return out[0], out[1]


def _fitted(entry: SuiteEntry, dest: Path) -> tuple[Path, Path]:
    """(lifted clip .npz, terrain .obj) of a fitted entry, written into ``dest``."""

    motion = load_reference(entry.reference, None)
    if entry.fit == "stones":
        mesh, clip = fitted.stones_under_footholds(motion, entry.height_m)
    elif entry.fit == "beam":
        mesh, clip = fitted.beam_under_path(motion, entry.height_m)
    else:
        mesh, clip = fitted.stairs_under_hops(motion, entry.rise_m)
    dest.mkdir(parents=True, exist_ok=True)
    clip_path, mesh_path = dest / f"{entry.fit}_g1.npz", dest / f"{entry.fit}.obj"
    write_npz(clip_path, clip)  # the mesh is in the clip's world: identity terrain_transform_w
    with atomic_path(mesh_path) as tmp:
        mesh.export(tmp)
    return clip_path, mesh_path


def _plain_task(entry: SuiteEntry, task_path: Path) -> None:
    with atomic_open(task_path, "w") as f:
        f.write(task_toml(entry.name, task_path.parent, entry.reference, None, None, None, "scaled", entry.window_s))


def build_suite(
    manifest: Path, out_dir: Path, wheel: Path | None = None, only: tuple[str, ...] = (), cache_dir: Path | None = None
) -> list[Path]:
    """Task files of the manifest's entries (``only`` these names, if given) in ``out_dir``."""

    entries = load_manifest(manifest)
    unknown = sorted(set(only) - {e.name for e in entries})
    if unknown:
        raise InputError(
            manifest, "--only", f"no task named {', '.join(unknown)} (known: {', '.join(e.name for e in entries)})"
        )
    entries = [e for e in entries if not only or e.name in only]
    paths = []
    for entry in tqdm(entries, desc="suite", unit="task", disable=None):
        task_path = out_dir / f"{entry.name}.toml"
        paths.append(task_path)
        if task_path.is_file():
            continue  # built earlier
        data = out_dir / "data" / entry.name
        if entry.holosoma is not None:
            if wheel is None:
                wheel = holosoma_wheel(cache_dir or cache_base() / "wheels")
            human, boxes = extract_holosoma(wheel, entry.holosoma, data)
            new_task(
                entry.name, human, task_path, "holosoma_mocap", boxes, "scaled", progress=False, window_s=entry.window_s
            )
        elif entry.fit is not None:
            clip, mesh = _fitted(entry, data)
            new_task(
                entry.name,
                clip,
                task_path,
                terrain_mesh=mesh,
                terrain_scale="real",
                progress=False,
                window_s=entry.window_s,
            )
        else:
            _plain_task(entry, task_path)
    return paths
