"""PPO options (BeyondMimic's settings) and the resolved run configuration read from a task file."""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass, field
from pathlib import Path

from egohtr_rl.envs.config import EnvConfig
from egohtr_rl.envs.physics import PhysicsError, check_physics, resolve_physics, runnable_here
from egohtr_rl.envs.pushes import check_pushes
from egohtr_rl.envs.sampling import check_sampling
from egohtr_rl.envs.terms import check_terms, observation_layout
from egohtr_rl.errors import ConfigFieldError, InputError
from egohtr_rl.project import recorded_path, resolve_recorded, where_recorded
from egohtr_rl.schema import Table, load_json_object, load_toml, override_dataclass
from egohtr_rl.tasks import DEFAULT_PAIR_MARGIN_M, TaskSpec, load_task


@dataclass(frozen=True)
class PPOConfig:
    num_timesteps: int = 200_000_000
    num_envs: int = 8192
    unroll_length: int = 24  # steps per env per update (BeyondMimic)
    num_minibatches: int = 4
    num_updates_per_batch: int = 5  # epochs
    learning_rate: float = 1e-3
    desired_kl: float = 0.01  # adaptive learning rate on KL
    entropy_cost: float = 0.005
    discounting: float = 0.99
    gae_lambda: float = 0.95
    clipping_epsilon: float = 0.2
    # value loss as rsl_rl (BeyondMimic, mjlab): coef * mean(max((V - R)^2, (V_clipped - R)^2)),
    # V clipped to within clipping_epsilon of the rollout's value (brax's default: 0.5 * 0.5, unclipped)
    value_loss_coef: float = 1.0
    clip_value_loss: bool = True
    max_grad_norm: float = 1.0
    policy_hidden: tuple[int, ...] = (512, 256, 128)
    value_hidden: tuple[int, ...] = (512, 256, 128)
    init_noise_std: float = 1.0
    num_evals: int = 30  # evaluations over the run; with a time budget, also spread over the budget
    eval_envs: int = 256
    seed: int = 0

    @property
    def env_steps_per_iteration(self) -> int:
        """Env steps collected by one PPO iteration: one unroll of ``unroll_length`` steps of every
        env, which ``num_updates_per_batch`` passes split into ``num_minibatches`` minibatches of
        ``num_envs // num_minibatches`` segments."""
        return self.num_envs * self.unroll_length


@dataclass(frozen=True)
class RunConfig:
    task: TaskSpec
    env: EnvConfig = field(default_factory=EnvConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)


# PPO counts that must be at least 1 (the rest of the integers must be >= 0).
_POSITIVE_PPO = ("num_timesteps", "num_envs", "unroll_length", "num_minibatches", "num_updates_per_batch", "eval_envs")


def _check_ppo(ppo: PPOConfig, source: str) -> PPOConfig:
    for f in dataclasses.fields(ppo):
        v = getattr(ppo, f.name)
        if isinstance(v, bool):
            continue
        if isinstance(v, (int, float)) and v < (1 if f.name in _POSITIVE_PPO else 0):
            raise InputError(
                source, f"ppo.{f.name}", f"expected {'>= 1' if f.name in _POSITIVE_PPO else '>= 0'}, got {v!r}"
            )
        if isinstance(v, tuple) and (not v or min(v) < 1):
            raise InputError(source, f"ppo.{f.name}", f"expected a non-empty list of layer sizes >= 1, got {list(v)}")
    if ppo.num_envs % ppo.num_minibatches:
        raise InputError(source, "ppo.num_envs", f"must be divisible by num_minibatches ({ppo.num_minibatches})")
    return ppo


def _check_env(env: EnvConfig, source: str) -> EnvConfig:
    """Every observation and reward term named is registered (``egohtr_rl/envs/terms.py``) and the
    physics setting can run (``egohtr_rl/envs/physics.py``)."""

    try:
        check_terms(env)
        check_physics(env)
        check_sampling(env.sampling)
        check_pushes(env.pushes)
    except (ConfigFieldError, PhysicsError) as err:
        raise InputError(source, err.field, err.message) from None
    return env


