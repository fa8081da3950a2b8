"""Where the first-frame episodes ended, by the reference's support phase: the counts, the line the
CLI prints and the plot."""

from __future__ import annotations

import imageio.v3 as iio
import numpy as np

from egohtr_rl.motion.phases import support_phases
from egohtr_rl.train.eval_report import ends_by_phase, ends_line, plot_ends

# both 0-9, flight 10-14, both 15-29 (frames at 10 fps)
CONTACT = np.array([[1, 1]] * 10 + [[0, 0]] * 5 + [[1, 1]] * 15, float)


def episode(group: str, end: int, termination: str | None) -> dict:
    return {"group": group, "start_frame": 0, "end_frame": end, "termination": termination}


EPISODES = [
    episode("first_frame", 11, "anchor_height"),
    episode("first_frame", 14, "end_effector_height"),
    episode("first_frame", 15, "anchor_height"),  # the landing's first frame: the stance after the flight
    episode("first_frame", 29, None),  # reached the end: not counted
    episode("first_frame", 29, None),
    episode("bin", 11, "anchor_height"),  # another group: not counted
    episode("noise_free", 12, "anchor_height"),
]


def test_the_early_ends_of_the_first_frame_episodes_per_phase():
    rows = ends_by_phase(EPISODES, support_phases(CONTACT))
    assert rows == [
        {"phase": "both 1", "support": "both", "start_frame": 0, "stop_frame": 10, "ended": 0, "terminations": {}},
        {
            "phase": "flight 1",
            "support": "flight",
            "start_frame": 10,
            "stop_frame": 15,
            "ended": 2,
            "terminations": {"anchor_height": 1, "end_effector_height": 1},
        },
        {
            "phase": "both 2",
            "support": "both",
            "start_frame": 15,
            "stop_frame": 30,
            "ended": 1,
            "terminations": {"anchor_height": 1},
        },
    ]
    assert ends_by_phase(EPISODES, support_phases(CONTACT), group="bin")[1]["ended"] == 1
    assert ends_line(rows) == (
        "first-frame episodes ended, by the reference's support phase: "
        "flight 1 (frames 10-14) 2, both 2 (frames 15-29) 1"
    )
    assert ends_line(ends_by_phase(EPISODES[3:5], support_phases(CONTACT))).endswith(": none")


def test_the_plot_of_the_ends_is_written(tmp_path):
    path = plot_ends(EPISODES, support_phases(CONTACT), 10.0, tmp_path / "ends.png", "run: ends")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    height, width = iio.imread(path).shape[:2]
    assert width >= 600 and height >= 300
    # no early end: the plot still draws the phases
    assert plot_ends(EPISODES[3:5], support_phases(CONTACT), 10.0, tmp_path / "none.png", "run").stat().st_size > 0
