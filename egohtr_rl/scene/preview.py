"""Top-down preview: the heightmap with the clip's root path and footholds."""

from __future__ import annotations

from pathlib import Path

from egohtr_rl.plots import pyplot, save_figure
from egohtr_rl.robot import g1
from egohtr_rl.scene.heightmap import Heightmap


def write_preview(path: Path, hm: Heightmap, motion=None) -> Path:
    plt = pyplot()

    ny, nx = hm.shape
    extent = [
        hm.origin_w[0],
        hm.origin_w[0] + (nx - 1) * hm.resolution_m,
        hm.origin_w[1],
        hm.origin_w[1] + (ny - 1) * hm.resolution_m,
    ]
    fig, ax = plt.subplots(figsize=(7, 7 * ny / max(nx, 1) + 0.8))
    im = ax.imshow(hm.heights_m, origin="lower", extent=extent, cmap="terrain")
    fig.colorbar(im, ax=ax, label="height (m)", shrink=0.8)
    if motion is not None:
        root = motion.root_pos_w
        ax.plot(root[:, 0], root[:, 1], "k-", lw=1.5, label="root path")
        for side, (foot, colour) in enumerate(zip(g1.FOOT_BODIES, ("tab:red", "tab:blue"))):
            p = motion.body_pos_w[motion.contact[:, side], motion.body_index(foot)]
            ax.scatter(p[:, 0], p[:, 1], s=6, c=colour, label=f"{foot.split('_')[0]} foothold")
        ax.legend(loc="upper right", fontsize=8)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal")
    return save_figure(fig, path)
