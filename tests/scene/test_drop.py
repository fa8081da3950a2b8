"""A G1 dropped onto a terrain box lands on it, in CPU MuJoCo and in a jitted MJX step loop."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from egohtr_rl.robot import g1
from egohtr_rl.scene.mjcf import BoxGeom, add_terrain

BOX_TOP_M = 0.4
DROP_CLEARANCE_M = 0.15
STEPS = 200  # 1 s at 200 Hz


@pytest.fixture(scope="module")
def model():
    spec = g1.training_spec()
    box = BoxGeom((0.0, 0.0, BOX_TOP_M / 2), (1.0, 0.0, 0.0, 0.0), (0.6, 0.6, BOX_TOP_M / 2))
    add_terrain(spec, [], floor_z_m=0.0, boxes=[box])
    return spec.compile()


def start_state(model):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("default").id)
    data.qpos[2] += BOX_TOP_M + DROP_CLEARANCE_M
    return data


def feet_z(model, data):
    return np.array([data.site(s).xpos[2] for s in g1.FOOT_SITES])


def test_cpu_mujoco_lands_on_the_box(model):
    data = start_state(model)
    for _ in range(STEPS):
        mujoco.mj_step(model, data)
    z = feet_z(model, data)
    assert np.all(z > BOX_TOP_M - 0.02) and np.all(z < BOX_TOP_M + 0.03), z
    assert data.qpos[2] > BOX_TOP_M + 0.5  # still standing, pelvis well above the box


@pytest.mark.slow(suite_s=45)
def test_mjx_jitted_loop_lands_on_the_box(model):
    import jax
    from mujoco import mjx

    mx = mjx.put_model(model)
    dx = mjx.put_data(model, start_state(model))

    @jax.jit
    def rollout(d):
        return jax.lax.fori_loop(0, STEPS, lambda _, d: mjx.step(mx, d), d)

    out = rollout(dx)
    data = mujoco.MjData(model)
    mjx.get_data_into(data, model, out)
    mujoco.mj_kinematics(model, data)
    z = feet_z(model, data)
    assert np.all(np.isfinite(data.qpos))
    assert np.all(z > BOX_TOP_M - 0.03) and np.all(z < BOX_TOP_M + 0.05), z


@pytest.mark.parametrize("name", ["stepping_stones", "beam"])
def test_generated_terrains_compile_with_the_g1_for_mujoco_and_mjx(name):
    from mujoco import mjx

    from egohtr_rl.scene import procedural
    from egohtr_rl.scene.build import SceneOptions, build_terrain

    terrain = build_terrain(getattr(procedural, name)(), None, SceneOptions(report_samples=5_000))
    spec = g1.training_spec()
    names = add_terrain(spec, terrain.hulls, terrain.floor_z_m, boxes=terrain.boxes)
    model = spec.compile()
    assert model.npair == len(names) * 14 and all(model.geom(n).id >= 0 for n in names)
    mx = mjx.put_model(model)
    assert mx.ngeom == model.ngeom


def test_pairs_with_a_box_the_clip_never_nears_are_pruned_and_floor_pairs_stay():
    from egohtr_rl.envs.setup import prune_far_pairs

    spec = g1.training_spec()
    near = BoxGeom((0.0, 0.0, 0.05), (1.0, 0.0, 0.0, 0.0), (0.3, 0.3, 0.05))  # under the standing robot
    far = BoxGeom((5.0, 0.0, 0.05), (1.0, 0.0, 0.0, 0.0), (0.3, 0.3, 0.05))  # 5 m away
    names = add_terrain(spec, [], floor_z_m=0.0, boxes=[near, far])
    model = spec.compile()
    qpos = model.key("default").qpos[None].repeat(3, axis=0)
    qpos[:, model.joint(g1.ROOT_JOINT).qposadr[0] + 2] += 0.1  # pelvis up by the box height: stand on the near box
    pruned = prune_far_pairs(spec, model, qpos, margin_m=0.5)
    pairs = [pruned.pair(i).name.split("__") for i in range(pruned.npair)]
    per_terrain = {t: sorted(r for r, tt in pairs if tt == t) for t in names}
    assert len(per_terrain["floor"]) == model.npair // 3  # floor pairs always stay
    assert per_terrain[names[2]] == []  # the far box loses every pair
    feet = [g for g in per_terrain[names[1]] if "foot" in g]
    assert len(feet) == 6, per_terrain[names[1]]  # the box it stands on keeps every foot pair
