"""`egohtr-rl ablate compare`: our stored ablation rows beside the paper's numbers, as a table, a CSV and
a figure, from per-task stores; the sigma = 0 cells of the precision figure from the contact table's pi1."""

from __future__ import annotations

import csv

import numpy as np

from egohtr_rl.runner.results import RunResult
from egohtr_rl.runner.spec import RunSpec
from egohtr_rl.runner.store import ResultStore


def _row(task: str, arm: str, seed: int, best: float, conv: float | None, sigma: float | None = None) -> RunResult:
    return RunResult(
        run=f"{arm}__seed{seed}",
        arm=arm,
        seed=seed,
        task=task,
        terrain="flat",
        clip_s=4.6,
        success_rate=best,
        success_rate_task_reference=best - 0.1,
        bin_success_rate=[best],
        best_success_rate=best,
        env_steps_to_best=1e8,
        wall_s_to_best=300.0,
        env_steps_to_sr50=conv,
        wall_s_to_sr50=None if conv is None else 100.0,
        body_pos_error_mm=50.0,
        contact_agreement_pct=80.0,
        env_steps=100_000_000,
        wall_s=300.0,
        device="NVIDIA H200",
        reference_origin=None
        if sigma is None
        else {"sigma_m": sigma, "kind": "iid", "corr_time_s": 1.0, "velocities": "clean", "seed": 7},
        curve_env_steps=[0.0, 1e8],
        curve_wall_s=[0.0, 300.0],
        curve_success_rate=[0.0, best],
    )


def _store(root, task: str, rows: list[RunResult]) -> None:
    store = ResultStore(root / task)
    for r in rows:
        store.put(RunSpec(r.arm, r.seed, f"tasks/suite/{task}.toml", run_name=r.run), r)


PI0, PI1 = "pi0 tracking only", "pi1 + contact reward"


def test_the_contact_table_puts_our_mean_and_std_beside_table_3(tmp_path, capsys):
    from egohtr_rl.cli import main

    flat = [_row("atomic_flat_jumps", PI0, s, b, c) for s, (b, c) in enumerate([(0.97, 5e7), (0.99, 6e7)])]
    flat += [_row("atomic_flat_jumps", PI1, s, b, c) for s, (b, c) in enumerate([(0.98, 4e7), (0.96, None)])]
    _store(tmp_path, "atomic_flat_jumps", flat)
    assert main(["ablate", "compare", "contact-reward", "--root", str(tmp_path)]) == 0
    with open(tmp_path / "paper_table.csv") as f:
        rows = {(r["motion"], r["policy"]): r for r in csv.DictReader(f)}
    assert len(rows) == 8  # four motions x two policies, whether run or not
    pi0 = rows[("Flat", "pi0")]
    assert float(pi0["max_sr_pct"]) == np.mean([97.0, 99.0]) and np.isclose(float(pi0["max_sr_std_pct"]), 1.0)
    assert np.isclose(float(pi0["conv_1e8"]), 0.55) and (pi0["paper_max_sr_pct"], pi0["paper_conv_1e8"]) == (
        "99.0",
        "0.9",
    )
    pi1 = rows[("Flat", "pi1")]  # Conv over the one seed that reached SR 50 %
    assert np.isclose(float(pi1["conv_1e8"]), 0.4) and pi1["conv_reached"] == "1" and pi1["seeds"] == "2"
    stones = rows[("Stepping stones", "pi1")]
    assert stones["seeds"] == "0" and stones["max_sr_pct"] == "" and stones["paper_conv_1e8"] == "5.72"
    table = (tmp_path / "paper_table.md").read_text()
    assert (
        "| Flat (`atomic_flat_jumps`) | π1 | 2 | 97.0 ± 1.0 | 99.0 ± 0.1 | 0.40 (1/2 reached) | 0.84 ± 0.01 |" in table
    )
    assert "| Box up (`climb_box_up_first_step`) | π0 | 0 | – | 89.0 ± 0.1 | – | 1.23 ± 0.07 |" in table
    assert (tmp_path / "contact_vs_paper.png").read_bytes()[:4] == b"\x89PNG"
    assert "wrote" in capsys.readouterr().out