def load_run_config(
    path: str | Path, overrides: dict | None = None, overrides_source: str = "<overrides>"
) -> RunConfig:
    """A task file's [env] and [ppo] tables over the defaults, then ``overrides`` (same layout) read
    from ``overrides_source`` (named in errors); unknown keys and wrong types are ``InputError``s."""
    task = load_task(path)
    raw = load_toml(path, "task file")
    env = override_dataclass(EnvConfig(), raw.table("env"))
    ppo = override_dataclass(PPOConfig(), raw.table("ppo"))
    if "seed" in raw:
        ppo = dataclasses.replace(ppo, seed=raw.number("seed", integer=True, minimum=0))
    ppo = _check_ppo(ppo, str(path))
    env = _check_env(env, str(path))
    over = Table(overrides or {}, overrides_source).only(("env", "ppo"))
    env = _check_env(override_dataclass(env, over.table("env")), overrides_source)
    ppo = _check_ppo(override_dataclass(ppo, over.table("ppo")), overrides_source)
    return RunConfig(task, resolve_physics(env), ppo)  # config.json names the physics that runs


def with_env_overrides(cfg: RunConfig, overrides: dict, source: str = "--set") -> RunConfig:
    """``cfg`` with ``overrides`` (``{"env": {...}}``, as ``--set env.KEY=VALUE`` parses) over its env
    options, checked as a task file's are: an evaluation of a trained run under other conditions (a
    termination off, other reset noise). Keys outside ``env``, and env options that would change the
    policy's observations (``observation_layout``: the run's networks read its own), are
    ``InputError``s naming ``source`` and the changed options."""
    over = Table(overrides, source).only(("env",))
    env = _check_env(override_dataclass(cfg.env, over.table("env")), source)
    if observation_layout(env) != observation_layout(cfg.env):
        changed = config_differences(dataclasses.asdict(cfg.env), dataclasses.asdict(env))
        fields = ", ".join(f"env.{key}" for key in changed)
        raise InputError(source, fields, "changes what the policy observes; the run's networks read its own")
    return dataclasses.replace(cfg, env=resolve_physics(env))


# The run's input files, recorded with their content hashes in config.json.
INPUT_FIELDS = ("reference", "world_reference", "terrain_mesh")
# Task keys naming where a file lives: a resume compares the inputs by their recorded hashes instead (the
# task file's own options are all in the run's configuration), so a run resumes in another checkout.
WHERE_FILES_LIVE = ("task.path", "task.motion_source") + tuple(f"task.{name}" for name in INPUT_FIELDS)
# What a resumed run may change: how far and how often (the wall-clock budget is not configuration),
# how many envs it steps, and where its physics runs (the policy and learner state depend on neither:
# a run started on a CPU with native physics goes on with MJX on a GPU). config.json's ``segments``
# records each session.
RESUMABLE = (
    "ppo.num_timesteps",
    "ppo.num_evals",
    "ppo.num_envs",  # the learner state holds no per-env array: a GPU continues a CPU run with its batch
    "ppo.eval_envs",
    "env.physics",
    "env.native_threads",
    "env.warp_contacts_per_env",
    "env.warp_constraint_rows_per_env",
)


def file_sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


# The task's keys that name a file: recorded relative to the project root when inside it (project.py).
TASK_PATHS = ("path", "motion_source") + INPUT_FIELDS


def options_dict(cfg: RunConfig) -> dict:
    """The task, env and PPO options as JSON-ready dicts (file paths as ``project.recorded_path``)."""
    out = dataclasses.asdict(cfg)
    out["task"] = {k: (recorded_path(v) if k in TASK_PATHS and v is not None else v) for k, v in out["task"].items()}
    return out


def input_records(task: TaskSpec) -> dict:
    """Each input file of ``task`` that exists, with its SHA-256 (paths as ``project.recorded_path``)."""
    paths = {name: getattr(task, name) for name in INPUT_FIELDS}
    return {
        name: {"path": recorded_path(p), "sha256": file_sha256(p)}
        for name, p in paths.items()
        if p is not None and Path(p).is_file()
    }


