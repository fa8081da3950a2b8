"""Terrains fitted to a clip's footholds: every landing is supported at the terrain's height, the clip
is lifted onto it, and clips the fit cannot serve are refused with the reason."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from egohtr_rl.errors import InputError
from egohtr_rl.g1motion.robot_io import read_npz
from egohtr_rl.scene import fitted
from tests.conftest import DEMO


@pytest.fixture(scope="module")
def jumps():
    return read_npz(DEMO / "flat_cmu_01_01_g1.npz")  # two-footed hops along -y, then back


def top_height_at(mesh: trimesh.Trimesh, xy: np.ndarray) -> np.ndarray:
    """Terrain height under each xy (-inf where a ray from above misses)."""
    origins = np.column_stack([xy, np.full(len(xy), 10.0)])
    loc, idx, _ = mesh.ray.intersects_location(origins, np.tile([0.0, 0.0, -1.0], (len(xy), 1)))
    out = np.full(len(xy), -np.inf)
    np.maximum.at(out, idx, loc[:, 2])
    return out


def test_footholds_are_the_stances_of_each_foot(jumps):
    holds = fitted.footholds(jumps)
    assert [h.frames[0] for h in holds] == sorted(h.frames[0] for h in holds)
    k = jumps.body_index("left_ankle_roll_link")
    first_left = next(h for h in holds if h.foot == "left_ankle_roll_link")
    a, b = first_left.frames
    assert jumps.contact[a:b, 0].all() and (a == 0 or not jumps.contact[a - 1, 0])
    np.testing.assert_allclose(first_left.pos_w, jumps.body_pos_w[a:b, k].mean(0))


def test_stones_support_every_landing_and_leave_gaps(jumps):
    mesh, clip = fitted.stones_under_footholds(jumps, height_m=0.3, stone_m=0.35)
    holds = fitted.footholds(jumps)
    xy = np.array([h.pos_w[:2] for h in holds])
    np.testing.assert_allclose(top_height_at(mesh, xy), 0.3, atol=1e-9)
    np.testing.assert_allclose(clip.body_pos_w - jumps.body_pos_w, np.broadcast_to([0, 0, 0.3], jumps.body_pos_w.shape))
    stones = mesh.split(only_watertight=False)
    assert len(stones) >= 2
    # between consecutive landings on different stones the pelvis flies over open floor
    pelvis = jumps.body_pos_w[:, jumps.body_index("pelvis"), :2]
    assert np.isneginf(top_height_at(mesh, pelvis)).any()


def test_beam_is_straight_narrow_and_under_every_landing(jumps):
    mesh, clip = fitted.beam_under_path(jumps, height_m=0.25)
    xy = np.array([h.pos_w[:2] for h in fitted.footholds(jumps)])
    np.testing.assert_allclose(top_height_at(mesh, xy), 0.25, atol=1e-9)
    assert len(mesh.split(only_watertight=False)) == 1 and min(mesh.extents[:2]) <= 0.45 + 1e-9
    with pytest.raises(InputError, match="a beam is at most 0.2 m wide"):
        fitted.beam_under_path(jumps, max_width_m=0.2)


def test_stairs_put_landing_k_on_step_k(jumps):
    rise = 0.12
    mesh, clip = fitted.stairs_under_hops(jumps, rise_m=rise)
    stances = fitted._stances(jumps)
    n_steps = len(mesh.split(only_watertight=False))
    assert n_steps >= 2 and clip.num_frames == stances[n_steps][1]  # ends with the last landing going on
    ankles = [clip.body_index(b) for b in ("left_ankle_roll_link", "right_ankle_roll_link")]
    for k, (a, b, _, feet) in enumerate(stances[: n_steps + 1]):
        want = 0.0 if k == 0 else k * rise
        if k:  # every foothold of the landing, not only their mean
            np.testing.assert_allclose(top_height_at(mesh, feet[:, :2]), want, atol=1e-9)
        lift = clip.body_pos_w[a:b, ankles, 2] - jumps.body_pos_w[a:b, ankles, 2]
        np.testing.assert_allclose(lift, want, atol=1e-9)
    dz = clip.body_pos_w[:, 0, 2] - jumps.body_pos_w[: clip.num_frames, 0, 2]
    assert np.all(np.diff(dz) >= -1e-12) and np.abs(np.diff(dz)).max() < rise / 3  # eased in flight, never down
    vz = clip.body_lin_vel_w[:, 0, 2] - jumps.body_lin_vel_w[: clip.num_frames, 0, 2]
    np.testing.assert_allclose(vz, np.gradient(dz, 1 / clip.fps), atol=1e-9)


def test_stairs_refuse_a_walking_clip():
    with pytest.raises(
        InputError, match=r"field 'contact': frames 0-\d+: the feet stand apart along the path \(walking\)"
    ):
        fitted.stairs_under_hops(read_npz(DEMO / "climb_box_up_g1.npz"))
