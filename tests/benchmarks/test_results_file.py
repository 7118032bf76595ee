"""The shared results shape: what `write_results` writes, and the date it keeps."""

from __future__ import annotations

import json
from pathlib import Path

from benchmarks.results_file import write_results


def test_writes_the_shared_shape_and_a_table(tmp_path: Path):
    path = write_results("speed", [{"method": "a", "seconds": 1.5}], "Speed", out_dir=tmp_path)
    result = json.loads(path.read_text())
    assert set(result) == {"command", "machine", "date", "rows"}
    assert result["rows"] == [{"method": "a", "seconds": 1.5}]
    table = (tmp_path / "speed.md").read_text()
    assert "| method | seconds |" in table and "| a | 1.5 |" in table


def test_same_figures_keep_their_date_and_new_ones_take_today(tmp_path: Path):
    rows = [{"method": "a", "rate": 0.5}, {"method": "b", "rate": (0.25, 0.75)}]
    path = write_results("t", rows, "T", out_dir=tmp_path)
    stored = json.loads(path.read_text())
    stored["date"] = "2020-01-02"
    path.write_text(json.dumps(stored))
    write_results("t", rows, "T", out_dir=tmp_path, notes="a note added later")
    assert json.loads(path.read_text())["date"] == "2020-01-02"
    table = (tmp_path / "t.md").read_text()
    assert "Date: 2020-01-02" in table and "a note added later" in table
    write_results("t", rows, "T", out_dir=tmp_path, command="python -m renamed.module")
    assert json.loads(path.read_text())["date"] == "2020-01-02"  # the same figures, spelt anew
    assert "Command: `python -m renamed.module`" in (tmp_path / "t.md").read_text()
    write_results("t", [{"method": "a", "rate": 0.6}], "T", out_dir=tmp_path)
    assert json.loads(path.read_text())["date"] != "2020-01-02"
