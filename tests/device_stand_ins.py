"""What the tests of the device scripts (benchmarks/*_gpu.sh) share: the device machine's tools as
stand-ins on this CPU."""

from __future__ import annotations

from pathlib import Path


def device_stand_ins(tmp_path: Path, nvidia_smi: str) -> tuple[Path, Path]:
    """A folder holding ``nvidia_smi`` as the executable ``nvidia-smi`` (put it first on the PATH), and
    a staged site that benchmarks/device_env.sh finds already installed (an empty folder holding
    ``.installed``; give it as SITE)."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "nvidia-smi").write_text(nvidia_smi)
    (bin_dir / "nvidia-smi").chmod(0o755)
    site = tmp_path / "site"
    site.mkdir()
    (site / ".installed").touch()
    return bin_dir, site
