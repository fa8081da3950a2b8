"""A run directory moves between checkouts: a smoke run trained here, committed as a result folder (its
checkpoint xz-compressed beside config.json), is evaluated, exported, viewed, replayed and resumed in a
second checkout at another path, which reads its own copies of the inputs; a missing one is a clear error."""

from __future__ import annotations

import json
import lzma
import os
import shutil
import subprocess
import sys

import onnx
import pytest

from tests.conftest import REPO, cli

TASK = "tasks/flat_cmu_01_01.toml"
REFERENCE = "assets/demo/flat_cmu_01_01_g1.npz"
ITERATION = 64  # env steps of one smoke PPO iteration (8 envs x 8 steps)

# Run in the second checkout, by its own copy of the package: each command's exit status and stderr.
COMMANDS = """
import contextlib, io, json, sys
import egohtr_rl.project
from egohtr_rl.cli import main
done = {"root": str(egohtr_rl.project.project_root())}
for name, argv in json.loads(sys.argv[1]):
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        done[name] = [main(argv), err.getvalue()[-2000:]]
open("done.json", "w").write(json.dumps(done))
"""


def in_checkout(checkout, commands: list[tuple[str, list[str]]]) -> dict:
    """Run egohtr-rl ``commands`` in ``checkout`` (its package, its root); {"root": ..., name: [status, stderr]}."""
    env = dict(os.environ, PYTHONPATH=str(checkout))
    argv = [sys.executable, "-c", COMMANDS, json.dumps(commands)]
    proc = subprocess.run(argv, cwd=checkout, env=env, capture_output=True, text=True, timeout=1500)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads((checkout / "done.json").read_text())


@pytest.mark.slow(suite_s=150)
def test_a_run_moved_to_another_checkout_evaluates_exports_views_plays_and_resumes(tmp_path):
    run = tmp_path / "run"
    train = cli("train", str(REPO / TASK), "--smoke", "--steps", str(ITERATION), "--set", "ppo.num_evals=1")
    trained = subprocess.run(train + ["--out", str(run)], capture_output=True, text=True, timeout=1500)
    assert trained.returncode == 0, trained.stderr[-3000:]
    record = (run / "config.json").read_text()
    assert str(REPO) not in record and json.loads(record)["inputs"]["reference"]["path"] == REFERENCE
    # a second checkout at another path: the package, task files and assets, nothing of this one's runs
    other = tmp_path / "elsewhere" / "checkout"
    for part in ("egohtr_rl", "tasks", "assets"):
        shutil.copytree(REPO / part, other / part, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(REPO / "pyproject.toml", other)
    # the run as a result folder commits it (the README's recipe copies it into runs/)
    moved = other / "runs" / "flat"
    moved.mkdir(parents=True)
    for name in ("config.json", "metrics.csv"):
        shutil.copy(run / name, moved)
    (checkpoint,) = (run / "checkpoints").iterdir()
    (moved / f"{checkpoint.name}.xz").write_bytes(lzma.compress(checkpoint.read_bytes()))
    resume = ["train", TASK, "--smoke", "--steps", str(2 * ITERATION), "--set", "ppo.num_evals=1", "--out", "runs/flat"]
    done = in_checkout(
        other,
        [
            ("eval", ["eval", "runs/flat", "--envs", "4"]),
            ("export", ["export", "runs/flat"]),
            ("view", ["view", "runs/flat", "--html", "site"]),
            ("play", ["play", "runs/flat/policy.onnx"]),
            ("train", resume),
        ],
    )
    assert done.pop("root") == str(other)
    for name, (status, err) in done.items():
        assert status == 0, f"{name}: {err}"
    assert json.loads((moved / "eval.json").read_text())["env_steps"] == 2 * ITERATION
    assert sorted(p.name for p in (moved / "checkpoints").iterdir()) == [f"step_{2 * ITERATION:012d}.msgpack"]
    assert (other / "site" / "index.html").is_file()
    meta = {p.key: p.value for p in onnx.load(str(moved / "policy.onnx"), load_external_data=False).metadata_props}
    assert meta["task_file"] == TASK and meta["motion"] == REFERENCE and len(meta["motion_sha256"]) == 64
    assert str(tmp_path) not in json.dumps(meta) and str(REPO) not in json.dumps(meta)
    # this checkout's copy of an input is gone (this repository's is still there): one line naming it
    (other / REFERENCE).unlink()
    (status, err) = in_checkout(other, [("eval", ["eval", "runs/flat", "--envs", "4"])])["eval"]
    assert status == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert "field 'inputs.reference.path'" in err and f"{REFERENCE} (relative to the project root {other})" in err
    assert "is missing here; put a copy there" in err and "or set inputs.reference.path to a copy's path" in err


def test_the_committed_result_folders_name_no_path_of_the_machine_that_made_them():
    """docs/results/*: config.json's files and a policy's task and motion are named relative to the project."""
    from egohtr_rl.export.policy_file import read_metadata
    from egohtr_rl.train.checkpoint import latest_checkpoint
    from egohtr_rl.train.config import read_run_config

    folders = sorted(p.parent for p in (REPO / "docs" / "results").rglob("config.json"))
    assert len(folders) >= 3
    for folder in folders:
        record = json.loads((folder / "config.json").read_text())
        named = [record["task"][k] for k in ("path", "motion_source", "reference", "terrain_mesh", "world_reference")]
        named += [entry["path"] for entry in record["inputs"].values()]
        assert not [p for p in named if p is not None and os.path.isabs(p)], folder
        cfg = read_run_config(folder, check_inputs=False)
        assert cfg.task.reference == REPO / record["inputs"]["reference"]["path"]
        if (folder / "policy.onnx").is_file():
            meta = read_metadata(folder / "policy.onnx")
            assert not meta.task_file.is_absolute() and not os.path.isabs(meta.raw["motion"]), folder
            assert (REPO / meta.task_file).is_file() and len(meta.raw["task_file_sha256"]) == 64
        if any(folder.glob("step_*.msgpack.xz*")):
            assert latest_checkpoint(folder).parent == folder
