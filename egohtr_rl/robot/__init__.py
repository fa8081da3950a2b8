"""The Unitree G1 model: Menagerie lookup, names, PD gains and the project's MjSpec variants."""
