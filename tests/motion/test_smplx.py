"""SMPL-X npz through the smplx package, against an independent rigid forward kinematics."""

from __future__ import annotations

import numpy as np
import pytest

from egohtr_rl.errors import InputError
from egohtr_rl.motion.rotations import rotvec_to_matrix
from egohtr_rl.motion.smplx_npz import NUM_JOINTS, load_smplx_npz

pytest.importorskip("smplx")
pytest.importorskip("torch")

NUM_VERTICES = 10475  # smplx's extra joints index fixed vertex ids, so the count must be SMPL-X's
# A valid kinematic tree for 55 joints (SMPL-X's body part; hands hang off the wrists).
PARENTS = np.array(
    [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 15, 15, 15] + [20] * 15 + [21] * 15
)


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    """A synthetic model in SMPL-X's npz layout: joints regressed exactly from vertices 0..54."""
    rng = np.random.default_rng(0)
    root = tmp_path_factory.mktemp("smplx_models")
    (root / "smplx").mkdir()
    v_template = rng.normal(size=(NUM_VERTICES, 3)) * 0.3
    j_reg = np.zeros((NUM_JOINTS, NUM_VERTICES))
    j_reg[np.arange(NUM_JOINTS), np.arange(NUM_JOINTS)] = 1.0
    weights = np.zeros((NUM_VERTICES, NUM_JOINTS))
    weights[np.arange(NUM_VERTICES), np.arange(NUM_VERTICES) % NUM_JOINTS] = 1.0
    np.savez(
        root / "smplx" / "SMPLX_NEUTRAL.npz",
        v_template=v_template,
        f=np.array([[0, 1, 2]]),
        J_regressor=j_reg,
        weights=weights,
        kintree_table=np.stack([np.where(PARENTS < 0, 2**32 - 1, PARENTS), np.arange(NUM_JOINTS)]).astype(np.int64),
        shapedirs=np.zeros((NUM_VERTICES, 3, 310), np.float32),
        posedirs=np.zeros((NUM_VERTICES, 3, 486), np.float32),
        hands_componentsl=np.eye(45),
        hands_componentsr=np.eye(45),
        hands_meanl=np.zeros(45),
        hands_meanr=np.zeros(45),
        lmk_faces_idx=np.zeros(51, np.int64),
        lmk_bary_coords=np.full((51, 3), 1 / 3),
        dynamic_lmk_faces_idx=np.zeros((79, 17), np.int64),
        dynamic_lmk_bary_coords=np.full((79, 17, 3), 1 / 3),
    )
    return root, v_template[:NUM_JOINTS]


def rigid_fk(rest: np.ndarray, poses: np.ndarray, trans: np.ndarray) -> np.ndarray:
    t = poses.shape[0]
    rot = rotvec_to_matrix(poses.reshape(t, NUM_JOINTS, 3))
    world_r = np.zeros_like(rot)
    pos = np.zeros((t, NUM_JOINTS, 3))
    for j, p in enumerate(PARENTS):
        if p < 0:
            world_r[:, j], pos[:, j] = rot[:, j], rest[j]
        else:
            world_r[:, j] = world_r[:, p] @ rot[:, j]
            pos[:, j] = pos[:, p] + np.einsum("tij,j->ti", world_r[:, p], rest[j] - rest[p])
    return pos + trans[:, None]


def write_clip(path, t=4, seed=1, **overrides):
    rng = np.random.default_rng(seed)
    data = {
        "poses": rng.normal(size=(t, NUM_JOINTS * 3)) * 0.3,
        "trans": rng.normal(size=(t, 3)),
        "betas": np.zeros(10),
        "mocap_frame_rate": np.array(60.0),
        "gender": np.array("neutral"),
    }
    data.update(overrides)
    np.savez(path, **{k: v for k, v in data.items() if v is not None})
    return data


def test_joint_positions_match_independent_fk(tiny_model, tmp_path):
    model_dir, rest = tiny_model
    clip = write_clip(tmp_path / "clip.npz")
    m = load_smplx_npz(tmp_path / "clip.npz", model_dir)
    assert (
        m.fps == 60.0
        and m.pos_w.shape == (4, NUM_JOINTS, 3)
        and m.joint_names[:3] == ("pelvis", "left_hip", "right_hip")
    )
    # the regressed rest joints are the template vertices; smplx re-centres nothing else
    np.testing.assert_allclose(m.pos_w, rigid_fk(rest, clip["poses"], clip["trans"]), atol=1e-4)


def test_mocap_framerate_spelling_and_split_pose_keys(tiny_model, tmp_path):
    model_dir, rest = tiny_model
    rng = np.random.default_rng(3)
    root, body = rng.normal(size=(2, 3)) * 0.2, rng.normal(size=(2, 63)) * 0.2
    np.savez(
        tmp_path / "c.npz", root_orient=root, pose_body=body, trans=np.zeros((2, 3)), mocap_framerate=np.array(30.0)
    )
    m = load_smplx_npz(tmp_path / "c.npz", model_dir)
    full = np.hstack([root, body, np.zeros((2, 99))])
    assert m.fps == 30.0
    np.testing.assert_allclose(m.pos_w, rigid_fk(rest, full, np.zeros((2, 3))), atol=1e-4)


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"mocap_frame_rate": None}, "mocap_frame_rate"),
        ({"trans": None}, "trans"),
        ({"poses": np.zeros((4, 10))}, "poses"),
    ],
)
def test_bad_smplx_inputs(tiny_model, tmp_path, overrides, field):
    write_clip(tmp_path / "bad.npz", **overrides)
    with pytest.raises(InputError) as err:
        load_smplx_npz(tmp_path / "bad.npz", tiny_model[0])
    assert f"field '{field}'" in str(err.value) and "bad.npz" in str(err.value)


def test_missing_model_path_is_a_clear_error(tmp_path):
    write_clip(tmp_path / "c.npz")
    with pytest.raises(InputError, match="--smplx-model"):
        load_smplx_npz(tmp_path / "c.npz", None)
