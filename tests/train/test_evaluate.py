"""Evaluation with known answers: a short flat clip whose reference jumps out of reach at a known
frame, the same clip where nothing terminates (with a training episode cap shorter than the clip),
the per-bin pattern, an unscorable last bin, and noise-free starts."""

from __future__ import annotations

import csv
import json
from dataclasses import replace
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from egohtr_rl.envs.config import EnvConfig, ResetNoise, TerminationConfig
from egohtr_rl.envs.setup import build_parts
from egohtr_rl.envs.tracking import SIDES, TrackingEnv
from egohtr_rl.motion.types import RobotMotion
from egohtr_rl.robot import g1
from egohtr_rl.tasks import load_task
from egohtr_rl.train.eval_report import write_eval_outputs
from egohtr_rl.train.evaluate import (
    bin_table,
    episode_table,
    eval_layout,
    eval_starts,
    make_eval_fn,
    noise_free_rollout,
    step_table,
    termination_counts,
)
from tests.conftest import REPO

FRAMES = 151  # bins of 50 frames: 0, 1, 2 and bin 3 holding only the last frame (never a valid start)
JUMP = slice(60, 63)  # reference frames lifted 10 m: out of reach of anything standing on the floor
NUM_ENVS = 12
NOISY_EPISODES = 16  # from the first frame, in the noisy-start test
# only the anchor-height test can end an episode, and only when the reference is 10 m up
NEVER_FALLS = TerminationConfig(anchor_height_m=5.0, gravity_z=3.0, end_effector_height_m=1e3)


def cut(motion: RobotMotion, frames: int) -> RobotMotion:
    return motion.window(0, frames - 1)


def zero_policy(params, deterministic=True):
    return lambda obs, key: (jnp.zeros((obs["state"].shape[0], 29)), {})


@pytest.fixture(scope="module")
def flat_parts():
    parts = build_parts(load_task(REPO / "tasks" / "flat_cmu_01_01.toml"))
    motion = cut(parts.motion, FRAMES)
    valid = parts.valid_start[:FRAMES].copy()
    valid[-1] = False
    return parts, motion, valid


def make(flat_parts, motion) -> TrackingEnv:
    parts, _, valid = flat_parts
    # a training cap of 50 steps < the clip's 150; MuJoCo's C physics (evaluation is not about MJX)
    cfg = EnvConfig(terminations=NEVER_FALLS, max_episode_s=1.0, physics="native")
    return TrackingEnv(parts.model, motion, parts.heightmap, valid, cfg)


def test_starts_cover_valid_bins_only():
    bins = np.repeat(np.arange(4), [50, 50, 50, 1])
    valid = np.ones(151, bool)
    valid[-1] = False
    valid[50:100] = False  # bin 1 has no valid start either
    frames, groups = eval_starts(valid, bins, 10)
    assert frames[:5].tolist() == [0] * 5 and groups[:5].tolist() == [-1] * 5
    assert sorted(set(groups[5:].tolist())) == [0, 2] and valid[frames].all()
    # evenly spread inside a bin
    assert frames[groups == 2].tolist() == [100, 149] and frames[groups == 0].tolist() == [0, 24, 49]


@pytest.mark.slow
def test_nothing_terminates_gives_success_over_the_whole_clip(flat_parts):
    _, motion, _ = flat_parts
    env = make(flat_parts, motion)
    assert env.max_episode_steps == 50
    result = jax.device_get(make_eval_fn(env, zero_policy, NUM_ENVS)(None, jax.random.PRNGKey(0)))
    assert result["success_rate"] == 1.0 and result["success_rate_all_bins"] == 1.0
    assert result["mean_episode_fraction"] == pytest.approx(1.0)
    assert result["rollout_steps"] == FRAMES - 1  # every episode, the noise-free one too, ran to the last frame
    assert noise_free_rollout(result).shape == (FRAMES - 1, env.mj_model.nq)
    rows = bin_table(result, np.asarray(env.frame_bins), 50.0)
    assert [r["bin"] for r in rows] == [0, 1, 2]  # bin 3 (only the last frame) is never scored
    assert all(r["success_rate"] == 1.0 for r in rows)


