"""Diagnosing failed grasps against the true surfaces: the three kinds on hand-built geometry,
and a logged run replayed into records that a rerun does not repeat."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks.clutter_removal import benchmark_config
from benchmarks.clutter_removal_failures import main
from rgbgrasp_env.protocol import run_benchmark
from rgbgrasp_env.protocol.diagnosis import (
    KINDS,
    PENETRATION_M,
    TrueSurface,
    diagnose_grasp,
    diagnose_runs,
    summarize_diagnoses,
)
from rgbgrasp_task.grasp import Grasp
from rgbgrasp_task.hand import SIMULATED_PANDA_HAND as HAND

WIDTH = 0.06
SWEEP = 0.15


def _grasp() -> Grasp:
    """Top-down grasp at the origin: TCP z (approach) along world -z, closing along world y."""
    T = np.eye(4)
    T[:3, :3] = np.diag([-1.0, 1.0, -1.0])
    return Grasp(T, WIDTH, 1.0)


def _slab(centre, size, name="slab", material="transparent") -> TrueSurface:
    grid = np.stack(np.meshgrid(*[np.linspace(-0.5, 0.5, 9)] * 3, indexing="ij"), -1)
    points = np.asarray(centre) + grid.reshape(-1, 3) * np.asarray(size)
    return TrueSurface(name, material, points)


def test_an_object_between_the_fingers_on_a_clear_path_is_the_target():
    d = diagnose_grasp([_slab([0, 0, 0], [0.01, 0.03, 0.03])], _grasp(), HAND, SWEEP)
    assert (d.kind, d.target, d.target_material, d.hand_hits) == (
        "object_between_fingers",
        "slab",
        "transparent",
        (),
    )
    assert d.points_between_fingers == 9**3


def test_nothing_between_the_fingers_means_the_cloud_showed_a_surface_that_is_not_there():
    far = _slab([0.3, 0.0, 0.0], [0.01, 0.01, 0.01])
    d = diagnose_grasp([far], _grasp(), HAND, SWEEP)
    assert (d.kind, d.target, d.points_between_fingers) == ("closes_on_nothing", None, 0)
    assert diagnose_grasp([], _grasp(), HAND, SWEEP).kind == "closes_on_nothing"


def test_true_surface_in_a_finger_on_its_way_in_is_a_hit_and_a_graze_is_not():
    y = 0.5 * WIDTH + 0.5 * HAND.finger_thickness  # the middle of the left finger
    above = 0.17  # world z above the TCP: hand passes there on its way in, clear of it at the grasp
    target = _slab([0, 0, 0], [0.01, 0.02, 0.02], "target", "diffuse")
    hit = _slab([0.0, y, above], [0.005, 0.005, 0.005], "neighbour", "specular")
    d = diagnose_grasp([target, hit], _grasp(), HAND, SWEEP)
    assert (d.kind, d.target, d.hand_hits) == ("hand_hits_object", "target", ("neighbour",))
    graze_y = 0.5 * WIDTH + HAND.finger_thickness - 0.5 * PENETRATION_M  # under the outer face
    graze = TrueSurface("graze", "diffuse", np.array([[0.0, graze_y, 0.0]]))
    assert diagnose_grasp([target, graze], _grasp(), HAND, SWEEP).kind == "object_between_fingers"
    assert diagnose_grasp([target, hit], _grasp(), HAND, sweep=0.0).hand_hits == ()


TINY = benchmark_config(
    ("gt-depth", "rgbd-single"),
    scenes=("pile",),
    materials=("mixed",),
    rounds=2,
    seed=1,
    num_objects=3,
    num_views=3,
    image_size=(96, 128),  # smaller clouds leave the detector with next to nothing
    robot="flying",
)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    run_dir = tmp_path_factory.mktemp("run")
    assert run_benchmark(TINY, run_dir) == 0
    return run_dir


def test_a_run_is_diagnosed_once_and_summarised(run_dir: Path, tmp_path: Path):
    records = diagnose_runs([run_dir], tmp_path)
    attempts = [json.loads(line) for line in (run_dir / "attempts.jsonl").read_text().splitlines()]
    assert len(records) == len(attempts)
    assert all(r["replayed_as_logged"] for r in records)
    executed = [r for r in records if r["outcome"] != "no_grasp"]
    assert all(r["kind"] in KINDS for r in executed)
    assert {r["outcome"] for r in executed} == {"success", "failure"}  # this seed has both
    assert all("kind" not in r for r in records if r["outcome"] == "no_grasp")

    path = tmp_path / "grasp_diagnoses.jsonl"
    again = diagnose_runs([run_dir], tmp_path)  # everything is there: nothing is replayed
    assert again == records
    assert len(path.read_text().splitlines()) == 2 * TINY.rounds  # a line per round, once
    path.write_text(path.read_text()[:-20])  # a crash tore the last round's line
    assert diagnose_runs([run_dir], tmp_path) == records  # that round is replayed again
    assert len(path.read_text().splitlines()) == 2 * TINY.rounds  # and the torn line is gone

    rows = summarize_diagnoses(records)
    assert [r["method"] for r in rows] == ["gt-depth", "rgbd-single"]
    for row in rows:
        cell = [r for r in executed if r["method"] == row["method"]]
        assert row["grasps"] == len(cell) and row["rounds"] == TINY.rounds
        successes = sum(r["outcome"] == "success" for r in cell)
        assert row["success_rate"] == pytest.approx(successes / len(cell), abs=1e-4)
        failed = sum(row[f"failed_{k}"] for k in KINDS)
        assert failed == pytest.approx(1.0 - row["success_rate"], abs=1e-3)
        assert sum(row[f"{m}_grasps"] for m in ("diffuse", "specular", "transparent")) == sum(
            r["target"] is not None for r in cell
        )


def test_the_command_line_writes_the_summary(run_dir: Path, tmp_path: Path, capsys):
    main([str(run_dir), "--out", str(tmp_path / "d"), "--results", str(tmp_path), "--name", "f"])
    result = json.loads((tmp_path / "f.json").read_text())
    assert {r["method"] for r in result["rows"]} == {"gt-depth", "rgbd-single"}
    assert "why grasps failed" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="not a benchmark run directory"):
        main([str(tmp_path)])
