"""Train one expert: brax PPO over the tracking env; a run directory that a killed run resumes from.

run_dir/config.json (resolved), metrics.csv, events.* (TensorBoard), curve.png, checkpoints/, eval.json,
eval_bins.csv / eval_bins.png (success per start bin of the last evaluation).
A checkpoint (``egohtr_rl.train.checkpoint``: data, never code; the newest ``keep_checkpoints`` are
kept) holds the whole learner state (optimiser moments and adapted learning rate, network and
normaliser parameters, RNG), the step count and the adaptive-start failure counts: a resumed run
continues the same optimisation; only the envs restart from fresh reference-state starts.
"""

from __future__ import annotations

import datetime
import json
import math
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from egohtr_rl.atomic import write_json
from egohtr_rl.envs.physics import PhysicsError
from egohtr_rl.envs.setup import build_parts, make_env
from egohtr_rl.envs.wrappers import AdaptiveStartWrapper
from egohtr_rl.errors import InputError
from egohtr_rl.project import recorded_path
from egohtr_rl.schema import load_json_object
from egohtr_rl.train.checkpoint import checkpoint_step, latest_checkpoint, load_checkpoint, save_checkpoint
from egohtr_rl.train.config import (
    RESUMABLE,
    WHERE_FILES_LIVE,
    RunConfig,
    config_differences,
    file_sha256,
    input_records,
    options_dict,
    read_run_config,
    recorded_input_hashes,
    recorded_reference_origin,
    recorded_segments,
    segment_record,
    to_dict,
)
from egohtr_rl.train.eval_report import write_eval_outputs
from egohtr_rl.train.evaluate import evaluation_key, make_eval_fn, noise_free_rollout
from egohtr_rl.train.learner import Learner, combine_iterations, episode_means, steps_per_epoch, strip_weak_types
from egohtr_rl.train.metrics_file import append_metrics, write_curve
from egohtr_rl.train.progress import progress_lines

MAIN_TERMS = ("reward/body_pos", "reward/anchor_pos", "reward/contact")


def num_worlds(cfg) -> int:
    """The most envs a run steps at once: its batch, its pool of fresh starts, its evaluation."""
    pool = math.ceil(max(cfg.env.sampling.reset_pool_fraction, 0.0) * cfg.ppo.num_envs)
    return max(cfg.ppo.num_envs, pool, cfg.ppo.eval_envs)