@pytest.mark.slow
def test_reference_out_of_reach_fails_every_episode_that_meets_it(flat_parts):
    _, motion, valid = flat_parts
    lifted = motion.body_pos_w.copy()
    lifted[JUMP, :, 2] += 10.0
    env = make(flat_parts, replace(motion, body_pos_w=lifted))
    result = jax.device_get(make_eval_fn(env, zero_policy, NUM_ENVS, noisy=False)(None, jax.random.PRNGKey(0)))
    assert result["success_noise_free"] == 0.0 and result["noise_free_end_frame"] == JUMP.start
    assert result["success_rate"] == 0.0
    assert result["mean_end_frame"] == JUMP.start  # terminated on the first lifted frame
    starts, groups = eval_starts(valid, np.asarray(env.frame_bins), NUM_ENVS)
    expected = {b: float(np.mean(starts[groups == b] >= JUMP.stop)) for b in (0, 1, 2)}
    assert expected[0] == 0.0 and expected[2] == 1.0 and 0.0 < expected[1] < 1.0
    rows = {r["bin"]: r["success_rate"] for r in bin_table(result, np.asarray(env.frame_bins), 50.0)}
    assert rows == pytest.approx(expected)
    # the rollout stops when its last episode ends: one started before the jump ends on reaching it, one
    # after it at the clip's last frame (no start falls inside the jump)
    assert not any(JUMP.start <= s < JUMP.stop for s in starts)
    ends = [JUMP.start - s if s < JUMP.start else FRAMES - 1 - s for s in starts]
    assert result["rollout_steps"] == max(ends) < FRAMES - 1
    assert noise_free_rollout(result).shape == (JUMP.start, env.mj_model.nq)  # it started at frame 0
    # each episode's row: the ones that met the jump ended on it by the anchor height, the rest reached the end
    rows = episode_table(result, env.terminations)
    for row, start in zip(rows, np.append(starts, 0)):
        met = start < JUMP.start
        assert row["start_frame"] == start and row["end_frame"] == (JUMP.start if met else FRAMES - 1)
        assert row["termination"] == ("anchor_height" if met else None)
    assert termination_counts(rows) == {"anchor_height": int(np.sum(groups == -1))}


@pytest.mark.slow
def test_an_evaluation_reports_its_progress_without_changing_its_result(flat_parts):
    """``progress`` hears every 25th control step with the horizon and the episodes still running (as
    the episodes' own start and end frames count them); the result is the one without it."""
    _, motion, _ = flat_parts
    lifted = motion.body_pos_w.copy()
    lifted[JUMP, :, 2] += 10.0  # the episodes started before the jump end on it: the count falls
    env = make(flat_parts, replace(motion, body_pos_w=lifted))
    calls = []
    key = jax.random.PRNGKey(0)
    reporting = make_eval_fn(env, zero_policy, NUM_ENVS, noisy=False, progress=lambda *a: calls.append(a))
    result = jax.device_get(reporting(None, key))
    plain = jax.device_get(make_eval_fn(env, zero_policy, NUM_ENVS, noisy=False)(None, key))
    for name in ("success_rate", "success_rate_all_bins", "mean_end_frame", "rollout_steps", "episode_end_frame"):
        np.testing.assert_array_equal(result[name], plain[name], err_msg=name)
    calls = sorted(tuple(int(x) for x in c) for c in calls)
    assert [c[0] for c in calls] == list(range(25, int(result["rollout_steps"]) + 1, 25))
    assert {c[1] for c in calls} == {FRAMES - 1}
    lasted = result["episode_end_frame"] - result["episode_start_frame"]  # steps each episode ran
    assert [c[2] for c in calls] == [int(np.sum(lasted > t)) for t, _, _ in calls]
    assert calls[0][2] > calls[-1][2]


