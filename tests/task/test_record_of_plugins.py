"""What the run records keep of a user's part (`rgbgrasp_task.config_record`): its public
attributes, a large grid held as a (nested) list by its shape and digest like an array, short
lists as they are, and nothing the class names in `record_excludes`."""

from __future__ import annotations

import numpy as np

from rgbgrasp_task.config_record import MAX_LISTED_NUMBERS, config_record


class GridDetector:
    """A plug-in holding a 40^3 grid as nested lists, as a port of VGN's might."""

    record_excludes = ("last_seconds",)

    def __init__(self, grid: list, voxel_m: float = 0.0075) -> None:
        self.grid = grid
        self.voxel_m = voxel_m
        self.tilts = [0.0, 0.3, 0.6]
        self.last_seconds = 1.25


def _grid(value: float = 0.0) -> list:
    g = np.zeros((40, 40, 40))
    g[3, 4, 5] = value
    return g.tolist()


def test_a_grid_held_as_lists_is_recorded_by_shape_and_digest():
    record = config_record(GridDetector(_grid()))
    assert set(record["grid"]) == {"class", "shape", "sha256"}
    assert record["grid"]["shape"] == [40, 40, 40] and record["grid"]["class"] == "list"
    assert record["tilts"] == [0.0, 0.3, 0.6]  # short lists stay readable
    assert record["voxel_m"] == 0.0075
    assert "last_seconds" not in record  # record_excludes: state, not configuration
    assert config_record(GridDetector(_grid())) == record
    assert config_record(GridDetector(_grid(1.0)))["grid"] != record["grid"]


def test_only_lists_of_numbers_past_the_limit_are_digested():
    numbers = list(range(MAX_LISTED_NUMBERS))
    assert config_record({"a": numbers})["a"] == numbers
    longer = config_record({"a": [*numbers, 64]})["a"]
    assert longer["shape"] == [MAX_LISTED_NUMBERS + 1]
    names = [f"n{i}" for i in range(100)]
    assert config_record({"a": names})["a"] == names
    ragged = [[1.0, 2.0], [3.0]] * 40
    assert config_record({"a": ragged})["a"] == ragged
