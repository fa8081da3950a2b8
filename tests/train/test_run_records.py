"""A run directory describes itself: config.json records the resolved task with its inputs' hashes,
everything that reads a run uses those records (a noisy-reference run is evaluated on the noisy clip
it trained on), a changed input is refused, and a resume with another configuration is refused."""

from __future__ import annotations

import dataclasses
import json

import jax
import numpy as np
import pytest

from egohtr_rl.errors import InputError
from egohtr_rl.g1motion.robot_io import read_npz, write_npz
from egohtr_rl.motion.noise import noisy_reference
from egohtr_rl.train.config import load_run_config, read_run_config, to_dict
from egohtr_rl.train.run import check_resume
from tests.conftest import REPO

FLAT = REPO / "tasks" / "flat_cmu_01_01.toml"


def noisy_run_dir(tmp_path, sigma_m: float = 0.05):
    """A run directory as ``runner.run_one`` leaves it for a noisy-reference run (before training)."""
    ppo = {"num_envs": 8, "num_minibatches": 2, "eval_envs": 4, "policy_hidden": [8], "value_hidden": [8]}
    cfg = load_run_config(FLAT, {"ppo": ppo, "env": {"physics": "native"}})
    run = tmp_path / "run"
    run.mkdir()
    noisy_path = run / "reference_noisy.npz"
    write_npz(noisy_path, noisy_reference(read_npz(cfg.task.reference), sigma_m, "iid", seed=3))
    task = dataclasses.replace(cfg.task, reference=noisy_path, world_reference=cfg.task.reference)
    cfg = dataclasses.replace(cfg, task=task)
    (run / "config.json").write_text(json.dumps(to_dict(cfg, reference_origin={"sigma_m": sigma_m, "seed": 3})))
    return run, cfg


def test_the_run_is_read_from_its_own_record(tmp_path):
    run, cfg = noisy_run_dir(tmp_path)
    recorded = json.loads((run / "config.json").read_text())
    assert (
        set(recorded["inputs"]) == {"reference", "world_reference"}
        and len(recorded["inputs"]["reference"]["sha256"]) == 64
    )
    assert recorded["reference_origin"] == {"sigma_m": 0.05, "seed": 3}
    back = read_run_config(run)
    assert back == cfg and back.task.reference == run / "reference_noisy.npz"


def test_a_changed_input_is_refused_unless_allowed(tmp_path):
    run, cfg = noisy_run_dir(tmp_path)
    noisy = run / "reference_noisy.npz"
    write_npz(noisy, noisy_reference(read_npz(noisy), 0.01, "iid", seed=4))  # edited after training
    with pytest.raises(InputError, match="changed since the run trained.*--allow-changed-reference"):
        read_run_config(run)
    assert read_run_config(run, allow_changed_reference=True).task.reference == noisy
    noisy.unlink()
    with pytest.raises(InputError, match="reference .*is missing"):
        read_run_config(run, allow_changed_reference=True)


def test_a_resume_under_another_noise_model_is_refused(tmp_path):
    """The clip's hash matches (it is the same file), but it was made another way than the caller says:
    training on would store it under the wrong model."""
    run, cfg = noisy_run_dir(tmp_path)
    (run / "checkpoints").mkdir()
    (run / "checkpoints" / "step_000000000008.msgpack").write_bytes(b"x")
    check_resume(run, cfg, {"sigma_m": 0.05, "seed": 3})  # as recorded
    check_resume(run, cfg)  # a caller that names no model: the inputs' hashes decide, as before
    with pytest.raises(InputError, match="field 'reference_origin'") as err:
        check_resume(run, cfg, {"sigma_m": 0.05, "seed": 3, "velocities": "clean"})
    message = str(err.value)
    assert 'made as {"seed": 3, "sigma_m": 0.05}, not as {"seed": 3, "sigma_m": 0.05, "velocities": "clean"}' in message


def test_a_resume_with_another_configuration_is_refused(tmp_path):
    run, cfg = noisy_run_dir(tmp_path)
    (run / "checkpoints").mkdir()
    (run / "checkpoints" / "step_000000000008.msgpack").write_bytes(b"x")
    check_resume(
        run, dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, num_timesteps=10**9, num_evals=7))
    )  # allowed
    other = dataclasses.replace(
        cfg, ppo=dataclasses.replace(cfg.ppo, learning_rate=3e-4), env=dataclasses.replace(cfg.env, height_scan=False)
    )
    with pytest.raises(InputError, match=r"env\.height_scan, ppo\.learning_rate differ") as err:
        check_resume(run, other)
    # the message says how to resume it as it trained: the recorded values, as --set reads them
    hint = f"--set env.height_scan=true --set ppo.learning_rate={cfg.ppo.learning_rate!r}"
    assert f"(to resume it as it trained: {hint})" in str(err.value)
    clean = dataclasses.replace(
        cfg, task=dataclasses.replace(cfg.task, reference=FLAT.parent / "../assets/demo/flat_cmu_01_01_g1.npz")
    )
    with pytest.raises(InputError, match=r"\(inputs\.reference differs\)"):  # other bytes
        check_resume(run, clean)


