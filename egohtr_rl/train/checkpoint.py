"""Checkpoints as data: arrays, numbers and strings in flax's msgpack encoding, never code.

``checkpoints/step_<N>.msgpack`` holds ``format``, ``step``, the inference ``params`` (normaliser,
policy, value), the whole ``learner`` state (restored into the structure of a freshly initialised
one, so a resumed run continues the same optimisation), the adaptive-start ``bin_failures`` and the
evaluation row ``metrics``. Reading one builds nothing but arrays and dicts, so evaluating or
exporting a run directory someone shared runs none of its content.

A result folder commits its checkpoint xz-compressed beside its config.json (``step_<N>.msgpack.xz``,
or split into ``.part0``, ``.part1``, ... where one file would be too large): such a folder, or a copy
of it, is read and resumed as it is; new checkpoints go to ``checkpoints/``.

Checkpoints written before this format (``step_<N>.pkl``) are still read for one release, through an
unpickler that admits only the classes such checkpoints hold (NumPy and JAX arrays, brax's
normaliser state and network parameters, optax's Adam states, this project's learner state).
"""

from __future__ import annotations

import lzma
import os
import re
import signal
from pathlib import Path

import flax.serialization
import jax
import numpy as np
from brax.training.acme import running_statistics

from egohtr_rl.atomic import atomic_open
from egohtr_rl.errors import InputError
from egohtr_rl.readers import DATA_GLOBALS, read_bytes, restricted_pickle

FORMAT = "egohtr-rl checkpoint 1"
# Test-only: "STEP" or "STEP@RUN" makes a run (every run, or the one whose directory is named RUN) stop
# itself (SIGSTOP) right after writing the checkpoint of STEP, so that a test kills it at a known point.
HALT_ENV = "EGOHTR_RL_TEST_HALT_AFTER_CHECKPOINT"
SUFFIX = ".msgpack"
LEGACY_SUFFIX = ".pkl"
# A checkpoint's file name: step_<N><format>, the compressed one optionally as the first of its parts.
_NAME = re.compile(r"^step_(\d+)(\.msgpack|\.msgpack\.xz|\.msgpack\.xz\.part0|\.pkl)$")
# Of two checkpoints of one step, the one read: the plain file over the compressed one over the legacy one.
_PREFERENCE = (".pkl", ".msgpack.xz.part0", ".msgpack.xz", ".msgpack")
# what a legacy checkpoint pickle may reconstruct (module, name)
_LEGACY_GLOBALS = DATA_GLOBALS | {
    ("jax._src.array", "_reconstruct_array"),
    ("brax.training.acme.running_statistics", "RunningStatisticsState"),
    ("brax.training.acme.running_statistics", "NormalizationMode"),
    ("brax.training.types", "UInt64"),
    ("brax.training.agents.ppo.losses", "PPONetworkParams"),
    ("egohtr_rl.train.learner", "LearnerState"),
    ("optax._src.base", "EmptyState"),
    ("optax._src.transform", "ScaleByAdamState"),
    ("optax.schedules._inject", "InjectStatefulHyperparamsState"),
    ("optax._src.transform", "ScaleByScheduleState"),
}


def checkpoint_step(path: Path) -> int:
    return int(Path(path).name.split("_")[1].split(".")[0])


def _format(path: Path) -> str:
    return _NAME.match(path.name).group(2)


def all_checkpoints(run_dir: Path) -> list[Path]:
    """The run's checkpoints, oldest first: those in ``checkpoints/`` (every format) and a result folder's
    compressed one beside config.json."""
    found = [p for p in (run_dir / "checkpoints").glob("step_*") if _NAME.match(p.name)]
    found += [p for p in run_dir.glob("step_*.msgpack.xz*") if _NAME.match(p.name)]
    return sorted(found, key=lambda p: (checkpoint_step(p), _PREFERENCE.index(_format(p))))


def latest_checkpoint(run_dir: Path) -> Path | None:
    found = all_checkpoints(run_dir)
    return found[-1] if found else None


def save_checkpoint(
    run_dir: Path, step: int, params, learner_state, bin_failures, metrics: dict, keep: int = 1
) -> Path:
    """Writes ``step_<step>.msgpack`` (atomically), then removes all but the newest ``keep``."""
    path = run_dir / "checkpoints" / f"step_{step:012d}{SUFFIX}"
    content = {
        "format": FORMAT,
        "step": int(step),
        "params": flax.serialization.to_state_dict(jax.device_get(params)),
        "learner": flax.serialization.to_state_dict(jax.device_get(learner_state)),
        "bin_failures": np.asarray(bin_failures),
        "metrics": {k: float(v) for k, v in metrics.items()},
    }
    with atomic_open(path) as f:
        f.write(flax.serialization.msgpack_serialize(content))
    for old in all_checkpoints(run_dir)[:-keep] if keep > 0 else []:
        if old.parent == path.parent:  # a result folder's committed checkpoint stays
            old.unlink(missing_ok=True)
    halt_if_asked(run_dir, step)
    return path


