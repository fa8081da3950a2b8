"""Ablations: noise statistics, Max SR / Conv, sweep resume and device assignment, a CPU smoke sweep."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from egohtr_rl.ablate.sweeps import (
    RootNoise,
    ablation_of,
    contact_reward_runs,
    noise_seed,
    root_noise_runs,
    sigma_of,
    write_noisy_references,
)
from egohtr_rl.motion.noise import drift_offsets, iid_offsets, noisy_reference
from egohtr_rl.runner.curves import first_reaching, summarize
from egohtr_rl.runner.process import child_env
from egohtr_rl.runner.queue import assign, run_local
from egohtr_rl.runner.results import RunResult, run_result
from egohtr_rl.runner.spec import RunSpec, is_finished
from tests.conftest import DEMO, REPO


def autocorr(x: np.ndarray, lag: int) -> float:
    x = x - x.mean()
    return float(np.dot(x[:-lag], x[lag:]) / np.dot(x, x))


def test_iid_noise_statistics():
    off = iid_offsets(200_000, 0.05, np.random.default_rng(0))
    np.testing.assert_allclose(off.mean(0), 0.0, atol=1e-3)
    np.testing.assert_allclose(off.std(0), 0.05, rtol=0.01)
    assert abs(autocorr(off[:, 0], 1)) < 0.01


def test_drift_noise_statistics():
    fps, tau = 50.0, 0.5
    off = drift_offsets(400_000, 0.1, tau, fps, np.random.default_rng(1))
    np.testing.assert_allclose(off.mean(0), 0.0, atol=0.01)
    np.testing.assert_allclose(off.std(0), 0.1, rtol=0.03)
    for lag in (1, 10, 25):
        assert autocorr(off[:, 1], lag) == pytest.approx(np.exp(-lag / (fps * tau)), abs=0.02)


def test_noisy_reference_moves_every_body_together():
    from egohtr_rl.g1motion.robot_io import read_npz

    m = read_npz(DEMO / "climb_box_up_g1.npz")
    n = noisy_reference(m, 0.05, "iid", seed=3)
    delta = n.body_pos_w - m.body_pos_w
    np.testing.assert_allclose(delta, np.broadcast_to(delta[:, :1], delta.shape), atol=1e-12)
    assert 0.03 < delta[:, 0].std() < 0.07
    np.testing.assert_array_equal(n.joint_pos, m.joint_pos)
    np.testing.assert_array_equal(n.body_lin_vel_w, m.body_lin_vel_w)  # a position error only, by default
    assert noisy_reference(m, 0.0) is m


def test_recomputed_velocities_carry_the_differenced_noise():
    """Central differences of i.i.d. offsets of std sigma have std sigma / (sqrt(2) dt) per axis."""
    from dataclasses import replace

    from egohtr_rl.g1motion.robot_io import read_npz

    m = read_npz(DEMO / "climb_box_up_g1.npz")
    still = replace(
        m, body_pos_w=np.zeros_like(m.body_pos_w), body_lin_vel_w=np.zeros_like(m.body_lin_vel_w)
    )  # a motionless clip: what the velocities hold is the noise alone
    n = noisy_reference(still, 0.025, "iid", seed=5, velocities="recompute")
    inner = n.body_lin_vel_w[1:-1, 0]  # np.gradient's one-sided ends aside
    np.testing.assert_allclose(inner.std(axis=0), 0.025 * m.fps / np.sqrt(2), rtol=0.15)
    np.testing.assert_allclose(n.body_lin_vel_w[5], (n.body_pos_w[6] - n.body_pos_w[4]) * m.fps / 2, atol=1e-12)
    with pytest.raises(ValueError, match="unknown velocity model 'smooth': expected one of clean, recompute"):
        noisy_reference(m, 0.025, velocities="smooth")


def test_noisy_reference_trains_in_the_clean_world(tmp_path):
    """Root noise moves the reference, not the world: same terrain crop, heightmap and contact pairs."""
    import dataclasses

    from egohtr_rl.envs.setup import build_parts
    from egohtr_rl.g1motion.robot_io import read_npz, write_npz
    from egohtr_rl.tasks import load_task

    task = load_task(REPO / "tasks" / "climb_box_up.toml")
    clean = read_npz(task.reference)
    noisy_path = tmp_path / "noisy.npz"
    write_npz(noisy_path, noisy_reference(clean, 0.2, "iid", seed=0))
    noisy_task = dataclasses.replace(task, reference=noisy_path)
    want, got = build_parts(task), build_parts(noisy_task, world_motion=clean)
    np.testing.assert_array_equal(got.heightmap.heights_m, want.heightmap.heights_m)
    assert [got.model.pair(i).name for i in range(got.model.npair)] == [
        want.model.pair(i).name for i in range(want.model.npair)
    ]
    np.testing.assert_allclose(got.motion.body_pos_w, read_npz(noisy_path).body_pos_w)


def fake_run(run_dir, steps, sr, final: dict | None = None):
    run_dir.mkdir(parents=True, exist_ok=True)
    rows = ["env_steps,wall_s,success_rate"] + [f"{s:.0f},{10.0 * i},{v}" for i, (s, v) in enumerate(zip(steps, sr))]
    (run_dir / "metrics.csv").write_text("\n".join(rows) + "\n")
    (run_dir / "eval.json").write_text(
        json.dumps({"success_rate": sr[-1], "env_steps": int(steps[-1]), "device": "cpu"} | (final or {}))
    )


def test_max_sr_and_conv_on_synthetic_curves(tmp_path):
    task = REPO / "tasks" / "climb_box_up.toml"
    steps = np.arange(1, 11) * 1e7
    sr = np.array([0.0, 0.1, 0.3, 0.6, 0.4, 0.7, 0.8, 0.9, 0.85, 0.9])
    fake_run(tmp_path / "a", steps, sr, {"success_rate_task_reference": 0.5})
    origin = {"sigma_m": 0.05, "kind": "iid", "corr_time_s": 1.0, "seed": 1000}
    row = run_result(tmp_path / "a", RunSpec("sigma=0.05", 0, str(task), reference="x.npz", reference_origin=origin))
    # Max SR: the curve's best; Conv, window of 3: means 0.13, 0.33, 0.43, 0.57 at index 5 (0.6, 0.4, 0.7)
    assert (row.best_success_rate, row.env_steps_to_best, row.wall_s_to_best) == (0.9, 8e7, 70.0)
    assert (row.env_steps_to_sr50, row.wall_s_to_sr50) == (6e7, 50.0)
    assert row.success_rate == 0.9 and row.success_rate_task_reference == 0.5 and sigma_of(row.reference_origin) == 0.05
    assert row.task == "climb_box_up" and row.terrain == "climb_boxes.obj" and row.run == "sigma_0.05__seed0"
    assert first_reaching(sr, window=1) == 3
    never = np.array([0.0, 0.2, 0.45, 0.3])
    fake_run(tmp_path / "b", steps[:4], never)
    row = run_result(tmp_path / "b", RunSpec("sigma=0", 0, str(task)))
    assert (
        row.env_steps_to_sr50 is None
        and row.success_rate_task_reference == 0.3
        and sigma_of(row.reference_origin) == 0.0
    )
    assert run_result(tmp_path / "never_ran", RunSpec("sigma=0", 0, str(task))) is None
    s = summarize([4e7, None, 6e7])
    assert s == {"mean": 5e7, "std": 1e7, "n": 2, "of": 3}
    assert summarize([None, None])["mean"] is None
    assert summarize([0.9, None]) == {"mean": 0.9, "std": None, "n": 1, "of": 2}  # one value: no spread


def test_sweeps_name_their_arms_and_make_each_noisy_clip_once(tmp_path):
    from egohtr_rl.g1motion.reference import load_reference
    from egohtr_rl.g1motion.robot_io import read_npz
    from egohtr_rl.tasks import load_task

    task = REPO / "tasks" / "flat_cmu_01_01.toml"
    runs = root_noise_runs(
        task, tmp_path, [0.0, 0.05], 2, RootNoise(0.0, "drift", 0.5, "recompute"), {"ppo": {"num_envs": 8}}, 100, None
    )
    assert [r.name for r in runs] == ["sigma_0__seed0", "sigma_0__seed1", "sigma_0.05__seed0", "sigma_0.05__seed1"]
    assert runs[0].reference is None and runs[0].reference_origin == {}
    assert runs[3].reference == str(tmp_path / "sigma_0.05__seed1" / "reference_noisy.npz")
    assert runs[3].reference_origin == {
        "sigma_m": 0.05,
        "kind": "drift",
        "corr_time_s": 0.5,
        "velocities": "recompute",
        "seed": noise_seed(1),
    }
    assert not any(tmp_path.iterdir())  # building the runs writes nothing
    write_noisy_references(runs[3:])  # only the runs about to train (the others are stored, say)
    assert not (tmp_path / "sigma_0.05__seed0").exists()
    clean = load_task(task)
    want = noisy_reference(
        load_reference(clean.reference, clean.terrain_mesh),
        0.05,
        "drift",
        0.5,
        seed=noise_seed(1),
        velocities="recompute",
    )
    written = read_npz(runs[3].reference)
    np.testing.assert_allclose(written.body_pos_w, want.body_pos_w, atol=1e-6)
    np.testing.assert_allclose(written.body_lin_vel_w, want.body_lin_vel_w, atol=1e-4)  # the run's velocity model
    before = Path(runs[3].reference).stat().st_mtime_ns
    write_noisy_references(runs)  # an existing clip is kept
    assert Path(runs[3].reference).stat().st_mtime_ns == before and Path(runs[2].reference).is_file()
    arms = contact_reward_runs(task, 1, {"env": {"rewards": {"body_pos": 2.0}}}, None, 60.0)
    assert [a.arm for a in arms] == ["pi0 tracking only", "pi1 + contact reward"]
    assert arms[0].overrides == {"env": {"rewards": {"body_pos": 2.0, "contact": 0.0}}} and arms[1].overrides == {
        "env": {"rewards": {"body_pos": 2.0}}
    }


def test_each_arm_names_its_ablation():
    """What benchmarks/ablate_gpu.sh reads from a carried run's spec.json to resume it in its own sweep."""
    noisy = root_noise_runs(Path("t.toml"), Path("out"), [0.0, 0.05], 1, RootNoise(0.0), {}, 10, None)
    contact = contact_reward_runs(Path("t.toml"), 1, {}, 10, None)
    assert {ablation_of(r.arm) for r in noisy} == {"root-noise"}
    assert {ablation_of(r.arm) for r in contact} == {"contact-reward"}
    with pytest.raises(ValueError, match="no ablation has an arm named 'atomic_flat_jumps'"):
        ablation_of("atomic_flat_jumps")  # a `train TASK...` queue's run


