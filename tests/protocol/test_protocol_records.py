"""JSON-lines logs that a crash may have torn: what survives, and where the next line starts."""

import json
from pathlib import Path

from rgbgrasp_env.protocol.records import read_jsonl, reopen_jsonl


def test_reopening_a_torn_log_keeps_the_whole_lines_and_the_next_append_stands_alone(
    tmp_path: Path,
):
    log = tmp_path / "log.jsonl"
    log.write_text('{"a": 1}\n{"a": 2}\n{"a": 3, "tor')  # a crash mid-write
    assert reopen_jsonl(log) == [{"a": 1}, {"a": 2}]
    with open(log, "a") as f:
        f.write(json.dumps({"a": 4}) + "\n")
    assert read_jsonl(log) == [{"a": 1}, {"a": 2}, {"a": 4}]


def test_reopening_a_log_that_does_not_exist_makes_its_folder(tmp_path: Path):
    log = tmp_path / "run" / "deeper" / "log.jsonl"
    assert reopen_jsonl(log) == []
    assert log.parent.is_dir() and log.read_text() == ""