def halt_if_asked(run_dir: Path, step: int) -> None:
    """Stop this process (SIGSTOP) when ``HALT_ENV`` names ``step`` (and this run); a test then kills it."""
    want = os.environ.get(HALT_ENV)
    if not want:
        return
    at, _, name = want.partition("@")
    if int(at) == int(step) and name in ("", Path(run_dir).name):
        os.kill(os.getpid(), signal.SIGSTOP)


def load_checkpoint(path: Path, learner_template=None) -> dict:
    """``step``, ``params`` (normaliser, policy, value), ``bin_failures``, ``metrics`` and, given
    ``learner_template`` (a freshly initialised learner state), ``learner``. A file that is not an
    egohtr-rl checkpoint is an ``InputError`` naming it."""
    path = Path(path)
    data = _checkpoint_bytes(path)
    raw = _legacy(data, path) if path.suffix == LEGACY_SUFFIX else _restore(data, path)
    if not isinstance(raw, dict) or "params" not in raw or "step" not in raw:
        raise InputError(path, None, "not an egohtr-rl checkpoint (expected 'step' and 'params')")
    if path.suffix == LEGACY_SUFFIX:
        return raw
    try:
        out = {
            "step": int(raw["step"]),
            "params": _params(raw["params"]),
            "bin_failures": np.asarray(raw.get("bin_failures", [])),
            "metrics": dict(raw.get("metrics", {})),
        }
        if learner_template is not None:
            out["learner"] = flax.serialization.from_state_dict(learner_template, raw["learner"])
    except (KeyError, TypeError, ValueError) as err:
        raise InputError(
            path, None, f"checkpoint does not match this run's networks: {type(err).__name__}: {err}"
        ) from None
    if learner_template is not None:
        _check_shapes(path, learner_template, out["learner"])
    return out


def _check_shapes(path: Path, template, restored) -> None:
    """An ``InputError`` naming the first array of ``restored`` whose shape is not ``template``'s
    (a checkpoint of other networks or observations restores without complaint otherwise)."""
    for (where, want), got in zip(
        jax.tree_util.tree_flatten_with_path(template)[0], jax.tree_util.tree_leaves(restored)
    ):
        if np.shape(want) != np.shape(got):
            name = jax.tree_util.keystr(where)
            raise InputError(
                path,
                None,
                f"the checkpoint's learner does not match this run's: {name} has shape {list(np.shape(got))}, "
                f"expected {list(np.shape(want))}; resume with the networks it was trained with or train into a "
                "new --out",
            )


def _checkpoint_bytes(path: Path) -> bytes:
    """The checkpoint's msgpack (or pickle) bytes: an ``.xz`` file decompressed, its parts joined first."""
    if not path.name.endswith((".xz", ".part0")):
        return read_bytes(path, "checkpoint")
    parts = [path]
    if path.name.endswith(".part0"):
        stem = path.name.removesuffix("0")
        while (nxt := path.with_name(f"{stem}{len(parts)}")).is_file():
            parts.append(nxt)
    try:
        return lzma.decompress(b"".join(read_bytes(p, "checkpoint") for p in parts))
    except lzma.LZMAError as err:
        raise InputError(path, None, f"corrupt or truncated xz checkpoint ({len(parts)} files): {err}") from None


def _restore(data: bytes, path: Path) -> dict:
    try:
        raw = flax.serialization.msgpack_restore(data)
    except Exception as err:  # msgpack raises its own types for garbage
        raise InputError(path, None, f"corrupt or truncated checkpoint: {type(err).__name__}") from None
    if not isinstance(raw, dict) or raw.get("format") != FORMAT:
        raise InputError(path, "format", f"expected {FORMAT!r}")
    return raw


def _params(d: dict) -> tuple:
    """(normaliser, policy, value) from their state dicts: brax's normaliser state (restored into one
    initialised for the recorded observation shapes), flax parameter dicts."""
    norm = d["0"]
    spec = jax.tree_util.tree_map(lambda v: jax.ShapeDtypeStruct(np.shape(v), np.asarray(v).dtype), norm["mean"])
    normalizer = flax.serialization.from_state_dict(running_statistics.init_state(spec), norm)
    return normalizer, d["1"], d["2"]


def _legacy(data: bytes, path: Path) -> object:
    """A checkpoint pickle of an earlier release, unpickled through the allowlist above."""
    return restricted_pickle(data, path, "checkpoint", _LEGACY_GLOBALS, "not a class an egohtr-rl checkpoint holds")
