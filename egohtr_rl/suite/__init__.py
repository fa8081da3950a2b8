"""An expert for every clip: the benchmark suite's tasks (``build``) and its per-task results table (``summary``)."""
