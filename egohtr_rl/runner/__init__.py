"""Queues of training runs shared by `egohtr-rl train TASK...` and `egohtr-rl ablate`."""
