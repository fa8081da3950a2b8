#!/usr/bin/env python3
"""Training on a CPU: MuJoCo's C physics (``env.physics = "native"``) against MJX on the same CPU, in
one run, and where a native PPO iteration's time goes. Prints the CPU and every figure; with --json,
writes JSON and a Markdown table beside it (rewritten after each figure).

Measured, each at every thread count of --threads (``env.native_threads``):
- physics alone: ``mujoco.rollout.Rollout(nthread=T)`` (the C library's own batch stepper, which
  zeroes the warmstart) against the env's ``NativeSim`` stepped from the host (NumPy in, NumPy out),
  the same model, starts, joint targets and substeps;
- the same ``NativeSim`` inside a jitted scan (one ``jax.pure_callback`` per control step: the
  host<->JAX crossing), and the whole env step both ways: that scan of ``vmap(env.step)``, and the
  host loop alternative (jitted ``physics_inputs``, the C physics on the host, jitted ``after_physics``);
- env only: the training wrapper (adaptive starts, reset pool) in PPO-sized unrolls, random actions;
- full PPO: ``Learner.iterate`` (collection and update) with the CPU preset's networks and minibatches,
  native at each of --envs and MJX (--mjx-physics) at each of --mjx-envs; and the native iteration
  split into physics, crossing, env terms (observations, rewards, resets), policy inference and update.
"""

from __future__ import annotations

import argparse
import platform
import time
from dataclasses import replace
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from brax.training import acting
from mujoco import rollout

from egohtr_rl.cache import enable_jax_compilation_cache
from egohtr_rl.envs.native import INPUT_FIELDS, usable_cores
from egohtr_rl.envs.setup import build_parts
from egohtr_rl.envs.tracking import TrackingEnv
from egohtr_rl.envs.wrappers import AdaptiveStartWrapper
from egohtr_rl.train.config import load_run_config
from egohtr_rl.train.learner import EXTRA_FIELDS, Learner
from egohtr_rl.train.presets import CPU, merge

REPO = Path(__file__).resolve().parent.parent
TASKS = {"flat": REPO / "tasks/flat_cmu_01_01.toml", "demo": REPO / "tasks/climb_box_up.toml"}


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return f"{line.split(':', 1)[1].strip()}, {usable_cores()} cores usable"
    except OSError:
        pass
    return f"{platform.processor() or platform.machine()}, {usable_cores()} cores usable"


def best_of(fn, repeats: int = 3) -> float:
    """The fastest of ``repeats`` timed calls (s): the figure least disturbed by other work."""
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t)
    return min(times)


