"""One queued run in its own process: noisy reference (if any), training under the spec's step goal
and wall-clock budget, and for a noisy run an evaluation on the clean clip."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

from egohtr_rl.atomic import write_json
from egohtr_rl.cache import enable_jax_compilation_cache
from egohtr_rl.quiet import quiet_third_party
from egohtr_rl.runner.spec import RunSpec, read_spec


def noise_seed(spec: RunSpec) -> int:
    """The seed of a run's noisy reference (apart from the PPO seeds)."""
    return 1000 + spec.seed


def run_spec(run_dir: Path, spec: RunSpec) -> Path:
    # lazy: JAX and the stacks above it only once main() has configured the compilation cache
    import jax

    from egohtr_rl.envs.setup import make_env
    from egohtr_rl.motion.noise import noisy_reference
    from egohtr_rl.motion.reference import load_reference
    from egohtr_rl.motion.robot_io import write_npz
    from egohtr_rl.train.checkpoint import latest_checkpoint, load_checkpoint
    from egohtr_rl.train.config import load_run_config
    from egohtr_rl.train.evaluate import make_eval_fn
    from egohtr_rl.train.evaluate_run import make_inference
    from egohtr_rl.train.presets import merge
    from egohtr_rl.train.run import train

    ppo = {"seed": spec.seed} | ({} if spec.num_timesteps is None else {"num_timesteps": spec.num_timesteps})
    cfg = load_run_config(spec.task, merge(spec.overrides, {"ppo": ppo}))
    clean_task = cfg.task
    reference_noise = None
    if spec.noise_sigma_m > 0:
        noisy_path = run_dir / "reference_noisy.npz"
        clean_motion = load_reference(clean_task.reference, clean_task.terrain_mesh)
        if not noisy_path.is_file():
            motion = noisy_reference(clean_motion, spec.noise_sigma_m, spec.noise_kind, spec.noise_corr_time_s, seed=noise_seed(spec))
            write_npz(noisy_path, motion)
        # Only the reference is noisy: terrain crop and contact pairs come from the clean clip.
        noisy_task = dataclasses.replace(clean_task, reference=noisy_path, world_reference=clean_task.reference)
        cfg = dataclasses.replace(cfg, task=noisy_task)
        reference_noise = {
            "sigma_m": spec.noise_sigma_m, "kind": spec.noise_kind, "corr_time_s": spec.noise_corr_time_s, "seed": noise_seed(spec),
            "clean_reference": str(clean_task.reference),
        }  # fmt: skip
    final = train(cfg, run_dir, progress=False, time_budget_s=spec.time_budget_s, reference_noise=reference_noise)
    if spec.noise_sigma_m > 0:  # does the policy still do the real motion on the real terrain?
        clean_cfg = dataclasses.replace(cfg, task=clean_task)
        env = make_env(clean_task, cfg.env)
        params = load_checkpoint(latest_checkpoint(run_dir))["params"]
        result = jax.device_get(make_eval_fn(env, make_inference(clean_cfg, env), cfg.ppo.eval_envs)(params, jax.random.PRNGKey(7)))
        final["success_rate_clean"] = float(result["success_rate"])
    else:
        final["success_rate_clean"] = final.get("success_rate")
    written = json.loads((run_dir / "eval.json").read_text()) if (run_dir / "eval.json").is_file() else {}
    write_json(run_dir / "eval.json", {**written, **final})  # keeps the per-bin table train wrote
    return run_dir


def main() -> int:

    enable_jax_compilation_cache()
    quiet_third_party()
    run_dir = Path(sys.argv[1])
    run_spec(run_dir, read_spec(run_dir))
    return 0


if __name__ == "__main__":
    sys.exit(main())
