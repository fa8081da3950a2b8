#!/usr/bin/env python3
"""Env steps/s of the MJX tracking env alone and of full PPO training, flat ground vs the demo terrain,
for the default env and for variants of it measured in the same run (a baseline beside each change).

Env-only: the batched training wrapper stepped with random actions in a jitted scan, in PPO-sized
iterations (``begin_iteration``, then ``unroll_length`` steps: adaptive starts, the reset pool).
Full PPO: a short `egohtr_rl.train.run.train`, counted over the iterations between two evaluations
(compile excluded). Physics alone (``--physics-alone``): the same batch and steps through the
physics of a control step only, so that env-only minus physics is the env's own share (its terms,
observations, resets). PPO breakdown (``--breakdown``): one PPO iteration's two halves, the rollout
(``Learner.rollout``: the env steps and the policy that acts) and the update (``Learner.update``:
the SGD passes and the normaliser), each jitted and timed alone, beside the whole iteration. Prints
the accelerator, its memory (JAX's peak and, on a GPU, what nvidia-smi counts for the device: MJX-Warp
allocates outside JAX's pool) and the figures.

Variants: ``default`` (reset pool, solver 10 / 20 iterations as mjlab's tracking task),
``every-step-resets`` (a reset computed for every env at every step, kept where an episode ended:
the env before the reset pool), ``mujoco-solver`` (MuJoCo's default caps, 100 / 50 iterations),
``whole-data-copies`` (resets and the keep-the-last-finite-state rule copying the whole physics data,
as before 2026-12-23, instead of its state fields). The env's own share part by part, each against
``default`` in env-only mode: ``no-height-scan`` (the scan observation off), ``no-contact-terms`` (the
contact reward, the undesired-contact penalty and the foot-load observation off; the loads are still
read for the metrics), ``one-reward-term``
(only ``body_pos`` rewarded).
"""

from __future__ import annotations

import argparse
import contextlib
import subprocess
import tempfile
import time
from pathlib import Path

import jax

from egohtr_rl.cache import enable_jax_compilation_cache
from egohtr_rl.envs import jmath
from egohtr_rl.envs.config import EnvConfig, RewardConfig
from egohtr_rl.envs.physics import Physics
from egohtr_rl.envs.setup import make_env
from egohtr_rl.envs.wrappers import AdaptiveStartWrapper
from egohtr_rl.train.config import load_run_config
from egohtr_rl.train.learner import Learner
from egohtr_rl.train.metrics_file import read_metrics
from egohtr_rl.train.presets import merge
from egohtr_rl.train.run import train

REPO = Path(__file__).resolve().parent.parent
TASKS = {"flat": REPO / "tasks/flat_cmu_01_01.toml", "demo": REPO / "tasks/climb_box_up.toml"}
VARIANTS = {
    "default": {},
    "every-step-resets": {"env": {"sampling": {"reset_pool_fraction": 0.0}}},
    "mujoco-solver": {"env": {"solver_iterations": 100, "solver_ls_iterations": 50}},
    "whole-data-copies": {},  # PATCHES
    # the env's own share, part by part (env-only against default): each drops one group of its work
    "no-height-scan": {"env": {"height_scan": False}},
    "no-contact-terms": {
        "env": {
            "rewards": {"terms": [t for t in RewardConfig().terms if t not in ("contact", "undesired_contacts")]},
            "observations": [o for o in EnvConfig().observations if o != "foot_loads"],
        }
    },
    "one-reward-term": {"env": {"rewards": {"terms": ["body_pos"]}}},
}
UNROLL = 24  # env steps per PPO iteration (PPOConfig.unroll_length)