def test_assignment_one_run_per_device_with_eight_fake_devices():
    runs = [RunSpec(f"sigma={s}", seed, "t.toml") for s in (0, 0.05) for seed in range(8)]
    queues = assign(runs, [str(i) for i in range(8)])
    assert len(queues) == 8 and all(len(q) == 2 for q in queues)
    packed = assign(runs, ["0", "1"], runs_per_device=4)
    assert len(packed) == 8  # 4 slots on each of 2 devices


def test_child_env_pins_the_device_and_splits_memory_only_when_packed():
    alone = child_env({"PATH": "/bin"}, "3")
    assert alone == {"PATH": "/bin", "CUDA_VISIBLE_DEVICES": "3"}
    packed = child_env({}, "1", gpu_share=1 / 4)  # --runs-per-device 4, or --gpus-per-run 0.25 on a cluster
    assert packed["CUDA_VISIBLE_DEVICES"] == "1" and float(packed["XLA_PYTHON_CLIENT_MEM_FRACTION"]) == pytest.approx(
        0.225
    )
    assert (
        child_env({"XLA_PYTHON_CLIENT_MEM_FRACTION": "0.1"}, "0", 0.25)["XLA_PYTHON_CLIENT_MEM_FRACTION"] == "0.1"
    )  # the user's wins
    assert "CUDA_VISIBLE_DEVICES" not in child_env({}, "cpu", 0.25)  # a local CPU slot: JAX picks its platform
    # a cluster run given no GPU never takes one of its node's, and records the node that trained it
    none = child_env({"CUDA_VISIBLE_DEVICES": "0,1"}, "none", node="host/0123abcd")
    assert none == {"CUDA_VISIBLE_DEVICES": "", "JAX_PLATFORMS": "cpu", "EGOHTR_RL_NODE": "host/0123abcd"}


