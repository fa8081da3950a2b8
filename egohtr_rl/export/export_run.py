"""``egohtr-rl export RUN --out policy.onnx``: the run's latest checkpoint as a self-describing ONNX file,
checked at export (parity with the JAX policy, onnxruntime latency) and summarised in policy.onnx.json."""

from __future__ import annotations

import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import onnxruntime as ort

from egohtr_rl import __version__
from egohtr_rl.atomic import atomic_paths
from egohtr_rl.envs.setup import make_env
from egohtr_rl.envs.wrappers import AdaptiveStartWrapper
from egohtr_rl.export.onnx_policy import REFERENCE_OUTPUTS, build_model, weights_from_brax
from egohtr_rl.export.sim2sim import play
from egohtr_rl.project import recorded_path
from egohtr_rl.robot import g1
from egohtr_rl.train.config import file_sha256
from egohtr_rl.train.evaluate_run import load_run, make_inference

PARITY_SAMPLES = 1000
PARITY_TOLERANCE = 1e-5


def _csv(values) -> str:
    return ",".join(f"{v:.6g}" if isinstance(v, (float, np.floating)) else str(v) for v in values)


def portable_name(path) -> str:
    """A file as a policy file names it: relative to the project root when inside it, else its file name."""
    recorded = recorded_path(path)
    return Path(path).name if Path(recorded).is_absolute() else recorded


def metadata(cfg, env) -> dict[str, str]:
    gains = g1.gains(env.mj_model)
    meta = {
        "joint_names": _csv(env.joint_names),
        "joint_names_sdk_order": _csv(g1.SDK_JOINT_ORDER),
        "joint_stiffness": _csv(gains.stiffness),
        "joint_damping": _csv(gains.damping),
        "default_joint_pos": _csv(np.asarray(env.default_joint_pos)),
        "action_scale": _csv(np.asarray(env.action_scale)),
        "anchor_body_name": g1.ANCHOR_BODY,
        "body_names": _csv(g1.TRACKED_BODIES),
        "observation_names": _csv(f"{n}:{s}" for n, s in env.observation_names()),
        "command_frames": str(cfg.env.command_frames),
        "control_dt": f"{env.dt_s:g}",
        "task": cfg.task.name,
        # what `play` and `view` use without --task: relative to the project root (or a file name), never a
        # path of the exporting machine; the hashes say which bytes they were
        "task_file": portable_name(cfg.task.path),
        "task_file_sha256": file_sha256(cfg.task.path),
        "motion": portable_name(cfg.task.reference),
        "motion_sha256": file_sha256(cfg.task.reference),
        "motion_frames": str(env.ref.num_frames),
        "package": f"egohtr-rl {__version__}",
    }
    if cfg.env.height_scan:
        meta["height_scan_size_m"] = _csv(env.scan.size_m)
        meta["height_scan_spacing_m"] = f"{env.scan.spacing_m:g}"
        meta["height_scan"] = (
            f"grid {env.scan.size_m[0]:g}x{env.scan.size_m[1]:g} m at {env.scan.spacing_m:g} m, {env.scan.num_points} "
            "points, "
            "yaw-aligned at the pelvis (x forward, y left), x-major order, value = pelvis z - terrain height"
        )
    return meta


def record_observations(env, make_policy, params, n: int, seed: int = 0) -> np.ndarray:
    """``n`` actor observations from JAX rollouts of the policy (batched, from adaptive starts)."""

    wrapped = AdaptiveStartWrapper(env)
    num_envs = 16
    steps = -(-n // num_envs)
    policy = make_policy(params, deterministic=True)

    @jax.jit
    def rollout(key):
        state = wrapped.reset(jax.random.split(key, num_envs))

        def body(s, k):
            action, _ = policy(s.obs, k)
            return wrapped.step(s, action), s.obs["state"]

        return jax.lax.scan(body, state, jax.random.split(key, steps))[1]

    return np.asarray(rollout(jax.random.PRNGKey(seed))).reshape(-1, env.observation_size["state"][0])[:n]


def export_run(
    run_dir: Path, out_path: Path, dynamic_batch: bool = False, allow_changed_reference: bool = False
) -> dict:
    """Writes ``out_path`` and ``out_path.json`` together, after the checks ran on the file's bytes."""
    with atomic_paths(out_path, Path(str(out_path) + ".json")) as (onnx_tmp, report_tmp):
        report = _export_checked(run_dir, out_path, onnx_tmp, dynamic_batch, allow_changed_reference)
        report_tmp.write_text(json.dumps(report, indent=2) + "\n")
    return report


def _export_checked(
    run_dir: Path, out_path: Path, onnx_tmp: Path, dynamic_batch: bool, allow_changed_reference: bool
) -> dict:
    """The ONNX file at ``onnx_tmp``, then its checks (parity, latency, sim-to-sim); the report."""
    cfg, ckpt = load_run(run_dir, allow_changed_reference)
    env = make_env(cfg.task, cfg.env)
    params = ckpt["params"]
    weights = weights_from_brax(params)
    ref = env.ref
    reference = {name: np.asarray(getattr(ref, name)) for name in REFERENCE_OUTPUTS}
    model = build_model(weights, reference, metadata(cfg, env), dynamic_batch)
    onnx_tmp.write_bytes(model.SerializeToString())
    session = ort.InferenceSession(str(onnx_tmp), providers=["CPUExecutionProvider"])
    make_policy = make_inference(cfg, env)
    obs = record_observations(env, make_policy, params, PARITY_SAMPLES)
    policy = jax.jit(make_policy(params, deterministic=True))
    jax_actions = np.asarray(
        policy(
            {
                "state": jnp.asarray(obs),
                "privileged_state": jnp.zeros((len(obs), env.observation_size["privileged_state"][0])),
            },
            jax.random.PRNGKey(0),
        )[0]
    )
    onnx_actions = np.concatenate(
        [
            session.run(["actions"], {"obs": o[None].astype(np.float32), "time_step": np.array([[i]], np.float32)})[0]
            for i, o in enumerate(obs)
        ]
    )
    parity = float(np.abs(onnx_actions - jax_actions).max())
    latency = []
    feed = {"obs": obs[:1].astype(np.float32), "time_step": np.zeros((1, 1), np.float32)}
    for _ in range(50):
        session.run(None, feed)
    for _ in range(1000):
        t = time.perf_counter()
        session.run(None, feed)
        latency.append(time.perf_counter() - t)

    sim = play(onnx_tmp, Path(cfg.task.path))
    report = {
        "onnx": str(out_path),
        "sim2sim_success": sim["success"],
        "sim2sim_body_error_mm": sim["body_error_mm"],
        "sim2sim_frames": f"{sim['frames']}/{sim['of']}",
        "checkpoint_step": int(ckpt["step"]),
        "observation_size": int(obs.shape[1]),
        "parity_max_abs": parity,
        "parity_samples": len(obs),
        "parity_ok": parity <= PARITY_TOLERANCE,
        "latency_ms_median": float(np.median(latency) * 1e3),
        "latency_ms_p99": float(np.percentile(latency, 99) * 1e3),
        "opset": model.opset_import[0].version,
    }
    return report