class Bench:
    def __init__(self, task: str, json_path: Path | None):
        self.cfg = load_run_config(TASKS[task], {"env": {"physics": "native"}})
        self.parts = build_parts(self.cfg.task)
        self.task = task
        self.json_path = json_path
        self.rows: list[dict] = []
        self.device = cpu_name()
        print(f"CPU: {self.device}; jax {jax.__version__} ({jax.default_backend()}), mujoco {mujoco.__version__}")

    def env(self, physics: str, threads: int = 1, num_worlds: int = 1, **changes) -> TrackingEnv:
        """``num_worlds``: the batch it steps (Warp sizes its contact buffers for all of them)."""
        cfg = replace(self.cfg.env, physics=physics, native_threads=threads, **changes)
        p = self.parts
        return TrackingEnv(p.model, p.motion, p.heightmap, p.valid_start, cfg, num_worlds=num_worlds)

    def record(self, kind: str, physics: str, envs: int, threads: int | None, sps: float, note: str = "") -> None:
        row = {
            "kind": kind,
            "task": self.task,
            "physics": physics,
            "envs": envs,
            "threads": threads,
            "env_steps_per_s": round(sps, 1),
            "note": note,
        }
        self.rows.append(row)
        t = "-" if threads is None else threads
        print(f"{kind:34s} {physics:6s} {envs:5d} envs {t!s:>2} thr: {sps:10,.0f} env steps/s  {note}", flush=True)
        if self.json_path is not None:
            write_results(self.json_path, self.device, self.task, self.rows)

    # ------------------------------------------------------------------ physics alone

    def starts(self, env: TrackingEnv, n: int):
        """``n`` reference states (frames spread over the clip) as the env resets them, noise-free."""
        frames = jnp.asarray(np.linspace(0, env.ref.num_frames - 2, n).astype(int))
        reset = jax.jit(jax.vmap(lambda k, f: env.reset_at(k, f, noise_scale=0.0)))
        state = reset(jax.random.split(jax.random.PRNGKey(0), n), frames)
        target = np.asarray(env.ref.joint_pos)[np.asarray(frames)]
        return state, target

    def physics_alone(self, n: int, threads: int, control_steps: int = 20) -> None:
        env = self.env("native", threads)
        state, target = self.starts(env, n)
        data = jax.device_get(state.pipeline_state)
        model = env.mj_model
        sub = env.substeps
        # MuJoCo's rollout: full physics state in, the same targets every substep
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        scratch = mujoco.MjData(model)
        initial = np.zeros((n, mujoco.mj_stateSize(model, spec)))
        for i in range(n):
            scratch.qpos[:], scratch.qvel[:] = data.qpos[i], data.qvel[i]
            mujoco.mj_getState(model, scratch, initial[i], spec)
        control = np.repeat(target[:, None, :], sub * control_steps, axis=1)
        datas = [mujoco.MjData(model) for _ in range(threads)]
        with rollout.Rollout(nthread=threads) as r:
            raw = best_of(lambda: r.rollout([model] * n, datas, initial, control))
        self.record("physics: mujoco.rollout", "native", n, threads, n * control_steps / raw)
        # the env's stepper from the host: the same state, kept from one control step to the next
        sim = env.mx
        inputs = [np.asarray(getattr(data, k)) for k in INPUT_FIELDS]
        ctrl = [target, np.ones_like(target), np.ones_like(target), np.ones((n, 1))]

        def host():
            d = None
            for _ in range(control_steps):
                d = sim._run(inputs, ctrl)
            return d.qpos

        host_s = best_of(host)
        self.record("physics: NativeSim from the host", "native", n, threads, n * control_steps / host_s)
        # the same inside a jitted scan: one pure_callback per control step

        @jax.jit
        def scanned(d, tgt):
            ones = jnp.ones_like(tgt)
            step = lambda d, _: (sim.step(d, tgt, ones, ones, jnp.ones((n,))), ())  # noqa: E731
            return jax.lax.scan(step, d, None, length=control_steps)[0].qpos

        d0 = state.pipeline_state
        tgt = jnp.asarray(target, jnp.float32)
        jax.block_until_ready(scanned(d0, tgt))
        cb_s = best_of(lambda: scanned(d0, tgt))
        self.record("physics: NativeSim in a jitted scan", "native", n, threads, n * control_steps / cb_s)
        self.timings[(n, threads)] = {
            "physics_s_per_step": host_s / control_steps,
            "callback_s_per_step": cb_s / control_steps,
        }

    # ------------------------------------------------------------------ the env step, callback vs host loop

    def env_step_two_ways(self, n: int, threads: int, control_steps: int = 20) -> None:
        env = self.env("native", threads)
        state, _ = self.starts(env, n)
        actions = 0.3 * jax.random.normal(jax.random.PRNGKey(1), (control_steps, n, env.action_size))

        @jax.jit
        def scanned(s, acts):
            return jax.lax.scan(lambda s, a: (jax.vmap(env.step)(s, a), ()), s, acts)[0].reward

        jax.block_until_ready(scanned(state, actions))
        cb = best_of(lambda: scanned(state, actions))
        self.record("env.step: pure_callback in a scan", "native", n, threads, n * control_steps / cb)
        pre = jax.jit(jax.vmap(env.physics_inputs))
        post = jax.jit(jax.vmap(env.after_physics))
        sim = env.mx

        def host_loop():
            s = state
            ones = np.ones((n, env.action_size))
            for a in actions:
                data0, target = jax.device_get(pre(s, a))
                done = sim._run(
                    [np.asarray(getattr(data0, k)) for k in INPUT_FIELDS], [target, ones, ones, np.ones((n, 1))]
                )
                s = post(s, a, done)
            return s.reward

        jax.block_until_ready(host_loop())
        hl = best_of(host_loop)
        self.record("env.step: host loop, jitted halves", "native", n, threads, n * control_steps / hl)

    # ------------------------------------------------------------------ env only and full PPO

    def ppo_config(self, n: int):
        sizes = merge(CPU["ppo"], {"num_envs": n})
        sizes.pop("eval_envs"), sizes.pop("num_evals")
        return replace(self.cfg.ppo, **{k: tuple(v) if isinstance(v, list) else v for k, v in sizes.items()})

    def ppo(self, physics: str, n: int, threads: int, iterations: int, breakdown: bool) -> None:
        env = self.env(physics, threads, num_worlds=n)
        ppo = self.ppo_config(n)
        wrapped = AdaptiveStartWrapper(env)
        learner = Learner(wrapped, ppo, 1)
        state = learner.init(0)
        env_state = learner.reset(jax.random.split(jax.random.PRNGKey(0), n))
        state, env_state, out = learner.iterate(state, env_state)  # compiles
        jax.block_until_ready(out)
        t = time.perf_counter()
        for _ in range(iterations):
            state, env_state, out = learner.iterate(state, env_state)
            jax.block_until_ready(out)
        iteration_s = (time.perf_counter() - t) / iterations
        steps = ppo.env_steps_per_iteration
        self.record(
            "full PPO (collection + update)", physics, n, threads if physics == "native" else None, steps / iteration_s
        )
        if not breakdown:
            return

        def unroll_with(policy):
            def run(es, key):
                es = wrapped.begin_iteration(es)
                return acting.generate_unroll(wrapped, es, policy, key, ppo.unroll_length, extra_fields=EXTRA_FIELDS)[0]

            return jax.jit(run)

        zero = lambda obs, key: (jnp.zeros((n, env.action_size)), {})  # noqa: E731
        trained = learner._rollout_policy(learner.inference_params(state))
        unroll_env, unroll_policy = unroll_with(zero), unroll_with(trained)
        key = jax.random.PRNGKey(3)
        jax.block_until_ready(unroll_env(env_state, key).reward)
        jax.block_until_ready(unroll_policy(env_state, key).reward)
        env_s = best_of(lambda: unroll_env(env_state, key).reward)
        policy_s = best_of(lambda: unroll_policy(env_state, key).reward)
        self.record("env only (training wrapper)", physics, n, threads, steps / env_s)
        t = self.timings.get((n, threads))
        if t is None:
            return
        physics_s = t["physics_s_per_step"] * ppo.unroll_length
        crossing_s = max(t["callback_s_per_step"] - t["physics_s_per_step"], 0.0) * ppo.unroll_length
        parts = {
            "physics": physics_s,
            "host<->JAX crossing": crossing_s,
            "env terms, resets": max(env_s - physics_s - crossing_s, 0.0),
            "policy inference": max(policy_s - env_s, 0.0),
            "PPO update": max(iteration_s - policy_s, 0.0),
        }
        total = sum(parts.values())
        self.breakdown.append(
            {"envs": n, "threads": threads, "iteration_s": round(iteration_s, 3)}
            | {k: round(v, 4) for k, v in parts.items()}
        )
        print(
            "  where a native iteration's time goes: "
            + ", ".join(f"{k} {100 * v / total:.0f} %" for k, v in parts.items())
        )
        if self.json_path is not None:
            write_results(self.json_path, self.device, self.task, self.rows, self.breakdown)


