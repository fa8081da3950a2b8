"""Named override sets for ``egohtr-rl train``."""

import tomllib

# A CPU smoke run: compiles the whole pipeline and takes a few PPO updates (CI), on MuJoCo's C physics
# (tests/envs checks MJX itself; `--smoke --set env.physics="jax"` smokes MJX).
SMOKE = {
    "ppo": {
        "num_timesteps": 2048,
        "num_envs": 8,
        "num_minibatches": 2,
        "unroll_length": 8,
        "num_updates_per_batch": 1,
        "num_evals": 3,
        "eval_envs": 4,
        "policy_hidden": [32, 32],
        "value_hidden": [32, 32],
    },
    "env": {"max_episode_s": 2.0, "physics": "native"},
}

# Training on a CPU: MuJoCo's C physics on every core this process may use, and a batch, networks
# and evaluation sized for a few cores (measured on a 2-core machine: docs/results/throughput/).
CPU = {
    "ppo": {
        "num_envs": 256,
        "policy_hidden": [256, 128, 128],
        "value_hidden": [256, 128, 128],
        "eval_envs": 64,
        "num_evals": 20,
    },
    "env": {"physics": "native"},
}


def parse_set(items: list[str]) -> dict:
    """``section.key=value`` pairs (value as TOML) -> nested overrides."""

    out: dict = {}
    for item in items:
        key, _, value = item.partition("=")
        parts = key.split(".")
        if len(parts) < 2 or not value:
            raise ValueError(f"--set expects section.key=value, got {item!r}")
        node = out
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = tomllib.loads(f"v = {value}")["v"]
    return out


def merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = merge(out.get(k, {}), v) if isinstance(v, dict) else v
    return out
