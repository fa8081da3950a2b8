from __future__ import annotations

import json

import numpy as np

from egohtr_rl.cli import main


def test_cli_on_shipped_clip_with_noise(tmp_path, demo_human_path, capsys):
    clean = np.load(demo_human_path)[:300]
    np.save(tmp_path / "gt.npy", clean)
    rng = np.random.default_rng(0)
    np.save(tmp_path / "pred.npy", clean + rng.normal(scale=0.01, size=clean.shape))
    out = tmp_path / "r.json"
    assert main(["metrics", str(tmp_path / "pred.npy"), str(tmp_path / "gt.npy"), "--out", str(out)]) == 0
    s = json.loads(out.read_text())["summary"]
    assert s["joints"] == 53 and s["lag_frames"] == 0
    assert 14.0 < s["wa_mpjpe_mm"] < 18.0  # 2 sigma sqrt(2/pi) = 16.0 mm
    assert (tmp_path / "r.segments.csv").read_text().startswith("start,stop")
    assert (tmp_path / "r.png").stat().st_size > 1000
    assert "PA-MPJPE" in capsys.readouterr().out


def test_cli_missing_joint_map_file_is_user_error(tmp_path, demo_human_path):
    np.save(tmp_path / "a.npy", np.load(demo_human_path)[:50])
    bad = tmp_path / "map.toml"
    bad.write_text("[other]\n")
    assert main(["metrics", str(tmp_path / "a.npy"), str(tmp_path / "a.npy"), "--joints", str(bad)]) == 2


def test_cli_finds_a_known_lag_on_the_shipped_clip(tmp_path, demo_human_path):
    clean = np.load(demo_human_path)
    np.save(tmp_path / "gt.npy", clean[:900])
    np.save(tmp_path / "pred.npy", clean[12:912])  # pred[t] = gt[t + 12]: 0.1 s early
    out = tmp_path / "r.json"
    assert (
        main(
            ["metrics", str(tmp_path / "pred.npy"), str(tmp_path / "gt.npy"), "--out", str(out), "--lag-search", "0.5"]
        )
        == 0
    )
    s = json.loads(out.read_text())["summary"]
    assert s["lag_frames"] == -12 and s["mpjpe_mm"] < 1e-3
