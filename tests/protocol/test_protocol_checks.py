"""Bad input to the protocol is refused before a round runs, with a one-line message naming the
value, and with the environment's own checks; the committed runs' configs still pass."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from rgbgrasp_env.protocol import ProtocolConfig, check_run, load_config, method_spec
from rgbgrasp_env.protocol.compare import compare_runs, comparison_problems
from rgbgrasp_env.protocol.executors import check_workers
from rgbgrasp_env.protocol.runner import env_id, make_env

RUNS = Path(__file__).parents[2] / "benchmarks/results/runs"
COMMITTED_RUNS = sorted(
    p.parent for p in RUNS.glob("**/config.json") if (p.parent / "rounds.jsonl").is_file()
)
REFACTOR_CHECK = RUNS / "refactor_check/reference_6a9c688"
GT = (method_spec("gt-depth"),)


@pytest.mark.parametrize(
    ("fields", "named"),
    [
        ({"rounds": -1}, "rounds must be a whole number >= 1, got -1"),
        ({"rounds": 0}, "rounds must be a whole number >= 1, got 0"),
        ({"seed": -1}, "seed must be a whole number >= 0, got -1"),
        ({"rmse_stride": 0}, "rmse_stride must be a whole number >= 1, got 0"),
        ({"rounds": 2.5}, "rounds must be a whole number >= 1, got 2.5"),
    ],
)
def test_the_config_refuses_counts_that_play_nothing(fields, named):
    with pytest.raises(ValueError, match=f"^{named}$"):
        ProtocolConfig(policies=GT, **fields)


@pytest.mark.parametrize(
    ("fields", "named"),
    [
        ({"scenes": ("pile", "nosuch")}, "unknown scene 'nosuch'"),
        ({"materials": ("glass",)}, "unknown materials 'glass'"),
        ({"robot": "nosuch"}, "unknown robot 'nosuch'"),
        ({"object_set": "/missing"}, "mesh folder /missing does not exist"),
        ({"num_objects": 0}, "num_objects must be at least 1, got 0"),
        ({"num_views": 0}, "num_views must be at least 1, got 0"),
        ({"image_size": (0, 0)}, "image size must be positive, got width=0, height=0"),
    ],
)
def test_check_refuses_what_the_environment_would_refuse_in_every_round(fields, named):
    config = ProtocolConfig(policies=GT, **fields)  # loads: a run directory may hold it
    with pytest.raises((ValueError, FileNotFoundError), match=named) as error:
        config.check()
    assert "\n" not in str(error.value)
    with pytest.raises((ValueError, FileNotFoundError), match=named):
        make_env(config, config.scenes[-1], config.materials[-1], "approach")


def test_an_empty_mesh_folder_is_refused_before_a_round(tmp_path):
    (tmp_path / "notes.txt").write_text("no meshes here")
    with pytest.raises(ValueError, match=f"no .obj/.stl files in {tmp_path}"):
        ProtocolConfig(policies=GT, object_set=str(tmp_path)).check()


def test_an_unknown_scene_has_no_environment():
    assert env_id("pile") == "RGBGrasp/Pile-v1" and env_id("packed") == "RGBGrasp/Packed-v1"
    with pytest.raises(ValueError, match="unknown scene 'nosuch'"):
        env_id("nosuch")


@pytest.mark.parametrize(
    ("options", "named"),
    [
        ({"workers": -1}, "workers must be a whole number >= 0, got -1"),
        ({"max_rounds": -1}, "max_rounds must be a whole number >= 0, got -1"),
        ({"backend": "slurm"}, "unknown backend 'slurm'"),
    ],
)
def test_a_run_refuses_bad_options_before_it_writes_anything(tmp_path, options, named):
    from rgbgrasp_env.protocol import run_benchmark

    config = ProtocolConfig(policies=GT, rounds=1)
    with pytest.raises(ValueError, match=named):
        check_run(config, **options)
    with pytest.raises(ValueError, match=named):
        run_benchmark(config, tmp_path / "run", **options)
    assert not (tmp_path / "run").exists()
    check_workers(0, "ray")  # one actor per cluster CPU


def test_a_run_of_a_bad_config_writes_no_run_directory(tmp_path):
    from rgbgrasp_env.protocol import run_benchmark

    with pytest.raises(ValueError, match="unknown materials 'glass'"):
        run_benchmark(ProtocolConfig(policies=GT, materials=("glass",)), tmp_path / "run")
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("run_dir", COMMITTED_RUNS, ids=lambda p: p.name)
def test_every_committed_runs_config_passes_the_checks(run_dir):
    check_run(load_config(run_dir))


def _copy(run_dir: Path, to: Path) -> Path:
    shutil.copytree(run_dir, to, ignore=shutil.ignore_patterns("*.png", "summary*"))
    return to


def test_a_rerun_lacking_rounds_or_of_another_config_is_not_identical(tmp_path):
    same = compare_runs(REFACTOR_CHECK, _copy(REFACTOR_CHECK, tmp_path / "same"))
    assert same.identical and not comparison_problems(same)
    short = _copy(REFACTOR_CHECK, tmp_path / "short")
    lines = (short / "rounds.jsonl").read_text().splitlines()
    (short / "rounds.jsonl").write_text("\n".join(lines[:-3]) + "\n")
    lacking = compare_runs(REFACTOR_CHECK, short)
    assert all(row["identical"] for row in lacking.rows) and not lacking.identical
    assert len(lacking.missing) == 3 and not lacking.extra
    assert comparison_problems(lacking)[0].startswith("the rerun lacks 3 committed rounds")
    backwards = compare_runs(short, REFACTOR_CHECK)  # more rounds than the reference: noted
    assert len(backwards.extra) == 3 and backwards.identical
    other = _copy(REFACTOR_CHECK, tmp_path / "other")
    stored = json.loads((other / "config.json").read_text())
    (other / "config.json").write_text(json.dumps({**stored, "image_size": [240, 320]}))
    another = compare_runs(REFACTOR_CHECK, other)
    assert all(row["identical"] for row in another.rows) and not another.identical
    assert another.config_differences == {"image_size": ([120, 160], [240, 320])}
    assert comparison_problems(another) == ["another config: image_size [120, 160] -> [240, 320]"]
