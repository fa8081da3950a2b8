"""benchmarks/stage_warp.sh receive/install: a pack's parts, staged one per call, become the site."""

import hashlib
import io
import lzma
import shutil
import subprocess
import tarfile
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "stage_warp.sh"


def _xz_tar(files: dict[str, bytes]) -> bytes:
    raw = io.BytesIO()
    with tarfile.open(fileobj=raw, mode="w") as tar:
        for name, data in files.items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    return lzma.compress(raw.getvalue())


def _bundle(tmp: Path) -> bytes:
    """What `pack` tars before it splits: the site, warp-lang and one extra file."""
    root = tmp / "bundle"
    (root / "extra" / "ckpt").mkdir(parents=True)
    (root / "site.tar.xz").write_bytes(_xz_tar({"sitepkg/__init__.py": b""}))
    (root / "warp.tar.xz").write_bytes(_xz_tar({"warp/__init__.py": b"__version__ = '9.9.9'\n"}))
    (root / "extra" / "ckpt" / "run-0.tar").write_bytes(bytes(range(256)) * 64)
    raw = io.BytesIO()
    with tarfile.open(fileobj=raw, mode="w") as tar:
        tar.add(root, arcname=".")
    return raw.getvalue()


@pytest.fixture
def repo(tmp_path):
    """A checkout holding only the script, its stage empty (the script works relative to its repo)."""
    root = tmp_path / "repo"
    (root / "benchmarks").mkdir(parents=True)
    shutil.copy(SCRIPT, root / "benchmarks" / "stage_warp.sh")
    (root / ".warp-stage").mkdir()
    return root


def _stage_warp(repo: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", "benchmarks/stage_warp.sh", *args], cwd=repo, capture_output=True, text=True)


def test_parts_staged_one_per_call_install_the_site_and_a_stale_part_is_ignored(repo, tmp_path):
    data = _bundle(tmp_path)
    size = len(data) // 3 + 1
    parts = {f"part-{k:02d}": data[k * size : (k + 1) * size] for k in range(3)}
    assert b"".join(parts.values()) == data
    sums = "".join(f"{hashlib.sha256(v).hexdigest()}  {k}\n" for k, v in parts.items())
    stage = repo / ".warp-stage"
    (stage / "part-03").write_bytes(b"an earlier pack's fourth part\n" * 100)  # left by an earlier pack
    printed = []
    for name, chunk in parts.items():  # each device call carries one part and the list
        carried = repo / ".warp-parts"
        shutil.rmtree(carried, ignore_errors=True)
        carried.mkdir()
        (carried / name).write_bytes(chunk)
        (carried / "SHA256SUMS").write_text(sums)
        run = _stage_warp(repo, "receive")
        assert run.returncode == 0, run.stderr
        printed.append(run.stdout.strip())
    assert printed == ["staged: 1 part(s) of 3", "staged: 2 part(s) of 3", "staged: 3 part(s) of 3"]
    site = tmp_path / "site"
    run = _stage_warp(repo, "install", str(site))
    assert run.returncode == 0, run.stdout + run.stderr
    assert f"warp 9.9.9 installed in {site}" in run.stdout
    assert "extra files: ckpt" in run.stdout
    assert (site / "sitepkg" / "__init__.py").exists()
    assert (stage / "extra" / "ckpt" / "run-0.tar").read_bytes() == bytes(range(256)) * 64


def test_install_refuses_a_missing_part(repo, tmp_path):
    stage = repo / ".warp-stage"
    (stage / "part-00").write_bytes(b"first")
    sums = f"{hashlib.sha256(b'first').hexdigest()}  part-00\n{hashlib.sha256(b'second').hexdigest()}  part-01\n"
    (stage / "SHA256SUMS").write_text(sums)
    run = _stage_warp(repo, "install", str(tmp_path / "site"))
    assert run.returncode == 1
    assert "missing or damaged parts in .warp-stage" in run.stdout
    assert not (tmp_path / "site").exists()
