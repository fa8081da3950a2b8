import pickle
from pathlib import Path

import numpy as np
import pytest

from egohtr_rl.errors import InputError
from egohtr_rl.g1motion.convert import convert_g1_motion
from egohtr_rl.g1motion.detect import detect_format
from egohtr_rl.g1motion.robot_io import read_npz, write_lafan_csv, write_npz
from egohtr_rl.robot import g1

DEMO = Path(__file__).resolve().parents[2] / "assets" / "demo" / "climb_box_up_g1.npz"


@pytest.fixture(scope="module")
def demo():
    return read_npz(DEMO)


def write_holosoma(path, motion, with_names=True):
    """holosoma/OmniRetarget layout: root inside joint_pos, bodies shuffled with a 'world' body, no contacts;
    with names, the joint columns are shuffled too (without, they are in Unitree SDK order)."""
    rng = np.random.default_rng(0)
    cols = rng.permutation(len(motion.joint_names)) if with_names else np.arange(len(motion.joint_names))
    joint_pos = np.hstack([motion.root_pos_w, motion.root_quat_w, motion.joint_pos[:, cols]])
    joint_vel = np.hstack([motion.body_lin_vel_w[:, 0], motion.body_ang_vel_w[:, 0], motion.joint_vel[:, cols]])
    order = rng.permutation(len(motion.body_names))
    t = motion.num_frames
    arrays = dict(
        fps=np.array(motion.fps),
        joint_pos=joint_pos,
        joint_vel=joint_vel,
        body_names=np.array(["world"] + [motion.body_names[i] for i in order]),
        body_pos_w=np.concatenate([np.zeros((t, 1, 3)), motion.body_pos_w[:, order]], 1),
    )
    if with_names:
        arrays["joint_names"] = np.array([motion.joint_names[i] for i in cols])
    np.savez(path, **arrays)


def assert_same(a, b):
    assert a.num_frames == b.num_frames and a.fps == b.fps
    jp = g1.reorder(b.joint_pos, b.joint_names, a.joint_names)
    assert np.abs(jp - a.joint_pos).max() < 1e-5
    bp = b.body_pos_w[:, [b.body_index(n) for n in a.body_names]]
    assert np.abs(bp - a.body_pos_w).max() < 1e-3


def test_lafan_csv_round_trip(tmp_path, demo):
    # LAFAN1 files are 30 fps; written at the clip's 50 fps here so that resampling is the identity
    write_lafan_csv(tmp_path / "clip.csv", demo)
    out = convert_g1_motion(tmp_path / "clip.csv", fps=50.0)
    assert out.format == "lafan_csv" and out.contacts_derived and not out.has_terrain_transform
    write_npz(tmp_path / "back.npz", out.motion)
    assert_same(demo, read_npz(tmp_path / "back.npz"))


def test_lafan_csv_defaults_to_30_fps_and_resamples_to_50(tmp_path, demo):
    write_lafan_csv(tmp_path / "clip.csv", demo)
    out = convert_g1_motion(tmp_path / "clip.csv").motion
    assert out.fps == 50.0
    assert out.num_frames == int((demo.num_frames - 1) / 30 * 50) + 1


@pytest.mark.parametrize("with_names", [True, False])
def test_holosoma_npz_round_trip(tmp_path, demo, with_names):
    write_holosoma(tmp_path / "clip.npz", demo, with_names)
    out = convert_g1_motion(tmp_path / "clip.npz")
    assert out.format == "holosoma_npz" and out.contacts_derived
    write_npz(tmp_path / "back.npz", out.motion)
    assert_same(demo, read_npz(tmp_path / "back.npz"))


def test_own_npz_keeps_its_contacts_and_transform(demo):
    out = convert_g1_motion(DEMO)
    assert out.format == "project_npz" and not out.contacts_derived and out.has_terrain_transform
    assert np.array_equal(out.motion.contact, demo.contact)
    assert np.allclose(out.motion.terrain_transform_w, demo.terrain_transform_w)
    assert_same(demo, out.motion)


def test_synthetic_gmr_pickle_converts(tmp_path, demo):
    sdk = g1.reorder(demo.joint_pos, demo.joint_names, g1.SDK_JOINT_ORDER)
    q = demo.root_quat_w
    clip = {
        "fps": 50,
        "root_pos": demo.root_pos_w,
        "root_rot": np.hstack([q[:, 1:], q[:, :1]]),
        "dof_pos": sdk,
        "local_body_pos": None,
        "link_body_list": None,
    }
    with open(tmp_path / "clip.pkl", "wb") as f:
        pickle.dump(clip, f)
    out = convert_g1_motion(tmp_path / "clip.pkl")
    assert out.format == "gmr_pickle" and out.contacts_derived
    assert_same(demo, out.motion)
    assert out.motion.contact[0].all()  # derived, not all-false: the clip starts standing on the floor


def _gmr(tmp_path, **changes):
    clip = {
        "fps": 30.0,
        "root_pos": np.zeros((10, 3)),
        "root_rot": np.tile([0, 0, 0, 1.0], (10, 1)),
        "dof_pos": np.zeros((10, 29)),
    }
    clip.update(changes)
    clip = {k: v for k, v in clip.items() if v is not None}
    with open(tmp_path / "bad.pkl", "wb") as f:
        pickle.dump(clip, f)
    return tmp_path / "bad.pkl"


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"dof_pos": np.zeros((10, 23))}, "dof_pos"),
        ({"root_rot": np.zeros((10, 4))}, "root_rot"),
        ({"root_pos": None}, "root_pos"),
        ({"fps": -1.0}, "fps"),
        ({"dof_pos": np.full((10, 29), np.nan)}, "dof_pos"),
    ],
)
def test_bad_gmr_pickle_names_the_field(tmp_path, changes, field):
    with pytest.raises(InputError) as err:
        convert_g1_motion(_gmr(tmp_path, **changes))
    assert err.value.field == field and str(tmp_path / "bad.pkl") in str(err.value)
    assert "\n" not in str(err.value)


def test_bad_holosoma_and_csv_inputs(tmp_path, demo):
    write_holosoma(tmp_path / "h.npz", demo)
    data = dict(np.load(tmp_path / "h.npz"))
    np.savez(tmp_path / "names.npz", **{**data, "joint_names": np.array(["hip"] * 29)})
    np.savez(tmp_path / "vel.npz", **{**data, "joint_vel": data["joint_vel"][:, :30]})
    np.savez(tmp_path / "nofps.npz", **{k: v for k, v in data.items() if k != "fps"})
    np.savez(tmp_path / "other.npz", joint_pos=np.zeros((5, 12)))
    (tmp_path / "short.csv").write_text("0,0,0.8,0,0,0,1\n" * 3)
    cases = {
        "names.npz": "joint_names",
        "vel.npz": "joint_vel",
        "nofps.npz": "fps",
        "other.npz": "joint_pos",
        "short.csv": "columns",
    }
    for name, field in cases.items():
        with pytest.raises(InputError) as err:
            convert_g1_motion(tmp_path / name)
        assert err.value.field == field, (name, str(err.value))


def test_human_motion_is_refused_with_the_retarget_hint():
    human = DEMO.parent / "climb_box_up_human.npy"
    with pytest.raises(InputError, match="retarget it first"):
        detect_format(human)
