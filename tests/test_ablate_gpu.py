"""benchmarks/ablate_gpu.sh's sweep commands (DRY_RUN=1 prints them and touches nothing): per-task
lists, the error for a list of the wrong length, and that the commands it writes match the committed
contact and root-noise cells, so that a device call skips them."""

import json
import os
import shlex
import subprocess
from pathlib import Path

import pytest

from egohtr_rl.ablate.sweeps import RootNoise, contact_reward_runs, root_noise_runs
from egohtr_rl.cli import build_parser
from egohtr_rl.cli.training import task_overrides
from egohtr_rl.runner.store import run_key

ROOT = Path(__file__).resolve().parents[1]
STORE = ROOT / "docs/results/ablations/contact"
NOISE_STORE = ROOT / "docs/results/ablations/root_noise"


def _dry_run(**env: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        ["bash", "benchmarks/ablate_gpu.sh"],
        cwd=ROOT,
        env={"PATH": os.environ["PATH"], "HOME": os.environ.get("HOME", "/tmp"), "DRY_RUN": "1"} | env,
        capture_output=True,
        text=True,
        timeout=60,
    )


def _commands(proc: subprocess.CompletedProcess) -> list[list[str]]:
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert all(line.startswith("python -m egohtr_rl.cli ablate ") for line in lines), lines
    return [shlex.split(line)[3:] for line in lines]


def _option(argv: list[str], name: str) -> list[str]:
    return [argv[i + 1] for i, word in enumerate(argv) if word == name]


def test_seeds_and_evaluations_per_task_or_one_for_all():
    per_task = _commands(
        _dry_run(
            MODE="contact-reward",
            TASK="tasks/suite/atomic_beam_jumps.toml tasks/suite/atomic_stones_jumps.toml",
            STEPS="90000000 300000000",
            SEEDS="3 1",
            NUM_EVALS="20 30",
        )
    )
    assert [_option(a, "--task") for a in per_task] == [
        ["tasks/suite/atomic_beam_jumps.toml"],
        ["tasks/suite/atomic_stones_jumps.toml"],
    ]
    assert [(_option(a, "--seeds"), _option(a, "--steps")) for a in per_task] == [
        (["3"], ["90000000"]),
        (["1"], ["300000000"]),
    ]
    assert ["ppo.num_evals=20" in a for a in per_task] == [True, False]
    assert ["ppo.num_evals=30" in a for a in per_task] == [False, True]
    assert [_option(a, "--store") for a in per_task] == [
        ["/tmp/store/contact/atomic_beam_jumps"],
        ["/tmp/store/contact/atomic_stones_jumps"],
    ]
    one_for_all = _commands(_dry_run(MODE="root-noise", TASK="tasks/a.toml tasks/b.toml", STEPS="5", SEEDS="2"))
    assert [(_option(a, "--seeds"), _option(a, "--steps")) for a in one_for_all] == [(["2"], ["5"])] * 2
    assert all("ppo.num_evals=20" in a and "--sigmas" in a for a in one_for_all)


def test_one_ablation_per_task_chains_both_into_their_own_stores():
    env = {"MODE": "contact-reward root-noise", "TASK": "tasks/a.toml tasks/a.toml", "SIGMAS": "0.05,0.2"}
    both = _commands(_dry_run(STEPS="90000000", **env))
    assert [a[1] for a in both] == ["contact-reward", "root-noise"]
    assert [_option(a, "--sigmas") for a in both] == [[], ["0.05,0.2"]]
    assert [_option(a, "--store") + _option(a, "--out") for a in both] == [
        ["/tmp/store/contact/a", "/tmp/sweeps/contact-reward/a"],
        ["/tmp/store/root_noise/a", "/tmp/sweeps/root-noise/a"],
    ]
    proc = _dry_run(MODE="contact-reward calibrate", TASK="tasks/a.toml tasks/b.toml", STEPS="5")
    assert proc.returncode == 2 and "not contact-reward calibrate" in proc.stdout


@pytest.mark.parametrize(
    ("name", "values", "count"),
    [("SEEDS", "3 1 2", 3), ("NUM_EVALS", "20 30 40", 3), ("STEPS", "1 2 3", 3), ("MODE", "root-noise " * 3, 3)],
)
def test_a_list_of_the_wrong_length_is_refused(name, values, count):
    env = {"MODE": "contact-reward", "TASK": "tasks/a.toml tasks/b.toml", "STEPS": "5"} | {name: values}
    proc = _dry_run(**env)
    assert proc.returncode == 2
    assert proc.stdout == ""
    expected = f'{name}="{values}" names {count} value(s) for the 2 task(s) of TASK: give one, or one per task'
    assert expected in proc.stderr


@pytest.mark.parametrize(
    ("task", "steps", "num_evals", "arms_done"),
    [
        ("tasks/climb_box_up_first_step.toml", "80000000", "20", 2),
        ("tasks/suite/atomic_flat_jumps.toml", "100000000", "20", 2),
        ("tasks/suite/atomic_beam_jumps.toml", "90000000", "20", 2),
        ("tasks/suite/atomic_stones_jumps.toml", "300000000", "30", 2),
    ],
)
def test_the_commands_match_the_committed_cells(task, steps, num_evals, arms_done):
    (argv,) = _commands(_dry_run(MODE="contact-reward", TASK=task, STEPS=steps, NUM_EVALS=num_evals))
    args = build_parser().parse_args(argv)
    specs = contact_reward_runs(Path(task), args.seeds, task_overrides(args), args.steps, None)
    stored = {p.stem: json.loads(p.read_text()) for p in (STORE / Path(task).stem / "runs").glob("*.json")}
    # at least the cells done when this was written (more come back as the sweeps go on), none unknown
    assert set(stored) >= {spec.name for spec in specs[: arms_done * args.seeds]}
    assert set(stored) <= {spec.name for spec in specs}
    assert {spec.name: run_key(spec) for spec in specs if spec.name in stored} == {
        name: row["key"] for name, row in stored.items()
    }


@pytest.mark.parametrize(
    ("task", "steps", "num_evals", "seeds_done"),
    [("tasks/suite/atomic_beam_jumps.toml", "90000000", "20", 1)],
)
def test_the_root_noise_commands_match_the_committed_cells(task, steps, num_evals, seeds_done):
    (argv,) = _commands(_dry_run(MODE="root-noise", TASK=task, STEPS=steps, NUM_EVALS=num_evals, SEEDS="3"))
    args = build_parser().parse_args(argv)
    noise = RootNoise(0.0, args.noise, args.corr_time, args.noise_velocities)
    specs = root_noise_runs(
        Path(task), args.out, args.sigmas, args.seeds, noise, task_overrides(args), args.steps, None
    )
    stored = {p.stem: json.loads(p.read_text()) for p in (NOISE_STORE / Path(task).stem / "runs").glob("*.json")}
    assert args.sigmas == [0.025, 0.05, 0.1, 0.2]  # the sigma = 0 cells are the contact table's
    # at least seed 0 of each sigma, done when this was written (more come back as the sweeps go on)
    assert set(stored) >= {spec.name for spec in specs if spec.seed < seeds_done}
    assert set(stored) <= {spec.name for spec in specs}
    assert {spec.name: run_key(spec) for spec in specs if spec.name in stored} == {
        name: row["key"] for name, row in stored.items()
    }
