"""The decision benchmark's command line end to end at tiny settings: the pool built from a
logged run, two depth methods deciding on its two states, `--resume` completing a cut run
without a duplicate, a rerun without it refused, and the tables in the shared results shape."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks.decision_benchmark import load_run_config, main
from rgbgrasp_env.protocol import read_jsonl, run_benchmark
from rgbgrasp_env.protocol.config import load_config
from rgbgrasp_env.protocol.decision_states import read_states
from rgbgrasp_env.protocol.diagnosis import KINDS
from tests.tiny import tiny_config

LOGGED = tiny_config(("gt-depth", "rgbd-fused"))
OBSERVATION = ["--num-views", "3", "--image-size", "48", "64", "--robot", "flying"]


@pytest.fixture(scope="module")
def states_file(tmp_path_factory) -> Path:
    run_dir = tmp_path_factory.mktemp("logged")
    assert run_benchmark(LOGGED, run_dir) == 0
    path = run_dir / "states.jsonl"
    main(
        ["--build-states", "--from-runs", str(run_dir), "--sources", "gt-depth", "rgbd-fused"]
        + ["--scenes", "pile", "--materials", "mixed", "--first", "1", "--later", "0"]
        + ["--states", str(path)]
    )
    return path


def test_the_pool_has_a_first_state_of_each_source(states_file: Path):
    states = read_states(states_file)
    assert sorted(s.source_method for s in states) == ["gt-depth", "rgbd-fused"]
    assert all(s.first for s in states) and len({s.seed for s in states}) == 2


def test_a_run_resumes_without_duplicates_and_writes_the_tables(states_file, tmp_path, capsys):
    out, results = tmp_path / "run", tmp_path / "results"
    common = ["--states", str(states_file), "--out", str(out), "--results", str(results)]
    common += ["--methods", "gt-depth", "rgbd-fused", "--threads", "1", *OBSERVATION]
    main([*common, "--max-decisions", "3"])  # cut short, as a crash would
    assert len(read_jsonl(out / "decisions.jsonl")) == 3
    with pytest.raises(SystemExit, match="--resume"):
        main(common)
    main([*common, "--resume"])
    lines = read_jsonl(out / "decisions.jsonl")
    pairs = [(x["variant"], x["state"]) for x in lines]
    assert len(pairs) == len(set(pairs)) == 4
    assert {x["threads"] for x in lines} == {1}
    for x in lines:
        assert x["outcome"] in ("success", "failure", "no_grasp")
        assert (x["kind"] in KINDS) == (x["grasp_pose"] is not None)
    main([*common, "--resume"])  # nothing left: no line added
    assert len(read_jsonl(out / "decisions.jsonl")) == 4

    table = json.loads((results / "decision_benchmark.json").read_text())
    rows = {(r["variant"], r["scene"]): r for r in table["rows"]}
    assert set(rows) == {(v, s) for v in ("gt-depth", "rgbd-fused") for s in ("pile", "all")}
    row = rows[("gt-depth", "pile")]
    assert row["method"] == "gt-depth" and row["chosen"] is False and row["states"] == 2
    lo, hi = row["success_rate_ci95"]
    assert 0.0 <= lo <= row["success_rate"] <= hi <= 1.0
    parts = [row[f"failed_{k}"] for k in KINDS] + [row["no_grasp"], row["success_rate"]]
    assert sum(parts) == pytest.approx(1.0)
    assert row["threads"] == 1 and row["depth_rmse_m"] == pytest.approx(0.0, abs=1e-6)
    paired = json.loads((results / "decision_benchmark_paired.json").read_text())["rows"]
    assert {(r["variant"], r["reference"]) for r in paired} == {("rgbd-fused", "gt-depth")}
    assert all(r["states"] == 2 for r in paired)
    assert (results / "decision_benchmark.md").exists()

    capsys.readouterr()
    main(["--states", str(states_file), "--out", str(out), "--results", str(results)]
         + ["--report-only", "--chosen", "rgbd-fused"])  # fmt: skip
    assert "| rgbd-fused | rgbd-fused | True |" in capsys.readouterr().out


def test_a_run_dir_of_other_settings_is_refused(states_file, tmp_path):
    out = tmp_path / "run"
    common = ["--states", str(states_file), "--out", str(out), "--results", str(tmp_path)]
    main([*common, "--methods", "gt-depth", *OBSERVATION, "--max-decisions", "1"])
    with pytest.raises(SystemExit, match="other settings"):
        main([*common, "--methods", "gt-depth", "--resume", *OBSERVATION[:-2], "--robot", "panda"])


def test_a_run_dirs_environment_loads_as_it_was_decided_in(states_file, tmp_path):
    """`load_run_config` rebuilds the run's environment settings (its fingers too); the
    clutter-removal loader refuses the file instead of reading defaults from it."""
    out = tmp_path / "run"
    main(["--states", str(states_file), "--out", str(out), "--results", str(tmp_path)]
         + ["--methods", "gt-depth", *OBSERVATION, "--max-decisions", "1"])  # fmt: skip
    config = load_run_config(out)
    assert (config.num_views, config.image_size, config.robot) == (3, (48, 64), "flying")
    assert config.fingers == LOGGED.fingers
    with pytest.raises(ValueError, match="unknown fields .*environment"):
        load_config(out)


def test_worker_processes_make_the_serial_decisions(states_file, tmp_path):
    def decisions(out: Path, *extra: str) -> list[str]:
        main(["--states", str(states_file), "--out", str(out), "--results", str(tmp_path)]
             + ["--methods", "gt-depth", *OBSERVATION, *extra])  # fmt: skip
        varying = ("timing", "wall_s", "machine", "threads")
        lines = read_jsonl(out / "decisions.jsonl")
        kept = [{k: v for k, v in x.items() if k not in varying} for x in lines]
        return sorted(json.dumps(x, sort_keys=True) for x in kept)

    assert decisions(tmp_path / "serial") == decisions(tmp_path / "parallel", "--workers", "2")


def test_variants_sharing_a_fit_cache_are_set_against_the_one_that_trained(tmp_path):
    from benchmarks.decision_benchmark import fit_references, paired

    def spec(**options):
        return {"options": {"method": "rgbgrasp", "reconstructor_options": options}}

    (tmp_path / "variants.json").write_text(
        json.dumps(
            {
                "rgbgrasp": spec(),
                "trained": spec(fit_cache="runs/c"),
                "reused": spec(fit_cache="runs/c", obstacle_gap_m=0.01),
                "elsewhere": spec(fit_cache="runs/d"),
            }
        )
    )
    outcomes = {"rgbgrasp": "fff", "trained": "sfs", "reused": "ssf", "elsewhere": "sss"}
    lines = [
        {"variant": v, "state": f"s{i}", "scene": "pile", "materials": "mixed", "outcome": o}
        for v, seq in outcomes.items()
        for i, o in enumerate({"s": "success", "f": "failure"}[c] for c in seq)
    ]
    refs = fit_references(tmp_path, lines)
    assert refs == {"reused": "trained"}  # 'elsewhere' is alone with its cache
    rows = paired(lines, [("pile", "mixed")], "rgbgrasp", refs)
    same = [r for r in rows if (r["variant"], r["reference"]) == ("reused", "trained")]
    assert [r["scene"] for r in same] == ["pile", "all"]
    assert same[0]["difference"] == 0 and same[0]["states"] == 3
    assert not [r for r in rows if r["reference"] == "trained" and r["variant"] != "reused"]
    assert paired(lines, [("pile", "mixed")], "rgbgrasp") == [
        r for r in rows if r["reference"] != "trained"
    ]
