"""The paper's two results, as its text reports them (5 seeds, mean ± std), and which of our tasks
stands for each of its atomic motions (issue 53; docs/ablations.md)."""

from __future__ import annotations

from egohtr_rl.ablate.sweeps import CONTACT_ARMS

# Table 3, atomic motions: Max SR (%) and Conv (1e8 env steps to SR 50 % on a sliding window), as
# (mean, std) per arm; pi0 tracks only, pi1 adds the temporal foot-contact reward
PAPER_CONTACT = {
    "Flat": {"pi0": ((99.0, 0.1), (0.90, 0.01)), "pi1": ((99.0, 0.1), (0.84, 0.01))},
    "Box up": {"pi0": ((89.0, 0.1), (1.23, 0.07)), "pi1": ((90.0, 0.2), (1.08, 0.02))},
    "Beam": {"pi0": ((96.0, 0.1), (0.82, 0.02)), "pi1": ((96.0, 0.1), (0.75, 0.02))},
    "Stepping stones": {"pi0": ((67.0, 1.0), (7.14, 0.65)), "pi1": ((72.0, 1.0), (5.72, 0.21))},
}
# our task (its name) for each of the paper's motions: the first-step window of the demo for the box
# up, the suite's atomic windows for the rest
TASK_MOTIONS = {
    "atomic_flat_jumps": "Flat",
    "climb_box_up_first_step": "Box up",
    "atomic_beam_jumps": "Beam",
    "atomic_stones_jumps": "Stepping stones",
}
# the arm names of egohtr_rl.ablate.sweeps.CONTACT_ARMS, by the paper's policy names
ARM_POLICIES = dict(zip((name for name, _ in CONTACT_ARMS), ("pi0", "pi1")))
# the precision figure: training tolerates root-position noise up to about this sigma ...
PAPER_TOLERATED_SIGMA_M = 0.05
# ... and collapses above this one, on the beam and the stepping stones alike
PAPER_COLLAPSE_SIGMA_M = 0.1