def to_dict(
    cfg: RunConfig,
    terrain_key: str | None = None,
    reference_origin: dict | None = None,
    segments: list[dict] | None = None,
) -> dict:
    """config.json: the resolved task (paths as strings), env and PPO options, and the provenance of
    the inputs: each input file with its SHA-256, the scene cache's terrain key and, for a clip that
    stands in for the task's own (a noisy copy, say), how it was made; ``segments``: each session of
    the run (its first env step, physics, threads and device)."""
    out = options_dict(cfg)
    out["inputs"] = input_records(cfg.task)
    out["terrain_key"] = terrain_key
    out["reference_origin"] = reference_origin
    out["segments"] = list(segments or [])
    return out


def segment_record(cfg: RunConfig, start_step: int, device: str, started_utc: str) -> dict:
    """One session of a run, as ``segments`` in config.json lists it."""
    record = {"start_step": int(start_step), "physics": cfg.env.physics, "device": device, "started_utc": started_utc}
    if cfg.env.physics == "native":
        record["native_threads"] = cfg.env.native_threads
    return record


def recorded_segments(run_dir: Path) -> list[dict]:
    """The ``segments`` a run's config.json lists so far (none for a new run or one from before them)."""
    path = run_dir / "config.json"
    if not path.is_file():
        return []
    found = load_json_object(path, "run config").raw.get("segments")
    return [s for s in found if isinstance(s, dict)] if isinstance(found, list) else []


def recorded_reference_origin(run_dir: Path) -> dict:
    """How a run's substitute clip was made, as its config.json records it ({} for the task's own clip;
    "reference_noise" is its name in runs before the one results vocabulary)."""
    raw = load_json_object(run_dir / "config.json", "run config").raw
    return raw.get("reference_origin", raw.get("reference_noise")) or {}