def write_results(path: Path, device: str, task: str, rows: list[dict], breakdown: list[dict] | None = None) -> None:
    from egohtr_rl.atomic import atomic_open, write_json

    write_json(path, {"cpu": device, "task": task, "rows": rows, "native_iteration_breakdown": breakdown or []})
    lines = [f"CPU: {device}; task: {task}", "", "| measured | physics | envs | threads | env steps/s | note |"]
    lines += ["|---|---|---|---|---|---|"]
    lines += [
        f"| {r['kind']} | {r['physics']} | {r['envs']} | {'-' if r['threads'] is None else r['threads']} | "
        f"{r['env_steps_per_s']:,.0f} | {r['note']} |"
        for r in rows
    ]
    if breakdown:
        keys = [k for k in breakdown[0] if k not in ("envs", "threads", "iteration_s")]
        lines += ["", "Where a native PPO iteration's time goes (seconds per iteration):", ""]
        lines += ["| envs | threads | iteration (s) | " + " | ".join(keys) + " |", "|---" * (3 + len(keys)) + "|"]
        lines += [
            f"| {b['envs']} | {b['threads']} | {b['iteration_s']:.2f} | "
            + " | ".join(f"{b[k]:.2f} ({100 * b[k] / max(sum(b[j] for j in keys), 1e-9):.0f} %)" for k in keys)
            + " |"
            for b in breakdown
        ]
    with atomic_open(path.with_suffix(".md"), "w") as f:
        f.write("\n".join(lines) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", choices=list(TASKS), default="demo")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, usable_cores()])
    parser.add_argument("--envs", type=int, nargs="+", default=[64, 128, 256, 512], help="native env counts")
    parser.add_argument("--mjx-envs", type=int, nargs="*", default=[32, 64], help="MJX env counts (none: skip)")
    parser.add_argument("--mjx-physics", nargs="*", default=["jax"], choices=["jax", "warp"])
    parser.add_argument("--iterations", type=int, default=3, help="timed PPO iterations per figure")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    enable_jax_compilation_cache()
    for n in args.threads + args.envs + args.mjx_envs:
        if n < 1:
            parser.error(f"counts must be >= 1, got {n}")
    bench = Bench(args.task, args.json)
    bench.timings, bench.breakdown = {}, []
    for threads in args.threads:
        for n in args.envs:
            bench.physics_alone(n, threads)
        bench.env_step_two_ways(args.envs[0], threads)
        for n in args.envs:
            bench.ppo("native", n, threads, args.iterations, breakdown=True)
    for physics in args.mjx_physics:
        for n in args.mjx_envs:
            bench.ppo(physics, n, 1, max(1, args.iterations - 1), breakdown=False)


if __name__ == "__main__":
    main()