def train(
    cfg: RunConfig,
    run_dir: Path,
    progress: bool = True,
    env=None,
    time_budget_s: float | None = None,
    keep_checkpoints: int = 1,
    reference_origin: dict | None = None,
    init_from: Path | None = None,
) -> dict:
    """Train (or resume) the expert of ``cfg`` in ``run_dir``; returns the final evaluation.

    Evaluates and checkpoints every ``steps_per_epoch`` PPO iterations (``ppo.num_evals`` times over
    ``ppo.num_timesteps``); with ``time_budget_s``, also whenever ``time_budget_s / ppo.num_evals`` of
    wall-clock has passed since the last evaluation, so a budgeted run's curve has ``num_evals``
    points whatever the throughput. A checkpoint holds the whole learner state and the adaptive-start
    failure counts. ``wall_s`` in ``metrics.csv`` is training wall-clock summed over resumes
    (compilation and evaluation included); with ``time_budget_s`` no new iteration starts once it
    has passed, and the iterations since the last evaluation are evaluated and saved.

    A resume must use the configuration the run started with (``check_resume``); config.json records
    it with the inputs' hashes, the terrain key and ``reference_origin`` (how a substitute clip was made).

    ``init_from``: a checkpoint (of networks of the same shapes) that a run without one of its own starts
    from, at that checkpoint's step, with its failure counts, under this run's configuration (a
    fine-tune: the same policy with another reward or termination, say); config.json's ``init_from``
    records it with its SHA-256.
    """
    check_resume(run_dir, cfg, reference_origin)
    terrain_key = None
    if env is None:
        parts = build_parts(cfg.task)
        env, terrain_key = make_env(cfg.task, cfg.env, parts, num_worlds(cfg)), parts.terrain_key
    run_dir.mkdir(parents=True, exist_ok=True)  # once the task's inputs have been read and checked
    p = cfg.ppo
    batched = AdaptiveStartWrapper(env)
    learner = Learner(batched, p, steps_per_epoch(p))
    ckpt_path = latest_checkpoint(run_dir)
    fresh = learner.init(p.seed)
    init_record = _init_record(run_dir, None if ckpt_path else init_from)
    source = ckpt_path or (Path(init_from) if init_from is not None else None)
    ckpt = load_checkpoint(source, learner_template=fresh) if source else None
    step = int(ckpt["step"]) if ckpt else 0
    state = strip_weak_types(jax.device_put(ckpt["learner"])) if ckpt else fresh
    reset_keys = jax.random.split(jax.random.fold_in(jax.random.PRNGKey(p.seed), step), p.num_envs)
    env_state = None  # the envs' first states, made when first needed: a session whose budget is spent makes none

    def envs():
        nonlocal env_state
        if env_state is None:
            env_state = learner.reset(reset_keys)
            if ckpt:
                env_state = batched.with_failures(env_state, jnp.asarray(ckpt["bin_failures"]))
        return env_state

    if ckpt:
        how = f"resuming from checkpoint {ckpt_path.name}" if ckpt_path else f"starting from {init_from}"
        print(f"{run_dir}: {how} at {step:,} env steps", flush=True)
    print(start_summary(cfg, step), flush=True)
    started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    # the sessions that led to the checkpoint (one that saved nothing before this one started is dropped)
    segments = [s for s in recorded_segments(run_dir) if ckpt and s.get("start_step", 0) < step]
    segments.append(segment_record(cfg, step, jax.devices()[0].device_kind, started))
    record = to_dict(cfg, terrain_key, reference_origin, segments)
    write_json(run_dir / "config.json", record | ({"init_from": init_record} if init_record else {}))
    eval_fn = make_eval_fn(env, learner.make_policy, p.eval_envs)
    writer = _tensorboard(run_dir)
    bar = tqdm(
        total=p.num_timesteps,
        initial=step,
        unit=" env steps",
        unit_scale=True,
        desc=cfg.task.name,
        disable=None if progress else True,
    )
    final = (ckpt or {}).get("metrics", {}) if ckpt_path else {}  # a run started --init-from has no past of its own
    last_result = None
    wall0 = float(final.get("wall_s", 0.0))  # wall-clock of earlier sessions of this run
    lines = progress_lines(cfg.task.name, p.num_timesteps, step, progress, time_budget_s, wall0)
    t0, offset = time.perf_counter(), step

    def wall_s() -> float:
        return wall0 + time.perf_counter() - t0

    def evaluate_and_save(interval_sps: float, train_metrics: dict) -> dict:
        nonlocal last_result
        params = learner.inference_params(state)
        result = jax.device_get(eval_fn(params, evaluation_key(p.seed, step)))
        last_result = result
        session_s = time.perf_counter() - t0
        row = {k: float(v) for k, v in result.items() if np.ndim(v) == 0}
        row.update(
            env_steps=step,
            wall_s=round(wall_s(), 2),
            steps_per_s=round((step - offset) / session_s, 1) if step > offset else 0.0,
            interval_steps_per_s=round(interval_sps, 1),
            episode_reward=train_metrics.get("episode/sum_reward", float("nan")),
            episode_length=train_metrics.get("episode/length", float("nan")),
        )
        if "episode/nonfinite" in train_metrics:  # env steps whose physics blew up (each ends its episode)
            row["nonfinite_per_step"] = round(train_metrics["episode/nonfinite"], 6)
        if "episode/solver_iteration_cap" in train_metrics:  # Warp: env steps whose solver stopped at its cap
            row["solver_cap_per_step"] = round(train_metrics["episode/solver_iteration_cap"], 5)
        append_metrics(run_dir, row)
        _log(writer, step, {**{f"eval/{k}": v for k, v in row.items()}, **train_metrics})
        save_checkpoint(run_dir, step, params, state, batched.failures(envs()), row, keep=keep_checkpoints)
        np.save(run_dir / "eval_qpos.npy", noise_free_rollout(result))
        terms = {
            k.split("/")[-1]: f"{train_metrics[f'episode/{k}']:.3f}"
            for k in MAIN_TERMS
            if f"episode/{k}" in train_metrics
        }
        bar.n = step
        bar.set_postfix(
            SR=f"{100 * row['success_rate']:.0f}%", interval_env_steps_per_s=f"{interval_sps:,.0f}", **terms
        )
        bar.refresh()
        if lines is not None:
            lines.update(step, row["success_rate"], interval_sps or None)
        return row

    if step == 0 and p.num_evals > 1:
        final = evaluate_and_save(0.0, {})
    eval_every_s = time_budget_s / max(p.num_evals, 1) if time_budget_s is not None else None
    next_eval_step = step + learner.env_steps_per_epoch
    since_eval, outs, last_eval_wall = 0.0, [], wall_s()
    while step < p.num_timesteps:
        if time_budget_s is not None and wall_s() >= time_budget_s:
            bar.write(f"time budget of {time_budget_s / 60:.3g} min reached at {step:,} env steps; resume to go on")
            break
        t = time.perf_counter()
        state, env_state, out = learner.iterate(state, envs())
        jax.block_until_ready(out)  # time the iteration, not its dispatch
        since_eval += time.perf_counter() - t
        outs.append(out)
        step += p.env_steps_per_iteration
        if lines is not None:
            lines.update(step)
        if evaluation_due(step, next_eval_step, p.num_timesteps, wall_s(), last_eval_wall, eval_every_s, time_budget_s):
            final = _evaluate_iterations(evaluate_and_save, outs, since_eval, p.env_steps_per_iteration)
            since_eval, outs, last_eval_wall = 0.0, [], wall_s()
            next_eval_step = step + learner.env_steps_per_epoch
    bar.close()
    if lines is not None:
        lines.close()
    # which GPU (or CPU) the figures come from, and the length of the clip they are about
    device = {"device": jax.devices()[0].device_kind, "clip_s": round((env.ref.num_frames - 1) * env.dt_s, 3)}
    if last_result is not None:
        extra = {k: final[k] for k in ("env_steps", "wall_s") if k in final} | device
        write_eval_outputs(run_dir, last_result, env, extra)
    else:
        write_json(run_dir / "eval.json", final | device)
    write_curve(run_dir)
    if writer is not None:
        writer.close()
    return final


