"""Training a per-clip expert with brax's PPO, evaluation and run directories."""