def test_finished_runs_are_skipped(tmp_path, monkeypatch):
    spec = RunSpec("sigma=0", 0, "t.toml", num_timesteps=100)
    run_dir = tmp_path / spec.name
    run_dir.mkdir()
    (run_dir / "eval.json").write_text(json.dumps({"env_steps": 100, "wall_s": 30.0}))
    assert is_finished(run_dir, spec) and not is_finished(run_dir, RunSpec("sigma=0", 0, "t.toml", num_timesteps=200))
    spawned = []
    monkeypatch.setattr("egohtr_rl.runner.queue._spawn", lambda *a: spawned.append(a))
    run_local([spec], tmp_path, devices=["cpu"])
    assert spawned == []  # nothing retrained


def test_a_spent_budget_finishes_a_run_and_a_larger_one_resumes_it(tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "config.json").write_text(json.dumps({"ppo": {"num_timesteps": 10_000}}))  # the task's own goal
    (run_dir / "eval.json").write_text(json.dumps({"env_steps": 4_000, "wall_s": 61.0}))
    assert not is_finished(run_dir, RunSpec("t", 0, "t.toml"))  # 4000 of the config's 10000 steps, no budget
    assert is_finished(run_dir, RunSpec("t", 0, "t.toml", time_budget_s=60.0))
    assert not is_finished(run_dir, RunSpec("t", 0, "t.toml", time_budget_s=120.0))
    assert is_finished(run_dir, RunSpec("t", 0, "t.toml", num_timesteps=4_000))
    assert not is_finished(tmp_path / "never_started", RunSpec("t", 0, "t.toml", time_budget_s=1.0))