def start_summary(cfg: RunConfig, step: int) -> str:
    """The run's one start line: task, physics that runs (``auto`` resolved), device, batch, start step."""
    threads = f" on {cfg.env.native_threads} threads" if cfg.env.physics == "native" else ""
    return (
        f"{cfg.task.name}: {PHYSICS_NAMES.get(cfg.env.physics, cfg.env.physics)} physics{threads} on "
        f"{jax.devices()[0].device_kind}, {cfg.ppo.num_envs:,} envs, "
        f"from env step {step:,} of {cfg.ppo.num_timesteps:,}"
    )


PHYSICS_NAMES = {"warp": "MJX-Warp", "jax": "MJX-JAX", "native": "MuJoCo C (native)"}


def _init_record(run_dir: Path, init_from: Path | None) -> dict | None:
    """config.json's ``init_from``: the checkpoint a new run starts from (path, SHA-256, step), or the one
    an earlier session of this run recorded."""
    if init_from is None:
        path = run_dir / "config.json"
        earlier = load_json_object(path, "run config").raw.get("init_from") if path.is_file() else None
        return earlier if isinstance(earlier, dict) else None
    init_from = Path(init_from)
    if not init_from.is_file():
        raise InputError(init_from, None, "the checkpoint given by --init-from is missing")
    return {"path": recorded_path(init_from), "sha256": file_sha256(init_from), "step": checkpoint_step(init_from)}