@pytest.mark.slow
def test_eval_of_a_noisy_run_scores_the_noisy_clip_as_training_did(tmp_path):
    """``egohtr-rl eval`` of a noisy-reference run: the env is the noisy clip in the clean world, and
    the result equals the in-training evaluation of the same checkpoint (same episodes, same key)."""
    from egohtr_rl.envs.setup import build_parts, make_env
    from egohtr_rl.envs.wrappers import AdaptiveStartWrapper
    from egohtr_rl.train.checkpoint import save_checkpoint
    from egohtr_rl.train.evaluate import evaluation_key, make_eval_fn
    from egohtr_rl.train.evaluate_run import evaluate_run
    from egohtr_rl.train.learner import Learner

    run, cfg = noisy_run_dir(tmp_path, sigma_m=0.2)
    clean_world = build_parts(dataclasses.replace(cfg.task, reference=cfg.task.world_reference, world_reference=None))
    parts = build_parts(cfg.task)  # as train() builds it from the record
    np.testing.assert_array_equal(parts.heightmap.heights_m, clean_world.heightmap.heights_m)
    np.testing.assert_allclose(parts.motion.body_pos_w, read_npz(cfg.task.reference).body_pos_w)
    env = make_env(cfg.task, cfg.env, parts)
    learner = Learner(AdaptiveStartWrapper(env), cfg.ppo, 1)
    state = learner.init(cfg.ppo.seed)
    params = learner.inference_params(state)
    step = 1234
    in_training = jax.device_get(
        make_eval_fn(env, learner.make_policy, cfg.ppo.eval_envs)(params, evaluation_key(cfg.ppo.seed, step))
    )
    save_checkpoint(
        run, step, params, state, np.zeros(env.num_bins), {"success_rate": float(in_training["success_rate"])}
    )
    result = evaluate_run(run, cfg.ppo.eval_envs)
    for key in ("success_rate", "success_noise_free", "body_pos_error_mm", "mean_end_frame"):
        assert result[key] == pytest.approx(float(in_training[key]), rel=1e-6), key
    assert result["checkpoint_step"] == step


def test_a_run_moved_to_another_checkout_resumes_when_its_inputs_are_the_same_bytes(tmp_path, monkeypatch):
    """A committed run (docs/results/cpu_expert) resumes in a clone at another path, with the task
    named relatively: the inputs compare by their recorded hashes, not by where they live."""
    run, cfg = noisy_run_dir(tmp_path)
    (run / "checkpoints").mkdir()
    (run / "checkpoints" / "step_000000000008.msgpack").write_bytes(b"x")
    clone = tmp_path / "elsewhere"
    (clone / "tasks").mkdir(parents=True)
    (clone / "tasks" / FLAT.name).write_bytes(FLAT.read_bytes())
    moved_noisy, moved_clean = clone / "reference_noisy.npz", clone / "flat_g1.npz"
    moved_noisy.write_bytes(cfg.task.reference.read_bytes())
    moved_clean.write_bytes(cfg.task.world_reference.read_bytes())
    monkeypatch.chdir(clone)
    task = dataclasses.replace(cfg.task, path=f"tasks/{FLAT.name}", reference=moved_noisy, world_reference=moved_clean)
    (run / "reference_noisy.npz").unlink()  # the recorded paths need not exist where it resumes
    check_resume(run, dataclasses.replace(cfg, task=task))
    write_npz(moved_noisy, noisy_reference(read_npz(moved_clean), 0.01, "iid", seed=4))  # other bytes
    with pytest.raises(InputError, match=r"\(inputs\.reference differs\)"):
        check_resume(run, dataclasses.replace(cfg, task=task))


