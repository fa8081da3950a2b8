"""``env.physics = "auto"`` (the default): which implementation it picks where, with stand-ins for the
device and warp-lang checks, and what a run records."""

from __future__ import annotations

from dataclasses import replace

import pytest

from egohtr_rl.envs.config import EnvConfig, HardwareConfig
from egohtr_rl.envs.native import usable_cores
from egohtr_rl.envs.physics import WARP_MISSING_NOTE, PhysicsError, check_physics, cuda_device_present, resolve_physics
from tests.conftest import REPO


def yes():
    return True


def no():
    return False


def test_the_default_is_auto_and_resolves_to_native_on_this_cpu():
    assert EnvConfig().physics == "auto"
    assert not cuda_device_present()
    assert resolve_physics(EnvConfig()).physics == "native"


@pytest.mark.parametrize(
    "cuda, warp, hardware, expected",
    [
        (yes, yes, False, "warp"),  # a CUDA GPU with warp-lang: MJX-Warp
        (yes, no, False, "jax"),  # a CUDA GPU without warp-lang: MJX-JAX, with a note
        (yes, yes, True, "jax"),  # the hardware variant (per-env friction and gains) Warp does not run
        (no, yes, False, "native"),  # no GPU: MuJoCo's C library, whether or not warp-lang is there
        (no, no, True, "native"),
    ],
)
def test_auto_picks_the_implementation_that_runs_here(cuda, warp, hardware, expected):
    cfg = replace(EnvConfig(), hardware=HardwareConfig(enabled=hardware))
    assert resolve_physics(cfg, has_cuda=cuda, has_warp=warp).physics == expected


def test_an_explicit_choice_is_kept_whatever_the_machine():
    for impl in ("jax", "warp", "native"):
        assert resolve_physics(replace(EnvConfig(), physics=impl), has_cuda=yes, has_warp=no).physics == impl


def test_a_gpu_without_warp_says_how_to_install_it_once(capfd):
    from egohtr_rl.envs import physics

    physics._note_warp_missing.cache_clear()
    for _ in range(3):
        resolve_physics(EnvConfig(), has_cuda=yes, has_warp=no)
    out, err = capfd.readouterr()
    assert out == "" and err.count(WARP_MISSING_NOTE) == 1 and "pip install -e .[gpu]" in err


def test_an_unknown_physics_names_auto_among_the_choices():
    with pytest.raises(PhysicsError, match="expected 'auto' or one of jax, warp, native, got 'mujoco'"):
        check_physics(replace(EnvConfig(), physics="mujoco"))


def test_a_run_config_records_the_physics_that_runs():
    from egohtr_rl.train.config import load_run_config, to_dict

    cfg = load_run_config(REPO / "tasks" / "flat_cmu_01_01.toml")
    assert cfg.env.physics == "native"  # on this CPU
    assert to_dict(cfg)["env"]["physics"] == "native"
    kept = load_run_config(REPO / "tasks" / "flat_cmu_01_01.toml", {"env": {"physics": "jax"}})
    assert kept.env.physics == "jax"


def test_the_gpu_extra_pins_warp_and_cuda_jax():
    import tomllib

    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    gpu = project["optional-dependencies"]["gpu"]
    assert any(d.startswith("warp-lang==") for d in gpu) and any(d.startswith("jax[cuda12]") for d in gpu)
    # the same warp-lang as the warp extra, and jax within the range the core dependencies allow
    assert [d for d in gpu if d.startswith("warp-lang")] == project["optional-dependencies"]["warp"]
    core_jax = next(d for d in project["dependencies"] if d.startswith("jax>="))
    assert next(d for d in gpu if d.startswith("jax[cuda12]")) == core_jax.replace("jax", "jax[cuda12]", 1)


def test_a_run_recorded_on_warp_is_read_with_the_physics_this_machine_runs(tmp_path, capfd):
    """A GPU run's config.json names MJX-Warp; without warp-lang (as on this CPU) eval, export and the
    viewer read it with what "auto" picks here, and say so; a resume's comparison reads it silently."""
    import json

    from egohtr_rl.envs.physics import warp_installed
    from egohtr_rl.train.config import load_run_config, read_run_config, to_dict

    if warp_installed():
        pytest.skip("warp-lang is installed: a Warp run is read as it is")
    cfg = load_run_config(REPO / "tasks" / "flat_cmu_01_01.toml", {"env": {"physics": "jax"}})
    record = to_dict(cfg)
    record["env"] |= {"physics": "warp", "native_threads": 16}  # as a 16-core GPU machine wrote it
    run = tmp_path / "gpu_run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps(record))
    capfd.readouterr()
    read = read_run_config(run)
    assert read.env.physics == "native" and read.env.native_threads == usable_cores()
    err = capfd.readouterr().err
    assert f"{run / 'config.json'} trained on MJX-Warp" in err and "'native'" in err
    assert read_run_config(run, check_inputs=False).env.physics == "native"
    assert capfd.readouterr().err == ""
