"""Progress lines for a training run whose output is not a terminal (a log file, nohup, CI), where
tqdm's bar hides itself: one line every ``every_s`` seconds from a background thread, so that the
minutes of the first compilation are not silent either."""

from __future__ import annotations

import sys
import threading
import time

PROGRESS_EVERY_S = 30.0


class ProgressLines:
    """``budget_s``: the run's wall-clock budget (``train --time-budget-min``), of which earlier sessions
    spent ``spent_s``; with one, a line says how much of it is gone, since the budget ends the run."""

    def __init__(
        self,
        name: str,
        total_steps: int,
        start_step: int,
        every_s: float = PROGRESS_EVERY_S,
        stream=None,
        budget_s: float | None = None,
        spent_s: float = 0.0,
    ):
        self.name, self.total = name, total_steps
        self.budget_s, self.spent_s = budget_s, spent_s
        self.stream = stream or sys.stderr
        self.status = {"step": start_step, "phase": "compiling the first iteration", "sr": None, "sps": None}
        self.t0 = time.perf_counter()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, args=(every_s,), daemon=True)
        self._thread.start()

    def update(self, step: int, success_rate: float | None = None, interval_sps: float | None = None) -> None:
        self.status.update(step=step, phase="training")
        if success_rate is not None:
            self.status["sr"] = success_rate
        if interval_sps is not None:
            self.status["sps"] = interval_sps

    def line(self) -> str:
        s = self.status
        session_s = time.perf_counter() - self.t0
        if self.budget_s:
            used = min((self.spent_s + session_s) / self.budget_s, 1.0)
            budget = f"{100 * used:.0f} % of the {self.budget_s / 60:.3g}-min budget"
            head = f"{self.name}: {s['step']:,} env steps, {budget}"
        else:
            head = f"{self.name}: {s['step']:,} of {self.total:,} env steps ({100 * s['step'] / self.total:.1f} %)"
        parts = [head, f"{session_s / 60:.1f} min in this session", s["phase"]]
        if s["sr"] is not None:
            parts.append(f"SR {100 * s['sr']:.0f} % at the last evaluation")
        if s["sps"] is not None:
            parts.append(f"{s['sps']:,.0f} env steps/s over the last interval")
        return ", ".join(parts)

    def _loop(self, every_s: float) -> None:
        while not self._stop.wait(every_s):
            print(self.line(), file=self.stream, flush=True)

    def close(self) -> None:
        self._stop.set()


def progress_lines(
    name: str, total_steps: int, start_step: int, progress: bool, budget_s: float | None = None, spent_s: float = 0.0
) -> ProgressLines | None:
    """A ``ProgressLines`` when progress is wanted and stderr is not a terminal (else tqdm's bar shows)."""
    if not progress or sys.stderr.isatty():
        return None
    return ProgressLines(name, total_steps, start_step, budget_s=budget_s, spent_s=spent_s)
