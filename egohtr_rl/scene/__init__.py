"""Terrain from scene meshes: loading, convex pieces, heights and the MjSpec geoms."""
