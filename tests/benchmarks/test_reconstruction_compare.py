"""Reconstruction runs compared per scene: paired differences of two real (tiny) runs, and runs
of another setting refused."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from benchmarks.reconstruction import nerf_reconstruction, reconstruction_compare

TINY = [
    "--source", "synthetic", "--budget", "30", "--max-steps", "3", "--height", "24",
    "--width", "32", "--stride", "4", "--presets", "rgbgrasp-no-rank", "--scenes", "2",
]  # fmt: skip


def _run(monkeypatch, out, *extra: str) -> list[dict]:
    monkeypatch.setattr(sys, "argv", ["nerf_reconstruction", *TINY, "--out", str(out), *extra])
    nerf_reconstruction.main()
    scenes = out.with_name(out.stem + "_scenes.jsonl")
    return [json.loads(x) for x in scenes.read_text().splitlines()]


def test_variants_are_paired_per_scene_with_the_baseline(tmp_path, monkeypatch, capsys):
    base = _run(monkeypatch, tmp_path / "base.json", "--threads", "1")
    seed = "trainer.seed=1"
    variant = _run(monkeypatch, tmp_path / "seed.json", "--threads", "1", "--nerf", seed)
    assert all("objects_within_5mm" in line for line in base + variant)
    reconstruction_compare.main(
        [
            str(tmp_path / "base_scenes.jsonl"),
            str(tmp_path / "seed_scenes.jsonl"),
            "--labels",
            "seed-0",
            "seed-1",
            "--name",
            "cmp",
            "--out-dir",
            str(tmp_path),
        ]  # fmt: skip
    )
    rows = json.loads((tmp_path / "cmp.json").read_text())["rows"]
    overall = next(r for r in rows if r["scene"] == "all")
    assert overall["variant"] == "seed-1" and overall["scenes"] == 2
    expected = np.mean(
        [v["depth_rmse_m"] - b["depth_rmse_m"] for v, b in zip(variant, base, strict=True)]
    )
    assert overall["depth_rmse_m_diff"] == pytest.approx(expected, abs=1e-6)
    low, high = overall["depth_rmse_m_diff_ci95"]
    assert low <= overall["depth_rmse_m_diff"] <= high
    assert (tmp_path / "cmp.md").exists()

    _run(monkeypatch, tmp_path / "two.json", "--threads", "2")
    with pytest.raises(SystemExit, match="other settings .*threads: 1 / 2"):
        reconstruction_compare.main(
            [str(tmp_path / "base_scenes.jsonl"), str(tmp_path / "two_scenes.jsonl")]
        )
    # A setting under study may differ when named; another one still may not.
    reconstruction_compare.main(
        [str(tmp_path / "base_scenes.jsonl"), str(tmp_path / "two_scenes.jsonl")]
        + ["--vary", "threads", "--name", "threads", "--out-dir", str(tmp_path)]
    )
    notes = (tmp_path / "threads.md").read_text()
    assert "threads varied: base 1, two 2" in notes
    with pytest.raises(SystemExit, match="other settings .*threads: 1 / 2"):
        reconstruction_compare.main(
            [str(tmp_path / "base_scenes.jsonl"), str(tmp_path / "two_scenes.jsonl")]
            + ["--vary", "prior"]
        )
    capsys.readouterr()
    with pytest.raises(SystemExit):
        reconstruction_compare.main(
            [str(tmp_path / "base_scenes.jsonl"), str(tmp_path / "two_scenes.jsonl")]
            + ["--vary", "colour"]
        )
    assert "--vary: no run's setting has colour" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="no scene lines"):
        reconstruction_compare.main([str(tmp_path / "base_scenes.jsonl"), str(tmp_path / "x")])
