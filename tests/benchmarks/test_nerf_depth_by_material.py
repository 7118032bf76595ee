"""The depth-by-material study: its per-pixel sums against hand-computed ones on a camera that
looks straight down, and a real run on a tiny decision run's NeRF variant that resumes."""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np
import pytest

from benchmarks.decision_benchmark import main as decide
from benchmarks.studies.nerf_depth_by_material import STATES_LOG, main, rows_of, state_sums
from rgbgrasp_env.protocol import run_benchmark
from rgbgrasp_task.workspace import Workspace
from tests.tiny import tiny_config

K = np.array([[100.0, 0.0, 2.0], [0.0, 100.0, 2.0], [0.0, 0.0, 1.0]])
DOWN = np.array([[1.0, 0, 0, 0.45], [0, -1.0, 0, 0.0], [0, 0, -1.0, 0.5], [0, 0, 0, 1.0]])
"""An OpenCV camera 0.5 m over the workspace's centre, looking straight down."""


@dataclass
class _Reconstruction:
    """Renders whose median lies 2 cm behind the truth, expected on it, first-opaque 2 cm in
    front; a cloud of the median with one ray left out."""

    true: np.ndarray
    cloud_stride: int = 1
    cam2world_cv: np.ndarray = field(default_factory=lambda: DOWN[None])
    intrinsic_cv: np.ndarray = field(default_factory=lambda: K)

    def cloud_renders(self) -> list[dict]:
        t = self.true
        return [
            {
                "accumulation": np.ones_like(t),
                "median_depth": t + 0.02,
                "depth": t.copy(),
                "first_opaque_depth": t - 0.02,
            }
        ]

    def cloud_depth(self, render: dict, pose: np.ndarray) -> np.ndarray:
        depth = render["median_depth"].copy()
        depth[0, 0] = 0.0
        return depth


def test_sums_count_each_surface_and_readout():
    true = np.full((4, 4), 0.5)
    true[1:3, 1:3] = 0.45  # a 5 cm tall object in the middle
    seg = np.zeros((4, 4), np.int32)
    seg[1:3, 1:3] = 1
    info = {"gt_depth": true[None], "gt_segmentation": seg[None]}
    info["object_materials"] = ["transparent"]
    sums = state_sums(_Reconstruction(true), info, Workspace())
    assert sums["transparent"]["median"] == [4, 4, pytest.approx(0.08), 4, 0]
    assert sums["transparent"]["expected"] == [4, 4, 0.0, 0, 0]
    assert sums["transparent"]["first-opaque"] == [4, 4, pytest.approx(0.08), 0, 4]
    assert sums["table"]["cloud"] == [12, 11, pytest.approx(0.22), 11, 0]  # one ray gave none
    assert sums["diffuse"]["median"] == [0, 0, 0.0, 0, 0]
    lines = [{"variant": "v", "scene": "pile", "materials": "mixed", "sums": sums}]
    rows = {(r["scene"], r["surface"], r["readout"]): r for r in rows_of(lines)}
    table = rows[("pile", "table", "cloud")]
    assert table["no_depth"] == pytest.approx(1 / 12, abs=1e-4)
    assert table["mae_m"] == pytest.approx(0.02) and table["behind_share"] == pytest.approx(
        11 / 12, abs=1e-4
    )
    assert ("pile", "diffuse", "median") not in rows  # no pixel saw one
    assert rows[("all", "transparent", "first-opaque")]["front_share"] == 1.0


@pytest.mark.slow
def test_a_tiny_nerf_variant_is_measured_and_resumes(tmp_path, capsys):
    logged = tmp_path / "logged"
    assert run_benchmark(tiny_config(("gt-depth",), rounds=1), logged) == 0
    states, run, out = tmp_path / "states.jsonl", tmp_path / "run", tmp_path / "out"
    decide(
        ["build-states", "--from-runs", str(logged), "--sources", "gt-depth", "--scenes"]
        + ["pile", "--materials", "mixed", "--first", "1", "--later", "0", "--states", str(states)]
    )
    decide(
        ["run", "--states", str(states), "--out", str(run), "--results", str(tmp_path)]
        + ["--methods", "rgbgrasp", "--reconstructor-option", "steps=3", "--threads", "1"]
        + ["--num-views", "3", "--image-size", "48", "64", "--robot", "flying"]
    )
    common = ["--variants", "rgbgrasp", "--run", str(run), "--states-file", str(states)]
    common += ["--cells", "pile:mixed", "--out", str(out)]
    main(common)
    (line,) = [json.loads(t) for t in (out / STATES_LOG).read_text().splitlines()]
    assert line["variant"] == "rgbgrasp" and line["sums"]["table"]["median"][0] > 0
    result = json.loads((out / "nerf_depth_by_material.json").read_text())
    assert {r["readout"] for r in result["rows"]} == {"median", "expected", "first-opaque", "cloud"}
    capsys.readouterr()
    main(common)
    assert "1 held, 0 to measure" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="no variant"):
        main([*common[:1], "gt-depth-x", *common[2:]])