def check_resume(run_dir: Path, cfg: RunConfig, reference_origin: dict | None = None) -> None:
    """A run directory holding a checkpoint resumes only with the configuration it started with, up to
    ``config.RESUMABLE`` (step goal, evaluation count) and the budget; anything else is an ``InputError``
    listing the keys that differ. A caller that says how its substitute clip was made
    (``reference_origin``) resumes only a run whose clip was made so: the clip's hash alone would let a
    clip of another noise model train on under this one's name."""
    if latest_checkpoint(run_dir) is None or not (run_dir / "config.json").is_file():
        return
    stored = read_run_config(run_dir, check_inputs=False)
    if reference_origin is not None:
        recorded_origin = recorded_reference_origin(run_dir)
        if recorded_origin != reference_origin:
            raise InputError(
                run_dir / "config.json",
                "reference_origin",
                f"this run's clip was made as {json.dumps(recorded_origin, sort_keys=True)}, not as "
                f"{json.dumps(reference_origin, sort_keys=True)}; resume it with the options it trained "
                "with or train into a new --out",
            )
    recorded = recorded_input_hashes(run_dir)  # None before the hashes were recorded
    # where the files live is not configuration: with their hashes recorded, the inputs compare by
    # content, so a checkout elsewhere (or a relative task path) resumes a committed run
    moved = () if recorded is None else WHERE_FILES_LIVE
    changed = [k for k in config_differences(options_dict(stored), options_dict(cfg)) if k not in RESUMABLE + moved]
    if recorded is not None:
        now = input_records(cfg.task)
        now_sha = {k: v["sha256"] for k, v in now.items()}
        changed += [f"inputs.{k}" for k in sorted(set(recorded) | set(now_sha)) if recorded.get(k) != now_sha.get(k)]
    if changed:
        recorded_options = options_dict(stored)
        sets = [
            f"--set {k}={_toml_value(_dotted(recorded_options, k))}" for k in changed if k.startswith(("env.", "ppo."))
        ]
        hint = f" (to resume it as it trained: {' '.join(sets)})" if sets else ""
        raise InputError(
            run_dir / "config.json",
            None,
            f"this run trained with another configuration ({', '.join(changed)} "
            f"{'differs' if len(changed) == 1 else 'differ'}); "
            f"resume with the same one{hint} or train into a new --out",
        )


def _dotted(tree: dict, key: str):
    for part in key.split("."):
        tree = tree.get(part) if isinstance(tree, dict) else None
    return tree


def _toml_value(value) -> str:
    """A recorded option as ``--set`` reads it (TOML)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string, escapes included
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(value)


def evaluation_due(
    step: int,
    next_eval_step: int,
    num_timesteps: int,
    wall_s: float,
    last_eval_wall_s: float,
    eval_every_s: float | None,
    time_budget_s: float | None,
) -> bool:
    """After an iteration: evaluate at the step schedule's next point, at the end of the run, when
    ``eval_every_s`` of wall-clock has passed since the last evaluation, or when the budget is spent."""
    by_steps = step >= next_eval_step or step >= num_timesteps
    by_time = eval_every_s is not None and wall_s - last_eval_wall_s >= eval_every_s
    spent = time_budget_s is not None and wall_s >= time_budget_s
    return by_steps or by_time or spent


def _evaluate_iterations(evaluate_and_save, outs: list[dict], seconds: float, steps_per_iteration: int) -> dict:
    """Evaluate after ``outs`` (the iterations since the last evaluation), with their throughput (the
    first iterations of a session include compilation)."""
    metrics = jax.device_get(combine_iterations(outs))
    train_metrics = {f"train/{k}": float(v) for k, v in metrics["loss"].items()} | episode_means(metrics["episodes"])
    if train_metrics.get("episode/physics_overflow", 0.0) > 0.0:  # Warp dropped contacts: the physics is wrong
        raise PhysicsError(
            "env.warp_contacts_per_env",
            "Warp's contact or constraint buffers overflowed in training (contacts were dropped): raise "
            "env.warp_contacts_per_env and env.warp_constraint_rows_per_env (0 sizes them from the task's pairs)",
        )
    return evaluate_and_save(len(outs) * steps_per_iteration / max(seconds, 1e-9), train_metrics)


def _log(writer, step: int, scalars: dict) -> None:
    if writer is not None:
        for k, v in scalars.items():
            if np.isfinite(v):  # e.g. no episode has ended yet
                writer.add_scalar(k, float(v), step)


def _tensorboard(run_dir: Path):
    try:  # lazy: TensorBoard events are optional (without tensorboardX a run writes none)
        from tensorboardX import SummaryWriter
    except ImportError:
        return None
    return SummaryWriter(str(run_dir))