def test_store_keys_runs_by_their_arguments(tmp_path):
    from egohtr_rl.runner.store import ResultStore, run_key

    origin = {"sigma_m": 0.1, "kind": "iid", "corr_time_s": 1.0, "seed": 1002}
    spec = RunSpec(
        "sigma=0.1",
        2,
        "/here/tasks/climb_box_up.toml",
        {"ppo": {"num_envs": 8}},
        "/here/sweep/a/reference_noisy.npz",
        origin,
        100,
    )
    fake_run(tmp_path / "run", [0, 50, 100], [0.0, 0.25, 0.5])
    row = run_result(tmp_path / "run", dataclasses.replace(spec, task=str(REPO / "tasks" / "climb_box_up.toml")))
    store = ResultStore(tmp_path / "store")
    assert store.get(spec) is None
    store.put(spec, row)
    assert store.get(spec) == row and isinstance(store.get(spec), RunResult)
    stored = json.loads((tmp_path / "store" / "runs" / "sigma_0.1__seed2.json").read_text())
    assert stored["key"] == run_key(spec) and stored["format"] == 2 and stored["best_success_rate"] == 0.5
    moved = dataclasses.replace(
        spec, task="/elsewhere/climb_box_up.toml", reference="/elsewhere/sweep/a/reference_noisy.npz"
    )
    assert store.get(moved) is not None  # the same run from another clone
    changed_args = (
        {"num_timesteps": 200},
        {"time_budget_s": 60.0},
        {"overrides": {"ppo": {"num_envs": 16}}},
        {"reference_origin": origin | {"sigma_m": 0.2}},
        {"reference": None},
    )
    for changed in changed_args:
        assert store.get(dataclasses.replace(spec, **changed)) is None  # other arguments: trained again
    lines = (tmp_path / "store" / "runs" / "sigma_0.1__seed2.csv").read_text().splitlines()
    assert lines == ["env_steps,wall_s,success_rate", "0.0,0.0,0.0", "50.0,10.0,0.25", "100.0,20.0,0.5"]
    # a row of the release before the one results vocabulary: not matched, and reported as such
    legacy = {"arm": "sigma=0.1", "seed": 2, "max_sr": 0.5, "curve_steps": [0, 50, 100], "key": run_key(spec)}
    (tmp_path / "store" / "runs" / "sigma_0.1__seed2.json").write_text(json.dumps(legacy))
    assert store.get(spec) is None and [p.name for p in store.legacy_rows()] == ["sigma_0.1__seed2.json"]


