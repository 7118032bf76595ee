"""The low-objects table: rates over all objects and over the low set's alone, per scene, from a
run directory's records and the objects each round started with."""

from __future__ import annotations

import json

import pytest

from benchmarks.environment.low_objects import rounds_rows


def _write(path, records):
    path.write_text("".join(json.dumps(r) + "\n" for r in records))


def test_the_low_objects_rates_count_only_the_low_set(tmp_path):
    config = {"scenes": ["pile"], "materials": ["mixed"], "fingers": "franka",
              "object_set": "test+low", "num_objects": 3}  # fmt: skip
    (tmp_path / "config.json").write_text(json.dumps(config))
    base = {"method": "gt-depth-pads", "policy": "gt-depth", "scene": "pile"}
    _write(
        tmp_path / "rounds.jsonl",
        [
            {**base, "seed": 0, "objects": 3, "removed": 3, "attempts": 3, "successes": 3,
             "end": "cleared"},
            {**base, "seed": 1, "objects": 3, "removed": 1, "attempts": 2, "successes": 1,
             "end": "no_grasp"},
        ],
    )  # fmt: skip
    grasped = [(0, "test_box_00"), (0, "low_disc_00"), (0, "low_tile_01"), (1, "test_cup_00")]
    _write(
        tmp_path / "attempts.jsonl",
        [{**base, "seed": s, "outcome": "success", "grasped_object": n} for s, n in grasped]
        + [{**base, "seed": 1, "outcome": "failure", "grasped_object": None}],
    )
    placed = {
        ("pile", 0): ["test_box_00", "low_disc_00", "low_tile_01"],
        ("pile", 1): ["test_cup_00", "low_disc_02", "test_box_01"],
    }
    (row,) = rounds_rows(tmp_path, "pads", placed)
    assert (row["method"], row["variant"], row["detector"]) == ("gt-depth", "gt-depth-pads", "pads")
    assert row["success_rate"] == pytest.approx(4 / 5)
    assert row["declutter_rate"] == pytest.approx(4 / 6, abs=1e-4)
    assert (row["low_placed"], row["low_removed"]) == (3, 2)
    assert row["low_declutter_rate"] == pytest.approx(2 / 3, abs=1e-4)
    assert row["rounds_ended_no_grasp"] == 1
