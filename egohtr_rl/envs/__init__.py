"""The MJX tracking environment: pure JAX, brax's reset/step interface."""