@pytest.mark.slow
def test_noise_free_start_is_the_reference_state(flat_parts):
    _, motion, _ = flat_parts
    env = make(flat_parts, motion)
    reset_at = jax.jit(env.reset_at)
    clean = reset_at(jax.random.PRNGKey(3), 40, 0.0).pipeline_state
    noisy = reset_at(jax.random.PRNGKey(3), 40, 1.0).pipeline_state
    np.testing.assert_allclose(np.asarray(clean.qpos[:3]), motion.root_pos_w[40], atol=1e-6)
    np.testing.assert_allclose(
        np.asarray(clean.qpos[env.qadr]),
        motion.joint_pos[40][[motion.joint_names.index(n) for n in env.joint_names]],
        atol=1e-6,
    )
    assert np.abs(np.asarray(noisy.qpos[:3]) - motion.root_pos_w[40]).max() > 1e-3


@pytest.mark.slow
def test_noisy_starts_give_a_rate_between_zero_and_one(flat_parts):
    """Reset heights drawn within +-4 m against a 1.5 m anchor-height termination: an episode that
    starts more than 1.5 m above the reference ends at the first step; one dropped from less than
    that lies on the floor within 1.5 m of the reference pelvis, as the noise-free one ends up."""
    parts, motion, valid = flat_parts
    cfg = EnvConfig(
        terminations=replace(NEVER_FALLS, anchor_height_m=1.5),
        reset_noise=ResetNoise(pos_z_m=4.0),
        max_episode_s=1.0,
        physics="native",  # the evaluation's accounting is under test, not MJX
    )
    env = TrackingEnv(parts.model, motion, parts.heightmap, valid, cfg)
    result = jax.device_get(make_eval_fn(env, zero_policy, 2 * NOISY_EPISODES)(None, jax.random.PRNGKey(0)))
    assert result["success_noise_free"] == 1.0
    assert 0.0 < result["success_rate"] < 1.0, result["success_rate"]
    assert result["success_rate"] * NOISY_EPISODES == pytest.approx(round(result["success_rate"] * NOISY_EPISODES))


@pytest.mark.slow
def test_reset_velocity_noise_has_its_own_vertical_range(flat_parts):
    """``reset_noise.lin_vel_m_s`` is drawn on x and y, ``lin_vel_z_m_s`` on z (BeyondMimic draws
    +-0.5 m/s on x and y and +-0.2 m/s on z): each range alone moves only its own axes, within it."""
    parts, motion, valid = flat_parts
    zero = ResetNoise(**{f: 0.0 for f in ResetNoise.__dataclass_fields__})
    frame = 40
    ref = motion.body_lin_vel_w[frame, g1.TRACKED_BODIES.index(g1.ROOT_BODY)]
    for noise, moved in ((replace(zero, lin_vel_m_s=0.3), [0, 1]), (replace(zero, lin_vel_z_m_s=0.2), [2])):
        cfg = EnvConfig(terminations=NEVER_FALLS, reset_noise=noise, physics="native")
        env = TrackingEnv(parts.model, motion, parts.heightmap, valid, cfg)
        off = np.stack(
            [np.asarray(env.reset_at(jax.random.PRNGKey(k), frame).pipeline_state.qvel[:3]) - ref for k in range(16)]
        )
        still = [a for a in range(3) if a not in moved]
        np.testing.assert_allclose(off[:, still], 0.0, atol=1e-5)
        bound = noise.lin_vel_m_s if moved == [0, 1] else noise.lin_vel_z_m_s
        assert np.abs(off[:, moved]).max() <= bound + 1e-5
        assert np.abs(off[:, moved]).max() > 0.5 * bound  # 16 uniform draws reach past half the range


def test_a_run_recorded_before_the_declared_terms_still_loads():
    """Old records keep the behaviour they trained with: the contact switch becomes the weight, and a
    run recorded before ``joint_limit_covers_reference`` (on by default now) trained with fixed limits."""
    from egohtr_rl.envs.config import RewardConfig
    from egohtr_rl.train.config import migrate_env

    fixed = {"joint_limit_covers_reference": False}
    assert migrate_env({"contact_reward": False, "rewards": {"body_pos": 1.0}}) == {
        "rewards": {"body_pos": 1.0, "contact": 0.0, **fixed}
    }
    assert migrate_env({"contact_reward": True, "height_scan": True}) == {"height_scan": True, "rewards": fixed}
    today = {"rewards": {"body_pos": 1.0, "joint_limit_covers_reference": True}}
    assert migrate_env(today) == today
    assert RewardConfig().joint_limit_covers_reference


