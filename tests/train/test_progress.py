"""What a user sees of a run whose output is not a terminal, and the training summary."""

from __future__ import annotations

import io
import re
import time
from pathlib import Path

from egohtr_rl.cli.training import summary_line
from egohtr_rl.train.progress import ProgressLines


def test_progress_lines_come_at_a_steady_interval_also_while_compiling():
    out = io.StringIO()
    lines = ProgressLines("demo", 10_000, 0, every_s=0.05, stream=out)
    time.sleep(0.2)
    compiling = out.getvalue().splitlines()
    assert len(compiling) >= 2 and "demo: 0 of 10,000 env steps (0.0 %)" in compiling[0]
    assert compiling[0].endswith("compiling the first iteration")
    lines.update(2_500, success_rate=0.25, interval_sps=1234.0)
    time.sleep(0.15)
    lines.close()
    last = out.getvalue().splitlines()[-1]
    assert "2,500 of 10,000 env steps (25.0 %)" in last and "training" in last
    assert "SR 25 % at the last evaluation" in last and "1,234 env steps/s over the last interval" in last
    time.sleep(0.15)
    assert out.getvalue().splitlines()[-1] == last  # closed: no more lines


def test_a_budgeted_run_says_how_much_of_its_budget_is_gone():
    """With a wall-clock budget the budget ends the run, so the line counts it (earlier sessions
    included) instead of the step ceiling."""
    out = io.StringIO()
    lines = ProgressLines("demo", 10**9, 5_000, every_s=10.0, stream=out, budget_s=900.0, spent_s=450.0)
    lines.update(7_000)
    line = lines.line()
    lines.close()
    # the session's minutes come from the clock (a stalled machine may show 0.1); the share rounds to
    # 50 % for up to 4.5 s of it
    budget = r"demo: 7,000 env steps, 50 % of the 15-min budget"
    assert re.fullmatch(budget + r", \d+\.\d min in this session, training", line)
    assert "1,000,000,000" not in line
    spent = ProgressLines("demo", 10, 0, every_s=10.0, stream=out, budget_s=60.0, spent_s=75.0)
    assert "100 % of the 1-min budget" in spent.line()  # a resume past its budget says 100 %, not more
    spent.close()


def test_the_summary_names_each_speed_and_keeps_one_order():
    fresh = {
        "success_rate": 0.5,
        "steps_per_s": 11.2,
        "interval_steps_per_s": 295.0,
        "env_steps": 3072,
        "wall_s": 300.0,
    }
    resumed = dict(reversed(list(fresh.items())))  # a checkpoint's metrics come back in another order
    line = summary_line(Path("runs/x"), fresh)
    assert line == summary_line(Path("runs/x"), resumed)
    assert line == (
        "run runs/x: env steps 3,072, SR (first frame, noisy starts) 50.0%, training wall-clock (s) 300, "
        "env steps/s this session, compilation included 11, env steps/s over the last interval 295"
    )


def test_the_bin_plot_says_why_bins_have_no_bar():
    from egohtr_rl.train.eval_report import bins_note

    assert bins_note(12, 12) == "all 12 bins scored"
    assert bins_note(2, 12).startswith("2 of 12 bins scored: no episode started in the others")