def test_a_resume_of_a_run_whose_recorded_inputs_are_malformed_names_the_field(tmp_path):
    """A hand-edited config.json whose ``inputs`` entry lost its hash is an ``InputError`` naming the
    file and the field, not a KeyError from deep inside the comparison."""
    run, cfg = noisy_run_dir(tmp_path)
    (run / "checkpoints").mkdir()
    (run / "checkpoints" / "step_000000000008.msgpack").write_bytes(b"x")
    record = json.loads((run / "config.json").read_text())
    del record["inputs"]["reference"]["sha256"]
    (run / "config.json").write_text(json.dumps(record))
    with pytest.raises(InputError, match=r"config\.json.*inputs\.reference\.sha256") as err:
        check_resume(run, cfg)
    record["inputs"]["reference"] = "abc"
    (run / "config.json").write_text(json.dumps(record))
    with pytest.raises(InputError, match=r"config\.json.*inputs\.reference"):
        check_resume(run, cfg)
    assert "KeyError" not in str(err.value)


def test_inputs_are_recorded_relative_to_the_project_and_read_in_the_current_checkout(tmp_path, monkeypatch):
    """config.json names the project's files relative to its root; another checkout (another root) reads
    its own copies; a missing one names the field and how to point the run at another copy."""
    import egohtr_rl.project

    run, cfg = noisy_run_dir(tmp_path)
    recorded = json.loads((run / "config.json").read_text())
    clean = "assets/demo/flat_cmu_01_01_g1.npz"
    assert recorded["task"]["path"] == "tasks/flat_cmu_01_01.toml" and recorded["task"]["world_reference"] == clean
    assert recorded["inputs"]["world_reference"]["path"] == clean
    assert recorded["inputs"]["reference"]["path"] == str(run / "reference_noisy.npz")  # outside: as given
    clone = tmp_path / "clone"
    (clone / "assets" / "demo").mkdir(parents=True)
    (clone / "pyproject.toml").write_text("")
    monkeypatch.setattr(egohtr_rl.project, "_CHECKOUT", clone)
    with pytest.raises(InputError) as err:
        read_run_config(run)
    digest = recorded["inputs"]["world_reference"]["sha256"]
    assert str(err.value) == (
        f"{run / 'config.json'}: field 'inputs.world_reference.path': the run's world reference {clean} (relative "
        f"to the project root {clone}) is missing here; put a copy there (sha256 {digest[:12]}...) or set "
        "inputs.world_reference.path to a copy's path"
    )
    (clone / clean).write_bytes((REPO / clean).read_bytes())
    back = read_run_config(run)
    assert back.task.world_reference == clone / clean and back.task.path == str(clone / "tasks/flat_cmu_01_01.toml")
    elsewhere = tmp_path / "copy.npz"  # pointed at another copy by hand
    (clone / clean).rename(elsewhere)
    recorded["inputs"]["world_reference"]["path"] = str(elsewhere)
    (run / "config.json").write_text(json.dumps(recorded))
    assert read_run_config(run).task.world_reference == elsewhere


def test_eval_under_an_env_override_scores_with_it_and_records_it(tmp_path):
    """``egohtr-rl eval --set env.KEY=VALUE``: a negative anchor-height threshold ends every episode at
    its first step (TerminationConfig's rule), so every episode, the noise-free one included, fails by
    ``anchor_height`` one frame after its start; without the override the noise-free episode runs on.
    eval.json records the override, and the run's own config.json stays as it was."""
    from egohtr_rl.envs.setup import make_env
    from egohtr_rl.envs.wrappers import AdaptiveStartWrapper
    from egohtr_rl.train.checkpoint import save_checkpoint
    from egohtr_rl.train.evaluate_run import evaluate_run
    from egohtr_rl.train.learner import Learner

    run, cfg = noisy_run_dir(tmp_path)
    env = make_env(cfg.task, cfg.env)
    learner = Learner(AdaptiveStartWrapper(env), cfg.ppo, 1)
    state = learner.init(cfg.ppo.seed)
    save_checkpoint(run, 8, learner.inference_params(state), state, np.zeros(env.num_bins), {})
    recorded = (run / "config.json").read_bytes()

    own = evaluate_run(run, 4)
    assert own["noise_free_end_frame"] > 1 and "env_overrides" not in own
    over = {"env": {"terminations": {"anchor_height_m": -1.0}}}
    result = evaluate_run(run, 4, env_overrides=over)
    assert result["success_rate"] == 0 and result["success_noise_free"] == 0
    assert [e["end_frame"] - e["start_frame"] for e in result["episodes"]] == [1] * 5
    assert {e["termination"] for e in result["episodes"]} == {"anchor_height"}
    assert result["env_overrides"] == over["env"]
    assert json.loads((run / "eval.json").read_text())["env_overrides"] == over["env"]
    assert (run / "config.json").read_bytes() == recorded