def test_a_committed_run_from_before_the_covering_limits_reads_them_as_off():
    """docs/results/cpu_expert trained with fixed soft limits; its config.json predates the option."""
    from egohtr_rl.train.config import read_run_config

    run = Path(__file__).resolve().parents[2] / "docs" / "results" / "cpu_expert"
    assert "joint_limit_covers_reference" not in json.loads((run / "config.json").read_text())["env"]["rewards"]
    assert read_run_config(run).env.rewards.joint_limit_covers_reference is False


SHIFT_M = 0.5  # the reference feet jump this far sideways over JUMP: off any foothold the robot holds


STANDING = slice(15, 30)  # frames where the zero policy's robot still stands on both (loaded) feet


def feet_shifted(motion: RobotMotion, frames: slice = JUMP) -> RobotMotion:
    pos = motion.body_pos_w.copy()
    for name in g1.FOOT_BODIES:
        pos[frames, motion.body_index(name), 1] += SHIFT_M
    return replace(motion, body_pos_w=pos)


def robot_feet_w(env: TrackingEnv, qpos: np.ndarray) -> np.ndarray:
    """(T, 2, 3) world positions of the feet bodies at each row of ``qpos``, by MuJoCo's kinematics."""
    data = mujoco.MjData(env.mj_model)
    ids = [env.mj_model.body(n).id for n in g1.FOOT_BODIES]
    out = []
    for q in qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(env.mj_model, data)
        out.append(data.xpos[ids].copy())
    return np.asarray(out)


def ref_feet_w(motion: RobotMotion, frames: np.ndarray) -> np.ndarray:
    return motion.body_pos_w[frames][:, [motion.body_index(n) for n in g1.FOOT_BODIES]]