def test_the_precision_figure_takes_sigma_0_from_the_contact_tables_pi1(tmp_path):
    from egohtr_rl.cli import main

    noise, contact = tmp_path / "root_noise", tmp_path / "contact"
    beam = [
        _row("atomic_beam_jumps", f"sigma={s:g}", k, b, 5e7, s) for s, b in ((0.05, 0.9), (0.2, 0.1)) for k in (0, 1)
    ]
    _store(noise, "atomic_beam_jumps", beam)
    _store(
        contact,
        "atomic_beam_jumps",
        [_row("atomic_beam_jumps", PI1, 0, 0.95, 4e7), _row("atomic_beam_jumps", PI0, 0, 0.5, 4e7)],
    )
    assert main(["ablate", "compare", "root-noise", "--root", str(noise), "--contact", str(contact)]) == 0
    with open(noise / "paper_table.csv") as f:
        rows = [(r["sigma_m"], r["seeds"], r["max_sr_pct"], r["clean_sr_pct"]) for r in csv.DictReader(f)]
    assert [(s, n) for s, n, _, _ in rows] == [("0.0", "1"), ("0.05", "2"), ("0.2", "2")]
    assert float(rows[0][2]) == 95.0 and np.isclose(float(rows[2][3]), 0.0)  # pi1's 95 %, not pi0's 50 %
    table = (noise / "paper_table.md").read_text()
    assert "collapses above 0.1 m" in table
    assert "Noise on `atomic_beam_jumps`: i.i.d. per frame, velocities kept clean." in table
    # one seed has no spread: its mean alone, an empty std in the CSV; two seeds have theirs
    (zero,) = [line for line in table.splitlines() if line.startswith("| `atomic_beam_jumps` | 0 |")]
    assert "| 95.0 | " in zero and "±" not in zero
    with open(noise / "paper_table.csv") as f:
        assert [r["max_sr_std_pct"] for r in csv.DictReader(f)] == ["", "0.0", "0.0"]
    assert (noise / "sr_vs_sigma_paper.png").read_bytes()[:4] == b"\x89PNG"