@contextlib.contextmanager
def whole_data_copies():
    """The env as it was before 2026-12-23: restarts and the keep-the-last-finite-state rule copied the
    whole physics data (every batched field; Warp's shared buffers kept), and the pool's entries were
    gathered whole, instead of the state fields alone (``egohtr_rl.envs.physics.STATE_FIELDS``)."""
    saved = Physics.restart, Physics.revert_nonfinite, Physics.take_state

    def shared(physics) -> frozenset[str]:
        if physics.impl != "warp":
            return frozenset()
        from mujoco.mjx.warp import types

        return frozenset(types.DATA_NON_VMAP)

    def leaf(path) -> str:
        return str(getattr(path[-1], "name", path[-1]))

    def where_whole(physics, mask, new, old):
        names = shared(physics)
        return jax.tree_util.tree_map_with_path(
            lambda path, a, b: b if leaf(path) in names else jmath.where_leading(mask, a, b), new, old
        )

    def take_whole(physics, pool, index, rest):
        names = shared(physics)
        return jax.tree_util.tree_map_with_path(lambda path, x, y: y if leaf(path) in names else x[index], pool, rest)

    Physics.restart = lambda self, done, fresh, data: where_whole(self, done, fresh, data)
    Physics.revert_nonfinite = lambda self, finite, data, previous: where_whole(self, finite, data, previous)
    Physics.take_state = take_whole
    try:
        yield
    finally:
        Physics.restart, Physics.revert_nonfinite, Physics.take_state = saved


# variants that change the env's code rather than its configuration, applied while they are measured
PATCHES = {"whole-data-copies": whole_data_copies}


def peak_memory_gb() -> float:
    stats = jax.devices()[0].memory_stats() or {}
    return stats.get("peak_bytes_in_use", 0) / 2**30


def device_memory_gib() -> float | None:
    """Memory in use on GPU 0 as nvidia-smi counts it (JAX's pool and what MJX-Warp allocates itself);
    None without nvidia-smi. The benchmark is the only process on the device."""
    try:
        out = subprocess.run(
            ["nvidia-smi", "--query-gpu=memory.used", "--format=csv,noheader,nounits", "-i", "0"],
            capture_output=True,
            text=True,
            timeout=30,
            check=True,
        ).stdout
        return round(float(out.split()[0]) / 1024, 2)
    except (OSError, subprocess.SubprocessError, ValueError, IndexError):
        return None


def timed_steps_per_s(rollout, state, env_steps: int) -> float:
    """Env steps/s of the jitted ``rollout(state, key)`` of ``env_steps`` env steps: a first call compiles
    it and warms the state, the second is timed."""
    state = rollout(state, jax.random.PRNGKey(1))
    jax.block_until_ready(state)
    t = time.perf_counter()
    jax.block_until_ready(rollout(state, jax.random.PRNGKey(2)))
    return env_steps / (time.perf_counter() - t)


def env_only(env, num_envs: int, iterations: int = 5) -> float:
    wrapped = AdaptiveStartWrapper(env)
    state = jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(0), num_envs))

    @jax.jit
    def rollout(state, key):
        def iteration(s, k):
            s = wrapped.begin_iteration(s)

            def body(s, k):
                a = jax.random.uniform(k, (num_envs, env.action_size), minval=-1, maxval=1)
                return wrapped.step(s, a), ()

            return jax.lax.scan(body, s, jax.random.split(k, UNROLL))[0], ()

        return jax.lax.scan(iteration, state, jax.random.split(key, iterations))[0]

    return timed_steps_per_s(rollout, state, num_envs * UNROLL * iterations)


def physics_alone(env, num_envs: int, iterations: int = 5) -> float:
    """Env steps/s of the physics of ``env`` alone (``advance_physics``: the substeps of a control step,
    no rewards, observations or resets) over the same batch and steps as ``env_only``. Without resets
    the robots fall and lie on the ground, so it is the physics' cost, not the env's."""
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), num_envs))
    advance = jax.vmap(env.advance_physics)

    @jax.jit
    def rollout(state, key):
        def body(s, k):
            a = jax.random.uniform(k, (num_envs, env.action_size), minval=-1, maxval=1)
            return s.replace(pipeline_state=advance(s, a)), ()

        return jax.lax.scan(body, state, jax.random.split(key, UNROLL * iterations))[0]

    return timed_steps_per_s(rollout, state, num_envs * UNROLL * iterations)


