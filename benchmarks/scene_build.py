#!/usr/bin/env python3
"""Scene build on a generated ~1-million-face rough terrain: crop to a clip-sized footprint,
simplify, convexify (coacd) and bake the heightmap. Prints time, peak memory and the machine."""

from __future__ import annotations

import argparse
import os
import platform
import resource
import time

from egohtr_rl.scene.build import Footprint, SceneOptions, build_terrain
from egohtr_rl.scene.convex import ConvexOptions
from egohtr_rl.scene.procedural import rough_ground


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--faces", type=int, default=1_000_000)
    parser.add_argument("--size", type=float, default=20.0, help="terrain side, m")
    parser.add_argument("--footprint", type=float, default=4.0, help="clip footprint side, m")
    parser.add_argument("--threshold", type=float, default=0.02, help="coacd concavity threshold")
    args = parser.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    t0 = time.perf_counter()
    mesh = rough_ground(args.size, args.faces)
    t_gen = time.perf_counter() - t0
    print(
        f"generated {len(mesh.faces):,} faces over {args.size:g} x {args.size:g} m in {t_gen:.1f} s (peak RSS "
        f"{peak_rss_mb():.0f} MB)"
    )
    half = args.footprint / 2
    fp = Footprint((-half, -half), (half, half), float(mesh.bounds[0, 2]), float(mesh.bounds[1, 2]) + 0.8)
    steps = []
    t1 = time.perf_counter()
    print(f"crop to a {args.footprint:g} m footprint, coacd threshold {args.threshold}")
    options = SceneOptions(convex=ConvexOptions(threshold=args.threshold))
    terrain = build_terrain(mesh, fp, options, progress=lambda s: steps.append((s, time.perf_counter())))
    total = time.perf_counter() - t1
    marks = [t1] + [t for _, t in steps] + [t1 + total]
    for (name, _), a, b in zip(steps, marks[1:], marks[2:]):
        print(f"  {name:22s}{b - a:8.2f} s")
    print("(peak RSS is the process maximum, generation included)")
    r = terrain.report
    print(f"build: {total:.1f} s, peak RSS {peak_rss_mb():.0f} MB")
    print(
        f"cropped {r['cropped_faces']:,} faces -> {r['pieces']} pieces, {r['total_vertices']} vertices; volume IoU "
        f"{r['volume_iou']},"
        " surface deviation mean/max "
        f"{r['surface_deviation_mean_m'] * 1e3:.1f}/{r['surface_deviation_max_m'] * 1e3:.1f} mm,"
        f" heightmap error p95 {r['heightmap_error_p95_m'] * 1e3:.1f} mm"
    )


if __name__ == "__main__":
    main()
