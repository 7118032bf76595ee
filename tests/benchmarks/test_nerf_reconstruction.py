"""The reconstruction benchmark keeps every finished scene as it goes and resumes from them."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from benchmarks.reconstruction import nerf_reconstruction

TINY = [
    "--source", "synthetic", "--budget", "30", "--max-steps", "2", "--height", "24",
    "--width", "32", "--stride", "4", "--presets", "rgbgrasp-no-rank", "--threads", "1",
]  # fmt: skip


def _run(monkeypatch, out: Path, *extra: str) -> None:
    argv = ["nerf_reconstruction", *TINY, "--out", str(out), *extra]
    monkeypatch.setattr(sys, "argv", argv)
    nerf_reconstruction.main()


def _lines(out: Path) -> list[dict]:
    return [json.loads(x) for x in out.with_name("r_scenes.jsonl").read_text().splitlines()]


def test_a_resumed_run_keeps_its_scenes_redoes_a_torn_one_and_refuses_another_setting(
    tmp_path, monkeypatch
):
    out = tmp_path / "r.json"
    _run(monkeypatch, out, "--scenes", "1")
    first = _lines(out)
    assert [x["seed"] for x in first] == [0]

    with pytest.raises(SystemExit, match="already holds 1 scenes: add --resume"):
        _run(monkeypatch, out, "--scenes", "2")

    with open(out.with_name("r_scenes.jsonl"), "a") as f:
        f.write('{"preset": "rgbgrasp-no-rank", "scene": "pi')  # a crash mid-write
    _run(monkeypatch, out, "--scenes", "2", "--resume")
    lines = _lines(out)
    assert [x["seed"] for x in lines] == [0, 1]
    assert lines[0] == first[0], "a held scene is not trained again"
    (row,) = json.loads(out.read_text())["rows"]
    assert row["scenes"] == 2
    assert row["depth_rmse_m"] == pytest.approx(
        (lines[0]["depth_rmse_m"] + lines[1]["depth_rmse_m"]) / 2
    )

    with pytest.raises(SystemExit, match=r"another setting \(stride: 4 -> 2\)"):
        _run(monkeypatch, out, "--scenes", "2", "--resume", "--stride", "2")
    with pytest.raises(SystemExit, match="rgbgrasp-no-rank was built otherwise"):
        _run(monkeypatch, out, "--scenes", "3", "--resume", "--nerf", "trainer.lr=0.02")
    assert _lines(out) == lines, "a refused resume leaves the file as it was"
