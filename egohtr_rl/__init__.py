"""egohtr-rl: human motion on rough terrain -> Unitree G1 reference motions, terrain and policies."""

__version__ = "0.1.0"
