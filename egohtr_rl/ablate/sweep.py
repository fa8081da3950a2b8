"""Sweeps of training runs: resumable, spread over local devices (one run per device), or over Ray.

A run is a (arm, seed) pair with its own run directory under the sweep's output. A run whose
``eval.json`` exists and reached the configured step count is never retrained; a killed run resumes
from its checkpoint. Each run is a subprocess of ``egohtr-rl ablate run-one`` pinned to one device
(``CUDA_VISIBLE_DEVICES``), so runs never share GPU memory unless ``--runs-per-device`` asks for it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from tqdm import tqdm


@dataclass(frozen=True)
class RunSpec:
    """One training run of a sweep."""

    arm: str  # e.g. "sigma=0.05" or "contact=on"
    seed: int
    task: str  # task file
    overrides: dict = field(default_factory=dict)  # egohtr-rl train --set style, nested
    noise_sigma_m: float = 0.0
    noise_kind: str = "iid"
    noise_corr_time_s: float = 1.0

    @property
    def name(self) -> str:
        return f"{self.arm.replace('=', '_')}__seed{self.seed}"


def is_finished(run_dir: Path, num_timesteps: int) -> bool:
    path = run_dir / "eval.json"
    if not path.is_file():
        return False
    try:
        return int(json.loads(path.read_text()).get("env_steps", -1)) >= num_timesteps
    except (ValueError, json.JSONDecodeError):
        return False


def local_devices() -> list[str]:
    """Device ids to pin runs to: the visible GPUs, else one CPU slot."""
    visible = os.environ.get("CUDA_VISIBLE_DEVICES")
    if visible:
        return [d for d in visible.split(",") if d.strip()]
    try:
        out = subprocess.run(["nvidia-smi", "--query-gpu=index", "--format=csv,noheader"], capture_output=True, text=True, timeout=20)
        ids = [line.strip() for line in out.stdout.splitlines() if line.strip()]
        if out.returncode == 0 and ids:
            return ids
    except (OSError, subprocess.TimeoutExpired):
        pass
    return ["cpu"]


def assign(runs: list[RunSpec], devices: list[str], runs_per_device: int = 1) -> list[list[RunSpec]]:
    """Round-robin queues: queue i runs on slot i (device i // runs_per_device)."""
    slots = len(devices) * runs_per_device
    queues: list[list[RunSpec]] = [[] for _ in range(slots)]
    for i, run in enumerate(runs):
        queues[i % slots].append(run)
    return queues


def run_local(runs: list[RunSpec], out_dir: Path, num_timesteps: int, runs_per_device: int = 1, devices: list[str] | None = None) -> list[Path]:
    """Run every unfinished run as a subprocess, ``runs_per_device`` at a time per device."""
    devices = devices or local_devices()
    todo = [r for r in runs if not is_finished(out_dir / r.name, num_timesteps)]
    skipped = len(runs) - len(todo)
    queues = assign(todo, devices, runs_per_device)
    procs: dict[int, tuple[subprocess.Popen, RunSpec]] = {}
    bar = tqdm(total=len(runs), initial=skipped, desc="sweep", unit="run", disable=None)
    failures = []
    while any(queues) or procs:
        for slot, queue in enumerate(queues):
            if slot not in procs and queue:
                spec = queue.pop(0)
                procs[slot] = (_spawn(spec, out_dir, num_timesteps, devices[slot // runs_per_device], runs_per_device), spec)
        time.sleep(0.5)
        for slot in list(procs):
            proc, spec = procs[slot]
            if proc.poll() is not None:
                del procs[slot]
                bar.update(1)
                if proc.returncode != 0:
                    failures.append(f"{spec.name} (exit {proc.returncode}, see {out_dir / spec.name / 'log.txt'})")
    bar.close()
    if failures:
        raise RuntimeError("runs failed: " + "; ".join(failures))
    return [out_dir / r.name for r in runs]


def child_env(env: dict, device: str, runs_per_device: int = 1) -> dict:
    """The environment of a run pinned to ``device``; packed runs split its memory instead of each taking 75 %."""
    env = dict(env)
    if device != "cpu":
        env["CUDA_VISIBLE_DEVICES"] = device
        if runs_per_device > 1:
            env.setdefault("XLA_PYTHON_CLIENT_MEM_FRACTION", f"{0.9 / runs_per_device:.3f}")
    return env


def _spawn(spec: RunSpec, out_dir: Path, num_timesteps: int, device: str, runs_per_device: int = 1) -> subprocess.Popen:
    run_dir = out_dir / spec.name
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "spec.json").write_text(json.dumps(asdict(spec), indent=1))
    env = child_env(dict(os.environ), device, runs_per_device)
    cmd = [sys.executable, "-m", "egohtr_rl.ablate.run_one", str(run_dir), str(num_timesteps)]
    log = open(run_dir / "log.txt", "a")
    return subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT)


def run_ray(runs: list[RunSpec], out_dir: Path, num_timesteps: int, address: str) -> list[Path]:
    """One Ray task (1 GPU) per unfinished run; the run directories live on a shared file system."""
    try:
        import ray
    except ImportError:
        from egohtr_rl.errors import InputError

        raise InputError(None, "--ray-address", "Ray is not installed: pip install 'egohtr-rl[ray]'") from None
    ray.init(address=address)
    from egohtr_rl.ablate.run_one import run_spec

    remote = ray.remote(num_gpus=1)(lambda d, n, s: str(run_spec(Path(d), n, RunSpec(**s))))
    todo = [r for r in runs if not is_finished(out_dir / r.name, num_timesteps)]
    ray.get([remote.remote(str(out_dir / r.name), num_timesteps, asdict(r)) for r in todo])
    return [out_dir / r.name for r in runs]