def ppo_breakdown(task: Path, overrides: dict, num_envs: int, iterations: int = 5) -> dict:
    """Seconds per PPO iteration of the rollout alone, the update alone and the whole iteration (the
    learner's own jitted ``iterate``), each compiled and warmed first, then timed over ``iterations``."""
    cfg = load_run_config(task, merge(overrides, {"ppo": {"num_envs": num_envs}}))
    env = make_env(cfg.task, cfg.env, num_worlds=num_envs)
    learner = Learner(AdaptiveStartWrapper(env), cfg.ppo, 1)
    state = learner.init(0)
    env_state = learner.reset(jax.random.split(jax.random.PRNGKey(0), num_envs))
    rollout, update = jax.jit(learner.rollout), jax.jit(learner.update)
    env_state, data = jax.block_until_ready(rollout(state, env_state))
    state, _ = jax.block_until_ready(update(state, data))
    rollout_s = update_s = 0.0
    for _ in range(iterations):
        t = time.perf_counter()
        env_state, data = jax.block_until_ready(rollout(state, env_state))
        rollout_s += time.perf_counter() - t
        t = time.perf_counter()
        state, _ = jax.block_until_ready(update(state, data))
        update_s += time.perf_counter() - t
    del data
    state, env_state, _ = jax.block_until_ready(learner.iterate(state, env_state))  # compile, warm
    t = time.perf_counter()
    for _ in range(iterations):
        state, env_state, out = learner.iterate(state, env_state)
        jax.block_until_ready(out)  # as train() does after each iteration
    iteration_s = (time.perf_counter() - t) / iterations
    return {
        "rollout_s": rollout_s / iterations,
        "update_s": update_s / iterations,
        "iteration_s": iteration_s,
        "env_steps_per_iteration": cfg.ppo.env_steps_per_iteration,
    }


def full_ppo(task: Path, overrides: dict, num_envs: int, steps: int) -> float:
    ppo = {"num_timesteps": steps, "num_envs": num_envs, "num_evals": 3, "eval_envs": 64}
    cfg = load_run_config(task, merge(overrides, {"ppo": ppo}))
    with tempfile.TemporaryDirectory() as d:
        train(cfg, Path(d), progress=False)
        rows = read_metrics(Path(d))
    return max(float(r["interval_steps_per_s"]) for r in rows)


