"""Task files: defaults and errors that name the file and the field."""

from __future__ import annotations

import pytest

from egohtr_rl.errors import InputError
from egohtr_rl.tasks import load_task
from tests.conftest import REPO


def write_task(tmp_path, terrain_lines: str):
    path = tmp_path / "tasks" / "t.toml"
    path.parent.mkdir()
    path.write_text(f'[motion]\nreference = "r.npz"\n[terrain]\nmesh = "m.obj"\n{terrain_lines}\n')
    return path


def test_demo_task_prunes_pairs_beyond_half_a_metre_by_default():
    assert load_task(REPO / "tasks/climb_box_up.toml").pair_margin_m == 0.5


@pytest.mark.parametrize("value", ["-0.1", '"far"', "true"])
def test_bad_pair_margin_names_file_and_field(tmp_path, value):
    path = write_task(tmp_path, f"pair_margin_m = {value}")
    with pytest.raises(InputError) as err:
        load_task(path)
    assert str(path) in str(err.value) and "terrain.pair_margin_m" in str(err.value) and "metres" in str(err.value)


def test_zero_pair_margin_keeps_every_pair(tmp_path):
    import dataclasses

    from egohtr_rl.envs.setup import build_parts
    from egohtr_rl.robot.g1 import TRAIN_CONTACT_GEOMS

    assert load_task(write_task(tmp_path, "pair_margin_m = 0")).pair_margin_m == 0.0
    demo = dataclasses.replace(load_task(REPO / "tasks/climb_box_up.toml"), pair_margin_m=0.0)
    # floor + three boxes, each paired with every training contact geom: nothing dropped
    assert build_parts(demo).model.npair == 4 * len(TRAIN_CONTACT_GEOMS)


def test_paths_resolve_against_the_task_files_own_directory(tmp_path):
    path = tmp_path / "elsewhere" / "t.toml"
    path.parent.mkdir()
    path.write_text('[motion]\nreference = "clips/r.npz"\n[terrain]\nmesh = "../m.obj"\n')
    task = load_task(path)
    assert task.reference == (tmp_path / "elsewhere" / "clips" / "r.npz").resolve()
    assert task.terrain_mesh == (tmp_path / "m.obj").resolve()


def test_the_demo_stops_by_its_budget_not_by_its_step_ceiling():
    """`python train.py` gives the demo 15 min; its step count must lie beyond what 15 min reach, or the
    run stops early (2026-12-23: at 200 M env steps after 13.5 of the 15 min on one H100, which trains
    it at 355-370 k env steps/s; 450 k/s is the margin). On the CPU the preset's evaluation stays."""
    import importlib.util

    from egohtr_rl.train.config import load_run_config
    from egohtr_rl.train.presets import CPU

    spec = importlib.util.spec_from_file_location("train_main", REPO / "train.py")
    train_main = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(train_main)
    demo = load_run_config(train_main.DEMO_TASK)
    assert demo.ppo.num_timesteps > 450_000 * 60 * train_main.DEMO_BUDGET_MIN
    assert demo.ppo.eval_envs // 2 >= 1024  # the last evaluation scores >= 1,024 first-frame episodes
    cpu = load_run_config(train_main.DEMO_TASK, CPU)
    assert (cpu.ppo.eval_envs, cpu.ppo.num_evals) == (CPU["ppo"]["eval_envs"], CPU["ppo"]["num_evals"])


@pytest.mark.parametrize(
    "variant_file, base_file, key, value",
    [
        ("first_frame_000", "climb_box_up", "env.sampling.first_frame_share", 0.0),
        # against the demo task of its day, before first_frame_share = 0.2, which first_frame_000 keeps
        ("minibatches_8", "demo_fixes/first_frame_000", "ppo.num_minibatches", 8),
    ],
)
def test_a_current_demo_variant_is_the_demo_task_with_one_change(variant_file, base_file, key, value):
    """The variants in tasks/demo_fixes/ that are compared against the demo's runs must train the
    configuration of the demo task they were compared with (its inputs, env and PPO options) but for
    their one key."""
    from egohtr_rl.train.config import config_differences, load_run_config, to_dict

    demo = to_dict(load_run_config(REPO / f"tasks/{base_file}.toml"))
    variant = to_dict(load_run_config(REPO / f"tasks/demo_fixes/{variant_file}.toml"))
    changed = config_differences(demo, variant)
    assert [k for k in changed if not k.startswith(("task.name", "task.path"))] == [key]
    section, name = key.rsplit(".", 1)
    node = variant
    for part in section.split("."):
        node = node[part]
    assert node[name] == value