def test_a_store_holding_another_tasks_runs_is_refused_before_anything_trains(tmp_path, capsys):
    """An ablation's run names are arms and seeds, so two tasks in one store would overwrite each
    other's rows: the second task's sweep is refused with one line naming the store and the other task."""
    from egohtr_rl.cli import main
    from egohtr_rl.runner.store import ResultStore

    spec = RunSpec("pi1 + contact reward", 0, str(REPO / "tasks" / "climb_box_up.toml"), num_timesteps=100)
    fake_run(tmp_path / "run", [0, 50, 100], [0.0, 0.25, 0.5])
    store = ResultStore(tmp_path / "store")
    store.put(spec, run_result(tmp_path / "run", spec))
    assert store.tasks() == {"climb_box_up"}
    flat = str(REPO / "tasks" / "flat_cmu_01_01.toml")
    argv = ["ablate", "contact-reward", "--task", flat, "--smoke", "--out", str(tmp_path / "sweep")]
    assert main([*argv, "--store", str(tmp_path / "store")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "field '--store'" in err[0] and "holds runs of task climb_box_up" in err[0], err
    assert f"e.g. {tmp_path / 'store' / 'flat_cmu_01_01'}" in err[0]
    assert not (tmp_path / "sweep").exists() and sorted(p.name for p in store.runs_dir.iterdir()) == [
        "pi1 + contact reward__seed0.csv",
        "pi1 + contact reward__seed0.json",
    ]


@pytest.mark.slow(suite_s=100)
def test_cpu_smoke_sweep_of_two_tiny_runs(tmp_path, monkeypatch):
    from egohtr_rl.cli import main

    out, store = tmp_path / "sweep", tmp_path / "store"
    # two seeds of one arm: the same compiled programs (the persistent JAX cache) keep CI short
    argv = [
        "ablate",
        "root-noise",
        "--task",
        str(REPO / "tasks" / "climb_box_up.toml"),
        "--smoke",
        "--sigmas",
        "0",
        "--seeds",
        "2",
        "--runs-per-device",
        "2",
        "--out",
        str(out),
        "--store",
        str(store),
    ]
    assert main(argv) == 0
    results = json.loads((out / "results.json").read_text())
    assert [(r["arm"], r["seed"]) for r in results["runs"]] == [("sigma=0", 0), ("sigma=0", 1)]
    for r in results["runs"]:
        assert r["env_steps"] == 2048 and 0.0 <= r["best_success_rate"] <= 1.0 and r["device"] == "cpu"
        assert r["success_rate_task_reference"] == r["success_rate"] and r["reference_origin"] is None
    assert results["arms"][0]["seeds"] == 2
    for name in ("results.csv", "results.md", "sr_curves.png"):
        assert (out / name).is_file() and (store / name).is_file()
    assert "| sigma=0 | 2 |" in (out / "results.md").read_text()
    assert json.loads((store / "results.json").read_text())["runs"] == results["runs"]
    mtime = (out / "sigma_0__seed0" / "eval.json").stat().st_mtime
    assert main(argv) == 0  # resumed sweep: both runs finished, nothing retrained
    assert (out / "sigma_0__seed0" / "eval.json").stat().st_mtime == mtime
    # a later session on a fresh machine: no run directories, only the committed store
    import shutil

    shutil.rmtree(out)
    spawned = []

    class Failed:  # a run process that exits at once with an error
        returncode = 1

        def poll(self):
            return 1

    monkeypatch.setattr("egohtr_rl.runner.queue._spawn", lambda spec, *a: spawned.append(spec.name) or Failed())
    assert main(argv) == 0 and spawned == []
    assert json.loads((out / "results.json").read_text())["runs"] == results["runs"]
    assert main(argv[:8] + ["3"] + argv[9:]) == 1  # a third seed is not stored: the one run started (and failed here)
    assert spawned == ["sigma_0__seed2"]
