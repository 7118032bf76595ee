"""JSON-lines logs that a crash may have torn: what survives, and where the next line starts."""

import json
from pathlib import Path

from rgbgrasp_env.protocol.records import cpu_name, read_jsonl, reopen_jsonl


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


def test_the_cpu_name_carries_its_family_and_model_numbers():
    block = "processor\t: {}\nvendor_id\t: AuthenticAMD\ncpu family\t: {}\nmodel\t\t: {}\n"
    block += "model name\t: AMD EPYC\nflags\t\t: fpu avx2\n\n"
    two_processors = block.format(0, 26, 2) + block.format(1, 25, 1)
    assert cpu_name(two_processors, "x86_64") == "AMD EPYC (family 26, model 2)"
    assert cpu_name("model name\t: Some CPU\n", "x86_64") == "Some CPU"
    assert cpu_name("", "x86_64") == "x86_64"