def test_one_figure_holds_one_noise_model(tmp_path, capsys):
    """sigma = 0.05 with recomputed velocities beside sigma = 0.2 with clean ones would show the model, not
    sigma; a row from before the velocity model was recorded recomputed them."""
    from dataclasses import replace

    from egohtr_rl.cli import main

    noise = tmp_path / "root_noise"
    clean = _row("atomic_beam_jumps", "sigma=0.2", 0, 0.1, None, 0.2)
    old = _row("atomic_beam_jumps", "sigma=0.05", 0, 0.9, 5e7, 0.05)
    old = replace(old, reference_origin={k: v for k, v in old.reference_origin.items() if k != "velocities"})
    _store(noise, "atomic_beam_jumps", [clean, old, _row("atomic_beam_jumps", "sigma=0", 0, 0.95, 4e7, 0.0)])
    assert main(["ablate", "compare", "root-noise", "--root", str(noise)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{noise}: field '--root'" in err[0], err
    assert (
        "the root-noise runs of atomic_beam_jumps were made with 2 noise models (i.i.d. per frame, velocities "
        "kept clean; i.i.d. per frame, velocities recomputed)" in err[0]
    )
    assert not (noise / "paper_table.md").exists()


def test_pi1_runs_of_another_budget_are_not_the_sigma_0_cells(tmp_path, capsys):
    """A 100 M pi1 beside 50 M noisy runs would plot the budget, not the noise: one line naming both."""
    from dataclasses import replace

    from egohtr_rl.cli import main

    noise, contact = tmp_path / "root_noise", tmp_path / "contact"
    short = [replace(_row("atomic_beam_jumps", "sigma=0.05", k, 0.8, 5e7, 0.05), env_steps=50_000_000) for k in (0, 1)]
    _store(noise, "atomic_beam_jumps", short)
    _store(contact, "atomic_beam_jumps", [_row("atomic_beam_jumps", PI1, 0, 0.95, 4e7)])
    assert main(["ablate", "compare", "root-noise", "--root", str(noise), "--contact", str(contact)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{contact}: field '--contact'" in err[0], err
    assert "trained 100,000,000 env steps and its root-noise runs 50,000,000" in err[0]
    assert not (noise / "paper_table.md").exists()
    # with the contact table's budget they are the same cells again
    _store(noise, "atomic_beam_jumps", [_row("atomic_beam_jumps", "sigma=0.1", 0, 0.6, 5e7, 0.1)])
    assert main(["ablate", "compare", "root-noise", "--root", str(noise), "--contact", str(contact)]) == 0
    with open(noise / "paper_table.csv") as f:
        assert [(r["sigma_m"], r["seeds"]) for r in csv.DictReader(f)] == [("0.0", "1"), ("0.05", "2"), ("0.1", "1")]


def test_a_folder_without_stores_is_one_line_naming_the_option(tmp_path, capsys):
    from egohtr_rl.cli import main

    assert main(["ablate", "compare", "contact-reward", "--root", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{tmp_path}: field '--root': no result store below it" in err[0]
    assert list(tmp_path.iterdir()) == []


def test_a_row_read_at_one_of_its_evaluations_is_the_curve_up_to_there():
    """Max SR, Conv (mean of the last three evaluations >= 50 %) and the final SR of the prefix, by hand."""
    from dataclasses import replace

    import pytest

    from egohtr_rl.runner.results import read_at

    ends = [{"phase": "flight 1", "support": "flight", "start_frame": 25, "stop_frame": 47, "ended": 3}]
    row = replace(
        _row("atomic_stones_jumps", PI1, 0, 0.9, 3e7),
        first_frame_ends_by_phase=ends,
        curve_env_steps=[0.0, 1e7, 2e7, 3e7, 4e7, 5e7],
        curve_wall_s=[0.0, 10.0, 20.0, 30.0, 40.0, 50.0],
        curve_success_rate=[0.0, 0.4, 0.6, 0.7, 0.5, 0.9],
    )
    early = read_at(row, 40_000_000)
    # best 0.7 at 3e7; windows: (0, .4, .6) = .33, (.4, .6, .7) = .57 -> Conv at the 4th evaluation, 3e7
    assert (early.best_success_rate, early.env_steps_to_best, early.wall_s_to_best) == (0.7, 3e7, 30.0)
    assert (early.env_steps_to_sr50, early.wall_s_to_sr50) == (3e7, 30.0)
    assert (early.success_rate, early.success_rate_task_reference, early.env_steps, early.wall_s) == (
        0.5,
        0.5,
        40_000_000,
        40.0,
    )
    assert early.curve_success_rate == [0.0, 0.4, 0.6, 0.7, 0.5] and early.bin_success_rate == []
    assert early.first_frame_ends_by_phase is None and read_at(row, 50_000_000).first_frame_ends_by_phase is None
    assert read_at(row, 20_000_000).env_steps_to_sr50 is None  # (0, .4, .6) never reaches 50 %
    noisy = replace(row, reference_origin={"sigma_m": 0.1, "kind": "iid", "corr_time_s": 1.0, "seed": 7})
    assert read_at(noisy, 40_000_000).success_rate_task_reference is None  # only a final evaluation gives it
    with pytest.raises(ValueError, match="no evaluation at 35,000,000 env steps"):
        read_at(row, 35_000_000)


def test_a_longer_pi1_is_read_at_the_noisy_runs_budget_as_the_sigma_0_cells(tmp_path):
    """The stones' contact table ran at the 300 M cap before its calibration; noisy runs at 2x Conv
    (200 M here) take pi1's evaluation at 200 M, not its later, higher Max SR."""
    from dataclasses import replace

    from egohtr_rl.cli import main

    noise, contact = tmp_path / "root_noise", tmp_path / "contact"
    task = "atomic_stones_jumps"
    noisy = [replace(_row(task, "sigma=0.05", k, 0.5, 1e8, 0.05), env_steps=200_000_000) for k in (0, 1)]
    _store(noise, task, noisy)
    pi1 = [
        replace(
            _row(task, PI1, k, sr[-1], 1e8),
            env_steps=300_000_000,
            curve_env_steps=[0.0, 1e8, 2e8, 3e8],
            curve_wall_s=[0.0, 100.0, 200.0, 300.0],
            curve_success_rate=sr,
        )
        for k, sr in enumerate([[0.0, 0.55, 0.6, 0.8], [0.0, 0.5, 0.7, 0.9]])
    ]
    _store(contact, task, pi1)
    assert main(["ablate", "compare", "root-noise", "--root", str(noise), "--contact", str(contact)]) == 0
    with open(noise / "paper_table.csv") as f:
        rows = list(csv.DictReader(f))
    zero = rows[0]
    assert (zero["sigma_m"], zero["seeds"], zero["env_steps"]) == ("0.0", "2", "200000000")
    assert np.isclose(float(zero["max_sr_pct"]), 65.0) and np.isclose(float(zero["max_sr_std_pct"]), 5.0)
    assert np.isclose(float(zero["clean_sr_pct"]), 65.0)  # pi1's SR at 200 M, its clean reference
    assert zero["source"] == "the contact table's pi1, read at its evaluation at 200,000,000 of 300,000,000 env steps"
    assert (rows[1]["sigma_m"], rows[1]["env_steps"], rows[1]["source"]) == ("0.05", "200000000", "root-noise sweep")
    table = (noise / "paper_table.md").read_text()
    assert (
        "| `atomic_stones_jumps` | 0 | 2 | 200.0 M | 65.0 ± 5.0 | 65.0 ± 5.0 | the contact table's pi1, read at"
        in table
    )


def test_the_budget_error_names_the_flags_that_end_at_one_of_pi1s_evaluations(tmp_path, capsys):
    """50 M noisy runs beside pi1 evaluated at 40, 80 and 100 M: the nearest budgets below and above that
    keep the same runs, as flags (the last, partial interval is no such budget)."""
    from dataclasses import replace

    from egohtr_rl.cli import main

    noise, contact = tmp_path / "root_noise", tmp_path / "contact"
    _store(
        noise,
        "atomic_beam_jumps",
        [replace(_row("atomic_beam_jumps", "sigma=0.05", 0, 0.8, 5e7, 0.05), env_steps=50_000_000)],
    )
    pi1 = replace(
        _row("atomic_beam_jumps", PI1, 0, 0.95, 4e7),
        curve_env_steps=[0.0, 4e7, 8e7, 1e8],
        curve_wall_s=[0.0, 1.0, 2.0, 3.0],
        curve_success_rate=[0.0, 0.5, 0.9, 0.95],
    )
    _store(contact, "atomic_beam_jumps", [pi1])
    assert main(["ablate", "compare", "root-noise", "--root", str(noise), "--contact", str(contact)]) == 2
    err = capsys.readouterr().err
    assert "e.g. --steps 40000000 --set ppo.num_evals=2 or --steps 80000000 --set ppo.num_evals=3 (" in err, err


def test_a_budget_at_a_longer_runs_evaluation_evaluates_where_it_did():
    """The schedule against a real run (the beam's pi1 seed 0, 90 M, 20 evaluations, 4,096 envs, one H100)
    and the stones' root-noise budget of the calibrate README against their 300 M contact runs."""
    import json
    from dataclasses import replace
    from pathlib import Path

    from egohtr_rl.train.config import PPOConfig
    from egohtr_rl.train.learner import evaluation_env_steps

    stored = Path(__file__).parents[2] / "docs/results/ablations/contact/atomic_beam_jumps/runs"
    beam = json.loads((stored / "pi1 + contact reward__seed0.json").read_text())["curve_env_steps"]
    ppo = PPOConfig(num_timesteps=90_000_000, num_envs=4096, num_evals=20)
    assert evaluation_env_steps(ppo) == beam and len(beam) == 20
    cap = evaluation_env_steps(replace(ppo, num_timesteps=300_000_000, num_evals=30))
    assert cap[1] == 10_420_224 and cap[-1] == 300_023_808  # 106 iterations of 98,304 env steps apart
    calibrated = evaluation_env_steps(replace(ppo, num_timesteps=229_244_928, num_evals=23))
    assert calibrated == cap[:23] and calibrated[-1] == 22 * 10_420_224


def test_the_sweep_table_shows_no_spread_for_one_seed(tmp_path):
    from egohtr_rl.ablate.results import write_results

    rows = [_row("atomic_beam_jumps", "sigma=0.05", 0, 0.9, 5e7, 0.05)]
    rows += [_row("atomic_beam_jumps", "sigma=0.2", k, 0.1, None, 0.2) for k in (0, 1)]
    rows += [_row("atomic_beam_jumps", "sigma=0.1", k, b, 4e7, 0.1) for k, b in ((0, 0.6), (1, 0.8))]
    write_results(tmp_path, rows, "root noise")
    lines = (tmp_path / "results.md").read_text().splitlines()
    assert lines[2] == "| sigma=0.05 | 1 | 90.00 | 50.00 M | 80.00 |"
    assert lines[3] == "| sigma=0.2 | 2 | 10.00 ± 0.00 | never (2 runs) | 0.00 ± 0.00 |"
    assert lines[4] == "| sigma=0.1 | 2 | 70.00 ± 10.00 | 40.00 ± 0.00 M | 60.00 ± 10.00 |"
    write_results(tmp_path, rows[1:2], "root noise")
    assert "| sigma=0.2 | 1 | 10.00 | never (1 run) | 0.00 |" in (tmp_path / "results.md").read_text()
