#!/usr/bin/env python3
"""The combined env steps/s of the runs of one sweep or queue directory, trained at once on a device
(issue 53: several runs packed on one GPU against one big run): every run's env steps so far, summed,
over the span from the first run's start to the last one's latest record. Each run's start is its
config.json's first segment (``started_utc``); its end, that start plus the last metrics row's
``wall_s``, so a run resumed in a later process counts as one. Prints one line per run and the total.

``--since-utc T`` counts only what each run trained from its first segment that started at T or later
(a sweep resumed on another machine, a day later: the runs it carried count from their resume, at their
checkpoint's step and training wall-clock); runs with no such segment are left out.

    python benchmarks/sweep_throughput.py SWEEP_DIR [--since-utc 2026-12-24T13:00:00+00:00]
"""

from __future__ import annotations

import json
import sys
from datetime import datetime
from pathlib import Path

from egohtr_rl.train.metrics_file import read_metrics


def _segment_start(segments: list[dict], since_s: float | None) -> dict | None:
    """The first segment that started at ``since_s`` or later (any segment when None)."""
    for segment in segments:
        if "started_utc" not in segment:
            continue
        if since_s is None or datetime.fromisoformat(segment["started_utc"]).timestamp() >= since_s:
            return segment
    return None


def run_spans(root: Path, since_s: float | None = None) -> list[dict]:
    """Per run under ``root`` with a metrics row: name, device, start (s since the epoch), end, env steps
    (from its first segment that started at ``since_s`` or later; see the module's docstring)."""
    spans = []
    for metrics in sorted(root.glob("**/metrics.csv")):
        run = metrics.parent
        rows = read_metrics(run)
        if not rows or not (run / "config.json").exists():
            continue
        segments = json.loads((run / "config.json").read_text()).get("segments") or []
        segment = _segment_start(segments, since_s)
        if segment is None:
            continue
        start = datetime.fromisoformat(segment["started_utc"]).timestamp()
        step0 = float(segment.get("start_step", 0))
        # the wall-clock summed over the earlier segments: the metrics row of the checkpoint resumed from
        before = [r for r in rows if float(r["env_steps"]) <= step0] if step0 > 0 else []
        wall0 = float(before[-1]["wall_s"]) if before else 0.0
        last = rows[-1]
        spans.append(
            {
                "run": str(run.relative_to(root)),
                "device": segments[-1].get("device", "?"),
                "start_s": start,
                "end_s": start + float(last["wall_s"]) - wall0,
                "env_steps": float(last["env_steps"]) - step0,
                "interval_steps_per_s": float(last.get("interval_steps_per_s") or 0.0),
            }
        )
    return spans


def combined(spans: list[dict]) -> dict:
    """The sweep's env steps over its span, and how many runs overlapped at most."""
    t0, t1 = min(s["start_s"] for s in spans), max(s["end_s"] for s in spans)
    events = sorted([(s["start_s"], 1) for s in spans] + [(s["end_s"], -1) for s in spans])
    at_once = peak = 0
    for _, step in events:
        at_once += step
        peak = max(peak, at_once)
    steps = sum(s["env_steps"] for s in spans)
    return {
        "runs": len(spans),
        "most_at_once": peak,
        "env_steps": steps,
        "span_s": t1 - t0,
        "env_steps_per_s": steps / max(t1 - t0, 1e-9),
    }


def main(argv: list[str]) -> int:
    since_s = None
    if len(argv) == 3 and argv[1] == "--since-utc":
        try:
            since_s = datetime.fromisoformat(argv[2]).timestamp()
        except ValueError:
            print(f"--since-utc {argv[2]!r}: expected an ISO time such as 2026-12-24T13:00:00+00:00", file=sys.stderr)
            return 2
        argv = argv[:1]
    if len(argv) != 1:
        print(__doc__.strip().splitlines()[-1].strip(), file=sys.stderr)
        return 2
    root = Path(argv[0])
    if not root.is_dir():
        print(f"{root}: not a directory (expected a sweep or queue directory of run folders)", file=sys.stderr)
        return 2
    spans = run_spans(root, since_s)
    if not spans:
        print(f"{root}: no run with a metrics row yet")
        return 0
    for s in spans:
        print(
            f"{s['run']}: {s['env_steps'] / 1e6:.1f} M env steps in {s['end_s'] - s['start_s']:.0f} s, "
            f"{s['interval_steps_per_s'] / 1e3:.0f} k env steps/s over its last interval ({s['device']})"
        )
    c = combined(spans)
    print(
        f"combined: {c['runs']} runs (at most {c['most_at_once']} at once), {c['env_steps'] / 1e6:.1f} M env "
        f"steps in {c['span_s']:.0f} s = {c['env_steps_per_s'] / 1e3:.0f} k env steps/s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
