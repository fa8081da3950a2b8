"""One queued run in its own process: training under the spec's step goal and wall-clock budget and,
for a run on a substitute clip (``RunSpec.reference``), an evaluation of the final policy on the
task's own clip."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

from egohtr_rl.atomic import write_json
from egohtr_rl.cache import enable_jax_compilation_cache
from egohtr_rl.errors import InputError
from egohtr_rl.quiet import quiet_third_party
from egohtr_rl.runner.process import EXIT_INPUT_ERROR, die_with_parent, node_name
from egohtr_rl.runner.spec import RunSpec, read_spec

# Key of the evaluation of a substituted run's final policy on the task's own clip.
TASK_REFERENCE_EVAL_SEED = 7


def run_spec(run_dir: Path, spec: RunSpec) -> Path:
    # lazy: JAX and the stacks above it only once main() has configured the compilation cache
    import jax

    from egohtr_rl.envs.setup import make_env
    from egohtr_rl.train.checkpoint import latest_checkpoint, load_checkpoint
    from egohtr_rl.train.config import load_run_config
    from egohtr_rl.train.evaluate import make_eval_fn
    from egohtr_rl.train.evaluate_run import make_inference
    from egohtr_rl.train.presets import merge
    from egohtr_rl.train.run import train

    ppo = {"seed": spec.seed} | ({} if spec.num_timesteps is None else {"num_timesteps": spec.num_timesteps})
    cfg = load_run_config(spec.task, merge(spec.overrides, {"ppo": ppo}))
    task = cfg.task
    if spec.reference is not None:
        # Only the reference is substituted: terrain crop and contact pairs come from the task's clip.
        cfg = dataclasses.replace(
            cfg, task=dataclasses.replace(task, reference=Path(spec.reference), world_reference=task.reference)
        )
    final = train(
        cfg,
        run_dir,
        progress=False,
        time_budget_s=spec.time_budget_s,
        reference_origin=spec.reference_origin or None,
        init_from=None if spec.init_from is None else Path(spec.init_from),
    )
    if spec.reference is not None:  # does the policy still do the task's own motion on its terrain?
        task_cfg = dataclasses.replace(cfg, task=task)
        env = make_env(task, cfg.env, num_worlds=cfg.ppo.eval_envs)
        params = load_checkpoint(latest_checkpoint(run_dir))["params"]
        eval_fn = make_eval_fn(env, make_inference(task_cfg, env), cfg.ppo.eval_envs)
        result = jax.device_get(eval_fn(params, jax.random.PRNGKey(TASK_REFERENCE_EVAL_SEED)))
        final["success_rate_task_reference"] = float(result["success_rate"])
    else:
        final["success_rate_task_reference"] = final.get("success_rate")
    final["node"] = node_name()  # which machine trained it (a Ray node's name, else this host's)
    written = json.loads((run_dir / "eval.json").read_text()) if (run_dir / "eval.json").is_file() else {}
    write_json(run_dir / "eval.json", {**written, **final})  # keeps the per-bin table train wrote
    return run_dir


def main() -> int:
    die_with_parent()  # a killed queue or Ray worker takes its run with it
    enable_jax_compilation_cache()
    quiet_third_party(filter_native_stderr=True)  # log.txt without the XLA false alarms
    run_dir = Path(sys.argv[1])
    try:
        run_spec(run_dir, read_spec(run_dir))
    except InputError as err:  # the queue reports this line and does not retry the run
        print(f"egohtr-rl train: error: {err}", file=sys.stderr, flush=True)
        return EXIT_INPUT_ERROR
    return 0


if __name__ == "__main__":
    sys.exit(main())