def config_differences(a: dict, b: dict, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two nested config dicts."""
    out = []
    for key in sorted(set(a) | set(b)):
        x, y = a.get(key), b.get(key)
        if isinstance(x, dict) and isinstance(y, dict):
            out += config_differences(x, y, f"{prefix}{key}.")
        elif (list(x) if isinstance(x, tuple) else x) != (list(y) if isinstance(y, tuple) else y):
            out.append(f"{prefix}{key}")
    return out


def migrate_env(env: dict) -> dict:
    """A run's recorded ``env`` table in today's layout: runs before the declared terms had a second
    switch for the contact reward (``contact_reward = false``, now ``rewards.contact = 0``); runs before
    ``rewards.joint_limit_covers_reference`` trained with fixed soft limits (it is on by default now)."""
    env = dict(env)
    if "contact_reward" in env:
        if not env.pop("contact_reward"):
            env["rewards"] = {**env.get("rewards", {}), "contact": 0.0}
    rewards = env.get("rewards", {})
    if isinstance(rewards, dict) and "joint_limit_covers_reference" not in rewards:
        env["rewards"] = {**rewards, "joint_limit_covers_reference": False}
    return env


def _margin(task: Table) -> float:
    """``task.pair_margin_m``: a number (runs before this release recorded it as a string)."""
    value = task.raw.get("pair_margin_m", DEFAULT_PAIR_MARGIN_M)
    try:
        margin = float(value)
    except (TypeError, ValueError):
        margin = -1.0
    if not margin >= 0:
        raise task.error("pair_margin_m", f"expected a number >= 0, got {value!r}")
    return margin


def _window(task: Table) -> tuple[float, float] | None:
    """``task.window_s``: None or [start, end] seconds (runs before it was recorded train the whole clip)."""
    value = task.raw.get("window_s")
    if value is None:
        return None
    if not (isinstance(value, list) and len(value) == 2 and all(isinstance(x, (int, float)) for x in value)):
        raise task.error("window_s", f"expected [start, end] in seconds, got {value!r}")
    return float(value[0]), float(value[1])


def _recorded_inputs(raw: Table) -> dict[str, tuple[Path, str]] | None:
    """config.json's ``inputs``: each input's path as recorded (relative to the project root when it was
    inside it) and SHA-256 (None for a run from before the hashes were recorded); a malformed entry is an
    ``InputError`` naming it."""
    if raw.raw.get("inputs") is None:
        return None
    inputs = raw.table("inputs")
    out = {}
    for name in inputs.keys():
        entry = inputs.table(name).only(("path", "sha256"))
        out[name] = (Path(entry.string("path")), entry.string("sha256"))
    return out


def recorded_input_hashes(run_dir: Path) -> dict[str, str] | None:
    """The SHA-256 of each input a run recorded in its config.json, by input name (None before the
    hashes were recorded): what a resume compares with its own task's inputs."""
    found = _recorded_inputs(load_json_object(run_dir / "config.json", "run config"))
    return None if found is None else {name: digest for name, (_, digest) in found.items()}


def read_run_config(run_dir: Path, allow_changed_reference: bool = False, check_inputs: bool = True) -> RunConfig:
    """The configuration a run trained with, from its config.json alone (the task file may have
    changed or gone since). Relative paths resolve against this checkout's root; each input is read from
    its ``inputs.<name>.path`` (edit it to point the run at another copy). An input file that is missing,
    or whose bytes changed since training, is an ``InputError`` (the latter unless
    ``allow_changed_reference``); ``check_inputs=False`` reads the record only (a resume compares the
    recorded hashes with its own task's inputs)."""
    cfg_path = run_dir / "config.json"
    if not cfg_path.is_file():
        raise InputError(run_dir, "config.json", "not a run directory (no config.json)")
    # "reference_noise": the name of "reference_origin" in runs before the one results vocabulary
    known = (
        "task",
        "env",
        "ppo",
        "inputs",
        "terrain_key",
        "reference_origin",
        "reference_noise",
        "segments",
        "init_from",
    )
    raw = load_json_object(cfg_path, "run config").only(known)
    t = raw.table("task", required=True).only([f.name for f in dataclasses.fields(TaskSpec)])
    path_or_none = lambda key: None if t.raw.get(key) is None else resolve_recorded(t.string(key))  # noqa: E731
    task = TaskSpec(
        name=t.string("name"),
        path=str(resolve_recorded(t.string("path"))),
        motion_source=path_or_none("motion_source"),
        skeleton=t.string("skeleton", "auto"),
        reference=resolve_recorded(t.string("reference")),
        terrain_mesh=path_or_none("terrain_mesh"),
        terrain_scale=t.string("terrain_scale", "scaled"),
        pair_margin_m=_margin(t),
        world_reference=path_or_none("world_reference"),
        window_s=_window(t),
    )
    recorded_env = override_dataclass(
        EnvConfig(), Table(migrate_env(raw.table("env", required=True).raw), cfg_path, "env")
    )
    # a resume (check_inputs=False) compares the record and takes its physics from its own task: no note
    env = _check_env(runnable_here(recorded_env, str(cfg_path) if check_inputs else None), str(cfg_path))
    ppo = _check_ppo(override_dataclass(PPOConfig(), raw.table("ppo", required=True)), str(cfg_path))
    inputs = _recorded_inputs(raw) or {}
    task = dataclasses.replace(task, **{n: resolve_recorded(p) for n, (p, _) in inputs.items() if n in INPUT_FIELDS})
    for name, (recorded, digest) in inputs.items() if check_inputs else ():
        path = resolve_recorded(recorded)
        if not path.is_file():
            raise InputError(
                cfg_path,
                f"inputs.{name}.path",
                f"the run's {name.replace('_', ' ')} {where_recorded(recorded)} is missing here; put a copy there "
                f"(sha256 {digest[:12]}...) or set inputs.{name}.path to a copy's path",
            )
        if not allow_changed_reference and file_sha256(path) != digest:
            raise InputError(
                path,
                None,
                f"changed since the run trained (its sha256 in {cfg_path} differs); pass --allow-changed-reference to "
                "use it anyway",
            )
    return RunConfig(task, env, ppo)