@pytest.mark.slow
def test_a_foot_off_its_foothold_ends_the_episode_at_the_step_the_kinematics_say(flat_parts, tmp_path):
    """``foot_pos_xy_m``: the noise-free episode ends, by that termination alone, at the first step where
    a foot (MuJoCo's kinematics of the rollout) is farther than the threshold from the reference foot in
    xy; eval.json and eval_steps.csv say so, and their foot errors are those distances."""
    parts, motion, valid = flat_parts
    shifted = feet_shifted(motion)
    cfg = EnvConfig(terminations=replace(NEVER_FALLS, foot_pos_xy_m=0.2), max_episode_s=1.0, physics="native")
    env = TrackingEnv(parts.model, shifted, parts.heightmap, valid, cfg)
    assert env.terminations == ("anchor_height", "gravity", "end_effector_height", "foot_pos_xy", "nonfinite")
    result = jax.device_get(make_eval_fn(env, zero_policy, NUM_ENVS, noisy=False)(None, jax.random.PRNGKey(0)))
    qpos = noise_free_rollout(result)
    frames = np.arange(1, len(qpos) + 1)  # the noise-free episode starts at frame 0; row t is frame t + 1
    err_xy = np.linalg.norm(robot_feet_w(env, qpos)[..., :2] - ref_feet_w(shifted, frames)[..., :2], axis=-1)
    first = int(frames[np.argmax((err_xy > 0.2).any(axis=1))])
    assert first <= JUMP.start and result["noise_free_end_frame"] == first
    out = write_eval_outputs(tmp_path, result, env)
    noise_free = [e for e in out["episodes"] if e["group"] == "noise_free"]
    # the noise-free start moves as the reference's root does at frame 0
    speed = float(np.linalg.norm(shifted.body_lin_vel_w[0, g1.TRACKED_BODIES.index(g1.ROOT_BODY), :2]))
    assert noise_free[0].pop("start_speed_xy_m_s") == pytest.approx(speed, abs=1e-4) and speed > 0.01
    assert noise_free == [{"group": "noise_free", "start_frame": 0, "end_frame": first, "termination": "foot_pos_xy"}]
    # the first-frame episodes' early ends, per support phase of the reference, add up to those ended early
    first_ended = [e for e in out["episodes"] if e["group"] == "first_frame" and e["termination"] is not None]
    by_phase = out["first_frame_ends_by_phase"]
    assert sum(r["ended"] for r in by_phase) == len(first_ended) > 0
    assert by_phase[0]["start_frame"] == 0 and by_phase[-1]["stop_frame"] == len(shifted.contact)
    assert (tmp_path / "eval_ends.png").stat().st_size > 0
    with open(tmp_path / "eval_steps.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == result["rollout_steps"]
    # MuJoCo's body positions after a step are those of its last substep's start (mj_step integrates after
    # the kinematics): up to a substep (5 ms) of foot motion from the kinematics of the step's qpos
    for t in range(first):
        for i, side in enumerate(SIDES):
            assert float(rows[t][f"foot_xy_error_m/{side}"]) == pytest.approx(err_xy[t, i], abs=5e-3)
    assert rows[-1]["foot_xy_error_m/left"] in ("", "nan") or int(rows[-1]["frame"]) <= first
    assert {f"reward/{t.name}" for t in env.reward_terms} <= set(rows[0])


@pytest.mark.slow
def test_the_contact_reward_counts_a_loaded_foot_only_near_its_foothold(flat_parts):
    """``contact_foothold_radius_m``: the same rollout (the zero policy ignores what it sees) gives the
    same load flags, except where MuJoCo's kinematics put a foot farther than the radius from the
    (shifted) reference foot: there a loaded foot no longer counts."""
    parts, motion, valid = flat_parts
    shifted = feet_shifted(motion, STANDING)
    rows_shifted = slice(STANDING.start - 1, STANDING.stop - 1)  # row t is frame t + 1
    flags = {}
    for radius in (0.0, 0.15):
        rewards = replace(EnvConfig().rewards, contact_foothold_radius_m=radius)
        cfg = EnvConfig(terminations=NEVER_FALLS, rewards=rewards, max_episode_s=1.0, physics="native")
        env = TrackingEnv(parts.model, shifted, parts.heightmap, valid, cfg)
        result = jax.device_get(make_eval_fn(env, zero_policy, 2, noisy=False)(None, jax.random.PRNGKey(0)))
        rows = step_table(result, eval_layout(env))
        flags[radius] = np.array([[r[f"foot_loaded/{side}"] for side in SIDES] for r in rows])
    qpos = noise_free_rollout(result)
    frames = np.arange(1, len(qpos) + 1)
    dist_m = np.linalg.norm(robot_feet_w(env, qpos) - ref_feet_w(shifted, frames), axis=-1)
    assert flags[0.0][rows_shifted].all()  # both feet stand loaded while the reference feet are away
    np.testing.assert_array_equal(flags[0.15], flags[0.0] * (dist_m <= 0.15))
    assert not flags[0.15][rows_shifted].any() and flags[0.15][: rows_shifted.start].any()


def test_episode_rows_and_termination_counts_from_a_result():
    result = {
        "episode_group": np.array([-1, -1, -1, 0, -2]),
        "episode_start_frame": np.array([0, 0, 0, 40, 0]),
        "episode_end_frame": np.array([60, 150, 61, 150, 60]),
        "episode_cause": np.array([0, -1, 2, -1, 0]),
    }
    rows = episode_table(result, ("anchor_height", "gravity", "nonfinite"))
    assert rows[2] == {"group": "first_frame", "start_frame": 0, "end_frame": 61, "termination": "nonfinite"}
    assert rows[3]["group"] == "bin" and rows[3]["termination"] is None and rows[4]["group"] == "noise_free"
    assert termination_counts(rows) == {"anchor_height": 1, "nonfinite": 1, "reached_end": 1}
    # with the start velocities recorded, each row has the start's horizontal speed
    vel = np.zeros((5, 3))
    vel[2] = (0.3, -0.4, 2.0)  # 0.5 m/s in xy, whatever its vertical part
    rows = episode_table(result | {"episode_start_root_vel_w": vel}, ("anchor_height", "gravity", "nonfinite"))
    assert rows[2]["start_speed_xy_m_s"] == pytest.approx(0.5) and rows[0]["start_speed_xy_m_s"] == 0.0