def write_results(path: Path, device: str, rows: list[dict]) -> None:
    """``path`` (JSON: device, rows) and ``path`` with suffix .md (one table), rewritten after each figure
    so that a run cut short keeps what it measured. Peak memory is the process's peak so far."""
    from egohtr_rl.atomic import atomic_open, write_json

    write_json(path, {"device": device, "rows": rows})
    lines = [
        f"Device: {device}",
        "",
        "| measured | task | variant | envs | env steps/s | JAX peak so far (GiB) | device memory (GiB) |",
        "|---|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {r['kind']} | {r['task']} | {r['variant']} | {r['envs']} | {r['env_steps_per_s']:,.0f} | "
        f"{r['peak_memory_gib']:.1f} | {r.get('device_memory_gib')} |"
        for r in rows
    ]
    with atomic_open(path.with_suffix(".md"), "w") as f:
        f.write("\n".join(lines) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--tasks", nargs="+", choices=list(TASKS), default=list(TASKS), help="flat ground and/or the demo terrain"
    )
    parser.add_argument(
        "--envs", type=int, nargs="*", default=[1024, 4096, 8192, 16384], help="env-only batch sizes (none: skip)"
    )
    parser.add_argument("--ppo-envs", type=int, nargs="+", default=[8192], help="full-PPO batch sizes")
    parser.add_argument("--ppo-steps", type=int, default=20_000_000)
    parser.add_argument(
        "--ppo-iterations",
        type=int,
        default=None,
        help="full PPO: this many iterations between the two timed evaluations at each batch size "
        "(instead of --ppo-steps for every size)",
    )
    parser.add_argument(
        "--breakdown", action="store_true", help="also time the rollout and the update of one PPO iteration apart"
    )
    parser.add_argument("--skip-ppo", action="store_true")
    parser.add_argument(
        "--physics-alone",
        action="store_true",
        help="also time the physics alone at each --envs size (what of the env step is physics)",
    )
    parser.add_argument(
        "--variants", nargs="+", choices=list(VARIANTS), default=["default"], help="env variants, each measured in turn"
    )
    parser.add_argument(
        "--ppo-variants",
        nargs="*",
        choices=list(VARIANTS),
        default=None,
        help="variants for full PPO (default: --variants)",
    )
    parser.add_argument(
        "--physics",
        nargs="+",
        choices=["jax", "warp"],
        default=["jax"],
        help="MJX implementations, each measured with every variant (warp: pip install -e .[warp])",
    )
    parser.add_argument(
        "--json",
        type=Path,
        default=None,
        help="also write every figure to this JSON file and a Markdown table beside it (.md)",
    )
    args = parser.parse_args()
    enable_jax_compilation_cache()  # a second device call loads the programs the first compiled
    for n in args.envs + args.ppo_envs:
        if n < 1:
            parser.error(f"env counts must be >= 1, got {n}")
    dev = jax.devices()[0]
    device = f"{dev.device_kind} ({dev.platform}), jax {jax.__version__}"
    print(f"device: {device}", flush=True)
    rows: list[dict] = []

    def record(kind: str, name: str, variant: str, n: int, sps: float, **extra) -> None:
        rows.append(
            {
                "kind": kind,
                "task": name,
                "variant": variant,
                "envs": n,
                "env_steps_per_s": round(sps, 1),
                "peak_memory_gib": round(peak_memory_gb(), 2),
                "device_memory_gib": device_memory_gib(),
            }
            | {k: round(v, 4) if isinstance(v, float) else v for k, v in extra.items()}
        )
        shares = "".join(f" {k} {v:.3f}" for k, v in extra.items() if k.endswith("_s"))
        print(
            f"{kind:9s} {name:5s} {variant:18s} {n:6d} envs: {sps:12,.0f} env steps/s  (JAX peak "
            f"{peak_memory_gb():.1f} GiB, device {rows[-1]['device_memory_gib']} GiB){shares}",
            flush=True,
        )
        if args.json is not None:
            write_results(args.json, device, rows)

    ppo_variants = args.variants if args.ppo_variants is None else args.ppo_variants

    def overrides(variant: str, physics: str) -> dict:
        return merge(VARIANTS[variant], {"env": {"physics": physics}})

    def label(variant: str, physics: str) -> str:
        return f"{variant} ({physics})"

    for name in args.tasks:
        task = TASKS[name]
        for physics in args.physics:
            for variant in args.variants:
                if not args.envs:
                    break
                with PATCHES.get(variant, contextlib.nullcontext)():
                    cfg = load_run_config(task, overrides(variant, physics))
                    env = make_env(cfg.task, cfg.env, num_worlds=max(args.envs))
                    for n in args.envs:
                        record("env-only", name, label(variant, physics), n, env_only(env, n))
                        if args.physics_alone:
                            record("physics", name, label(variant, physics), n, physics_alone(env, n))
            if args.skip_ppo:
                continue
            for variant in ppo_variants:
                with PATCHES.get(variant, contextlib.nullcontext)():
                    for n in args.ppo_envs:
                        steps = args.ppo_steps if args.ppo_iterations is None else 2 * args.ppo_iterations * n * UNROLL
                        sps = full_ppo(task, overrides(variant, physics), n, steps)
                        record("full PPO", name, label(variant, physics), n, sps)
                        if args.breakdown:
                            b = ppo_breakdown(task, overrides(variant, physics), n)
                            sps = b["env_steps_per_iteration"] / b["iteration_s"]
                            parts = {k: b[k] for k in ("rollout_s", "update_s", "iteration_s")}
                            record("PPO parts", name, label(variant, physics), n, sps, **parts)


if __name__ == "__main__":
    main()
