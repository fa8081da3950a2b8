"""One line per run directory under the given folders: SR, SR over the bins, noise-free end frame, what
ended the first-frame episodes, env steps and the last interval's env steps/s (for a device call's log)."""

from __future__ import annotations

import json
import sys
from pathlib import Path


def line(run: Path) -> str:
    e = json.loads((run / "eval.json").read_text())
    return (
        f"{run.name}: SR {100 * e.get('success_rate', 0):.1f} %, bins {100 * e.get('success_rate_all_bins', 0):.1f} %, "
        f"noise-free to frame {e.get('noise_free_end_frame', 0):.0f}, mean frame {e.get('mean_end_frame', 0):.0f}, "
        f"ended by {e.get('terminations_first_frame')}, {e.get('env_steps', 0):,.0f} env steps, "
        f"{e.get('interval_steps_per_s', 0):,.0f} /s"
    )


if __name__ == "__main__":
    for root in map(Path, sys.argv[1:]):
        for run in sorted(p.parent for p in root.glob("**/eval.json")):
            print(line(run))
