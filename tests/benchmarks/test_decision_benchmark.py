"""The decision benchmark's command line end to end at tiny settings: the pool built from a
logged run, two depth methods deciding on its two states, `--resume` completing a cut run
without a duplicate, a rerun without it refused, and the tables in the shared results shape."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks.decision.run_dir import (
    VIEW_POSES_FILE,
    load_run_config,
    observation_arguments,
    run_view_trajectory,
)
from benchmarks.decision.tables import CHOSEN, reproducing_command, undecided_states
from benchmarks.decision.worker import DecisionLog
from benchmarks.decision_benchmark import main
from rgbgrasp_env.protocol import read_jsonl, run_benchmark
from rgbgrasp_env.protocol.config import load_config
from rgbgrasp_env.protocol.decision_states import read_states
from rgbgrasp_env.protocol.diagnosis import KINDS
from rgbgrasp_env.trajectories import TrajectoryConfig, make_trajectory, trajectory_label
from rgbgrasp_task.frames import look_at
from rgbgrasp_task.workspace import Workspace
from tests.tiny import tiny_config

LOGGED = tiny_config(("gt-depth", "rgbd-fused"))
OBSERVATION = ["--num-views", "3", "--image-size", "48", "64", "--robot", "flying"]


@pytest.fixture(scope="module")
def states_file(tmp_path_factory) -> Path:
    run_dir = tmp_path_factory.mktemp("logged")
    assert run_benchmark(LOGGED, run_dir) == 0
    path = run_dir / "states.jsonl"
    main(
        ["build-states", "--from-runs", str(run_dir), "--sources", "gt-depth", "rgbd-fused"]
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
    main(["run", *common, "--max-decisions", "3"])  # cut short, as a crash would
    assert len(read_jsonl(out / "decisions.jsonl")) == 3
    with pytest.raises(SystemExit, match="--resume"):
        main(["run", *common])
    main(["run", *common, "--resume"])
    lines = read_jsonl(out / "decisions.jsonl")
    pairs = [(x["variant"], x["state"]) for x in lines]
    assert len(pairs) == len(set(pairs)) == 4
    assert {x["threads"] for x in lines} == {1}
    for x in lines:
        assert x["outcome"] in ("success", "failure", "no_grasp")
        assert (x["kind"] in KINDS) == (x["grasp_pose"] is not None)
    main(["run", *common, "--resume"])  # nothing left: no line added
    assert len(read_jsonl(out / "decisions.jsonl")) == 4

    table = json.loads((results / "decision_benchmark.json").read_text())
    # the tables' command decides in this run directory again: its observation and --out
    assert table["command"] == " ".join(
        ["python -m benchmarks.decision_benchmark run --methods gt-depth rgbd-fused", *OBSERVATION]
        + ["--out", str(out)]
    )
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
    shown = (results / "decision_benchmark_paired.md").read_text()
    assert "| variant | reference | states | success_rate | reference_success_rate | pile " in shown
    assert "| rgbd-fused | gt-depth | 2 |" in shown

    capsys.readouterr()
    main(["report", "--states", str(states_file), "--out", str(out), "--results", str(results)]
         + ["--chosen", "rgbd-fused"])  # fmt: skip
    assert "| rgbd-fused | rgbd-fused | True |" in capsys.readouterr().out


def test_a_run_dir_of_other_settings_is_refused(states_file, tmp_path):
    out = tmp_path / "run"
    common = ["--states", str(states_file), "--out", str(out), "--results", str(tmp_path)]
    main(["run", *common, "--methods", "gt-depth", *OBSERVATION, "--max-decisions", "1"])
    with pytest.raises(SystemExit, match="other settings"):
        main(
            [
                "run",
                *common,
                "--methods",
                "gt-depth",
                "--resume",
                *OBSERVATION[:-2],
                "--robot",
                "panda",
            ]
        )


def test_a_run_dirs_environment_loads_as_it_was_decided_in(states_file, tmp_path):
    """`load_run_config` rebuilds the run's environment settings (its fingers too); the
    clutter-removal loader refuses the file instead of reading defaults from it."""
    out = tmp_path / "run"
    main(["run", "--states", str(states_file), "--out", str(out), "--results", str(tmp_path)]
         + ["--methods", "gt-depth", *OBSERVATION, "--max-decisions", "1"])  # fmt: skip
    config = load_run_config(out)
    assert (config.num_views, config.image_size, config.robot) == (3, (48, 64), "flying")
    assert config.fingers == LOGGED.fingers
    with pytest.raises(ValueError, match="unknown fields .*environment"):
        load_config(out)


def test_states_seen_along_another_trajectory_keep_it_through_resume_and_verify(
    states_file, tmp_path, capsys
):
    out = tmp_path / "run"
    common = ["--states", str(states_file), "--out", str(out), "--results", str(tmp_path)]
    common += ["--methods", "gt-depth", *OBSERVATION]
    with pytest.raises(SystemExit, match="--view-trajectory: unknown trajectory 'circle-9'"):
        main(["run", *common, "--view-trajectory", "circle-9"])
    main(["run", *common, "--view-trajectory", "circular-360", "--max-decisions", "1"])
    assert run_view_trajectory(out) == "circular-360"
    assert load_run_config(out).num_views == 3  # the key is not a ProtocolConfig field
    (line,) = read_jsonl(out / "decisions.jsonl")
    assert (line["trajectory"], line["views_along"]) == ("approach", "circular-360")
    assert observation_arguments(out)[-4:-2] == ["--view-trajectory", "circular-360"]
    command = json.loads((tmp_path / "decision_benchmark.json").read_text())["command"]
    assert "--view-trajectory circular-360" in command and "--materials" not in command
    # Had the run decided other cells than all of its pool's, the command would name them.
    assert "--materials diffuse" in reproducing_command(out, [{**line, "materials": "diffuse"}])
    assert f"holds no variant {CHOSEN!r} (--chosen)" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="other settings"):
        main(["run", *common, "--resume"])  # the pool's own trajectory: another observation
    main(["run", *common, "--view-trajectory", "circular-360", "--resume"])
    capsys.readouterr()
    main(["verify", "gt-depth", "--states", str(states_file), "--out", str(out)])
    assert "2 of 2 decisions made again as logged" in capsys.readouterr().out
    # Seen along the arc of the pool instead, the same states give other views.
    arc = tmp_path / "arc"
    main(["run", *common[:3], str(arc), *common[4:], "--max-decisions", "1"])
    assert run_view_trajectory(arc) is None
    (arc_line,) = read_jsonl(arc / "decisions.jsonl")
    assert "views_along" not in arc_line and arc_line["state"] == line["state"]
    assert arc_line["depth_rmse_m"] == 0.0 and arc_line["num_points"] != line["num_points"]


def test_a_users_poses_as_view_trajectory_live_in_the_run_directory(states_file, tmp_path, capsys):
    """A .npy given to --view-trajectory is copied into the run directory and named by its
    label: the run resumes and verifies without the original file, from any path to it."""
    poses = make_trajectory(
        "circular-270", Workspace(), 3, TrajectoryConfig(), np.random.default_rng(0)
    ).T_world_cam
    given = tmp_path / "mine.npy"
    np.save(given, poses)
    label = trajectory_label(poses)
    out = tmp_path / "run"
    common = ["--states", str(states_file), "--out", str(out), "--results", str(tmp_path)]
    common += ["--methods", "gt-depth", *OBSERVATION]
    with pytest.raises(SystemExit, match="--view-trajectory: .*missing.npy"):
        main(["run", *common, "--view-trajectory", str(tmp_path / "missing.npy")])
    main(["run", *common, "--view-trajectory", str(given), "--max-decisions", "1"])
    kept = out / VIEW_POSES_FILE
    np.testing.assert_array_equal(np.load(kept), poses)
    assert run_view_trajectory(out) == label
    (line,) = read_jsonl(out / "decisions.jsonl")
    assert line["views_along"] == label
    assert observation_arguments(out)[-4:-2] == ["--view-trajectory", str(kept.resolve())]
    given.unlink()  # the run directory's copy is what it decides and verifies along
    main(["run", *common, "--view-trajectory", str(kept), "--resume"])
    assert {x["views_along"] for x in read_jsonl(out / "decisions.jsonl")} == {label}
    capsys.readouterr()
    main(["verify", "gt-depth", "--states", str(states_file), "--out", str(out)])
    assert "2 of 2 decisions made again as logged" in capsys.readouterr().out
    other = tmp_path / "other.npy"
    np.save(other, poses[::-1].copy())
    with pytest.raises(SystemExit, match="other settings"):
        main(["run", *common, "--view-trajectory", str(other), "--resume"])


def test_states_whose_views_cannot_be_captured_get_no_decision(states_file, tmp_path, capsys):
    """A view too near the table is refused before anything moves: the state gets no line (no
    made-up outcome) and the run says which states; having decided nothing, it has no table."""
    good = make_trajectory("approach", Workspace(), 3, TrajectoryConfig(), np.random.default_rng(0))
    poses = good.T_world_cam.copy()
    poses[1] = look_at(Workspace().table_center + [0.0, 0.02, 0.01], Workspace().table_center)
    np.save(tmp_path / "onto_the_table.npy", poses)
    out = tmp_path / "run"
    with pytest.raises(SystemExit, match="holds no decision on these states yet"):
        main(["run", "--states", str(states_file), "--out", str(out), "--results", str(tmp_path),
              "--methods", "gt-depth", *OBSERVATION, "--max-decisions", "2",
              "--view-trajectory", str(tmp_path / "onto_the_table.npy")])  # fmt: skip
    assert read_jsonl(out / "decisions.jsonl") == []
    captured = capsys.readouterr()
    assert "no decision, the views cannot be captured: " in captured.out
    assert "2 decisions not made: the views of 2 states cannot be captured" in captured.err


def test_undecided_states_are_counted_in_each_variants_cells(states_file):
    states = read_states(states_file)
    assert {(s.scene, s.materials) for s in states} == {("pile", "mixed")} and len(states) == 2
    line = {"scene": "pile", "materials": "mixed"}
    lines = [{**line, "variant": "a", "state": states[0].id}]
    lines += [{**line, "variant": "b", "state": s.id} for s in states]
    lines += [{"variant": "c", "state": "elsewhere", "scene": "packed", "materials": "mixed"}]
    assert undecided_states(lines, states) == {"a": (1, 2)}  # c decided no cell of these


def test_decision_log_prices_what_is_left_per_variant(tmp_path, capsys):
    log = DecisionLog(tmp_path / "d.jsonl", 4, 0, variants=["nerf", "nerf", "depth", "depth"],
                      parallel=2)  # fmt: skip
    line = {"state": "s", "outcome": "success", "kind": None}
    log.on_done(("nerf", "s0"), {**line, "variant": "nerf", "wall_s": 10.0})
    # One nerf decision left at 10 s, two depth ones priced at the slowest mean until one ends.
    assert log.seconds_left() == (10.0 + 2 * 10.0) / 2
    log.on_done(("depth", "s0"), {**line, "variant": "depth", "wall_s": 2.0})
    assert log.seconds_left() == (10.0 + 2.0) / 2
    assert capsys.readouterr().out.splitlines()[-1].endswith("2.0 s | ~6 s left")
    log.on_error(("nerf", "s1"), "Traceback ...")
    assert log.seconds_left() == 2.0 / 2
    log.on_done(("depth", "s1"), {"variant": "depth", "state": "s1", "capture_refused": "why"})
    assert log.seconds_left() == 0.0 and log.refused == ["s1"]
    log.close()
    assert len(read_jsonl(tmp_path / "d.jsonl")) == 2  # a refused capture writes no line


def test_worker_processes_make_the_serial_decisions(states_file, tmp_path):
    def decisions(out: Path, *extra: str) -> list[str]:
        main(["run", "--states", str(states_file), "--out", str(out), "--results", str(tmp_path)]
             + ["--methods", "gt-depth", *OBSERVATION, *extra])  # fmt: skip
        varying = ("timing", "wall_s", "machine", "threads")
        lines = read_jsonl(out / "decisions.jsonl")
        kept = [{k: v for k, v in x.items() if k not in varying} for x in lines]
        return sorted(json.dumps(x, sort_keys=True) for x in kept)

    assert decisions(tmp_path / "serial") == decisions(tmp_path / "parallel", "--workers", "2")


def _spec(**options):
    return {"options": {"method": "rgbgrasp", "reconstructor_options": options}}


def _lines(
    outcomes: dict[str, str], rmse: dict[str, float], machines: dict[str, str] | None = None
) -> list[dict]:
    """Decision lines of variants on states s0, s1, ...: "s" a success, "f" a failure; each
    variant's fits give the depth RMSE `rmse[variant]` + 0.001 * the state's index, on the
    machine `machines[variant]` ("A" by default)."""
    return [
        {
            "variant": v,
            "state": f"s{i}",
            "scene": "pile",
            "materials": "mixed",
            "outcome": {"s": "success", "f": "failure"}[c],
            "depth_rmse_m": rmse[v] + 0.001 * i,
            "machine": (machines or {}).get(v, "A"),
        }
        for v, seq in outcomes.items()
        for i, c in enumerate(seq)
    ]


def test_variants_sharing_a_fit_cache_are_set_against_the_one_that_trained():
    from benchmarks.decision.tables import fit_references, paired

    specs = {
        "rgbgrasp": _spec(),
        "trained": _spec(fit_cache="runs/c"),
        "reused": _spec(fit_cache="runs/c", depth_estimate="first-opaque"),
        "other-seed": _spec(fit_cache="runs/c", **{"trainer.seed": 1}),  # its own fits there
        "elsewhere": _spec(fit_cache="runs/d"),
    }
    outcomes = {"rgbgrasp": "fff", "trained": "sfs", "reused": "ssf", "other-seed": "fff"}
    outcomes["elsewhere"] = "sss"
    rmse = {"rgbgrasp": 0.01, "trained": 0.006, "reused": 0.006, "other-seed": 0.007}
    lines = _lines(outcomes, {**rmse, "elsewhere": 0.006})
    refs = fit_references(specs, lines)
    assert refs == {"reused": "trained"}  # 'elsewhere' is alone with its cache
    rows = paired(lines, [("pile", "mixed")], "rgbgrasp", refs)
    same = [r for r in rows if (r["variant"], r["reference"]) == ("reused", "trained")]
    assert [r["scene"] for r in same] == ["pile", "all"]
    assert same[0]["difference"] == 0 and same[0]["states"] == 3
    assert not [r for r in rows if r["reference"] == "trained" and r["variant"] != "reused"]
    assert paired(lines, [("pile", "mixed")], "rgbgrasp") == [
        r for r in rows if r["reference"] != "trained"
    ]


def test_the_paired_table_shows_one_line_per_variant_and_reference():
    from benchmarks.decision.tables import paired, paired_by_cell

    outcomes = {"gt-depth": "ssssssss", "rgbgrasp": "ffffffff", "other": "ssssssfs"}
    rows = paired(_lines(outcomes, dict.fromkeys(outcomes, 0.0)), [("pile", "mixed")], "other")
    shown = paired_by_cell(rows)
    assert [(x["variant"], x["reference"]) for x in shown] == [
        ("rgbgrasp", "gt-depth"), ("other", "gt-depth"), ("rgbgrasp", "other")
    ]  # fmt: skip
    first = shown[0]
    assert (first["states"], first["success_rate"], first["reference_success_rate"]) == (8, 0, 1)
    assert first["pile mixed"] == first["all"]  # one cell: the same states
    assert first["all"].startswith("**-1.00 [") and first["all"].endswith("]**")
    long = next(r for r in rows if (r["variant"], r["scene"]) == ("other", "all"))
    assert not long["significant"]
    lo, hi = long["difference_ci95"]
    assert shown[1]["all"] == f"{long['difference']:+.2f} [{lo:.2f}, {hi:.2f}]"


def test_draws_of_one_configuration_are_pooled_over_their_fits():
    from benchmarks.decision.draws import draw_groups, pooled_rows

    specs = {
        "gt-depth": {"options": {"method": "gt-depth"}},
        "rgbgrasp": _spec(),
        "again": _spec(),  # trained again on the same machine: the same fits, no new draw
        "rerun": _spec(fit_cache="runs/c"),  # another machine's fits
        "seed-1": _spec(fit_cache="runs/c", **{"trainer.seed": 1}),
        "rerun-detector": {**_spec(fit_cache="runs/c"), "factory": "x"},  # alone in its kind
        "fast": _spec(**{"trainer.rays_per_batch": 1024}),
        "fast-seed-1": _spec(**{"trainer.rays_per_batch": 1024, "trainer.seed": 1}),
        # read off the default's fits: its first two draws
        "front": _spec(depth_estimate="first-opaque"),
        "front-rerun": _spec(fit_cache="runs/c", depth_estimate="first-opaque"),
    }
    outcomes = {
        "gt-depth": "ssss",
        "rgbgrasp": "sssf",
        "again": "ffff",
        "rerun": "ssff",
        "seed-1": "sfsf",
        "rerun-detector": "ffff",
        "fast": "sfff",
        "fast-seed-1": "fff",  # not done yet: pooled on the states both fast draws decided
        "front": "ssss",
        "front-rerun": "sfff",
    }
    rmse = {v: 0.001 * i for i, v in enumerate(outcomes)}
    machines = {"rerun": "B", "seed-1": "B", "front-rerun": "B"}
    lines = _lines(outcomes, rmse, machines)
    assert draw_groups(specs, lines) == {
        "rgbgrasp": ["rgbgrasp", "rerun", "seed-1"],
        "fast": ["fast", "fast-seed-1"],
        "front": ["front", "front-rerun"],
    }
    rows = pooled_rows(lines, specs, [("pile", "mixed")], ("gt-depth",), "rgbgrasp")
    by = {(r["configuration"], r["reference"], r["scene"]): r for r in rows}
    assert set(by) == {
        (c, ref, scene)
        for c in ("rgbgrasp", "fast", "front")
        for ref in ("gt-depth", "rgbgrasp")
        if c != ref
        for scene in ("pile", "all")
    }
    default = by[("rgbgrasp", "gt-depth", "pile")]
    assert (default["fits"], default["states"]) == (3, 4)
    assert default["success_rate"] == pytest.approx(7 / 12, abs=1e-4)
    assert default["success_rate_per_fit"] == [0.75, 0.5, 0.5]
    assert default["difference"] == pytest.approx(7 / 12 - 1, abs=1e-4)
    lo, hi = default["difference_ci95"]
    assert -1 <= lo < default["difference"] < hi <= 1
    fast = by[("fast", "rgbgrasp", "pile")]  # other fits: against all three draws
    assert (fast["states"], fast["paired_states"], fast["same_fits"]) == (3, 3, False)
    assert fast["reference_draws"] == "rgbgrasp, rerun, seed-1"
    assert fast["success_rate"] == pytest.approx(1 / 6, abs=1e-4)
    assert fast["difference"] == pytest.approx(1 / 6 - 7 / 9, abs=1e-4)
    front = by[("front", "rgbgrasp", "pile")]  # the same fits: against those two draws only
    assert (front["same_fits"], front["reference_draws"]) == (True, "rgbgrasp, rerun")
    assert front["difference"] == pytest.approx(5 / 8 - 5 / 8, abs=1e-4)


def test_draws_are_told_by_the_built_records_where_the_run_has_them():
    from benchmarks.decision.draws import draw_groups, pooled_rows, same_configuration

    def gt_record(seed: int, retry: int | None = 1024) -> dict:
        detector = {"class": "rgbgrasp_agent.grasping.antipodal.config.AntipodalDetectorConfig"}
        if retry is not None:  # None: recorded before the setting existed
            detector["retry_contacts"] = retry
        reconstructor = {"config": {"seed": seed, "max_points": 50000}}
        return {"record": {"detector": {"config": detector}, "reconstructor": reconstructor}}

    # The retry named in one spec, the default when the other ran; the first gt-depth ran before
    # the retry existed (its class says it did nothing then: another configuration).
    gt = {"method": "gt-depth"}
    specs = {
        "gt-depth": {"options": gt},
        "gt-retry": {"options": {**gt, "detector_options": {"retry_contacts": 1024}}},
        "gt-seed-1": {"options": {**gt, "reconstructor_options": {"seed": 1}}},
        "gt-seed-2": {"options": {**gt, "reconstructor_options": {"seed": 2}}},
    }
    records = {
        "gt-depth": gt_record(0, retry=None),
        "gt-retry": gt_record(0),
        "gt-seed-1": gt_record(1),
        "gt-seed-2": gt_record(2),
    }
    assert same_configuration(records["gt-retry"]["record"], records["gt-seed-1"]["record"])
    assert not same_configuration(records["gt-depth"]["record"], records["gt-retry"]["record"])
    outcomes = {"gt-depth": "ssss", "gt-retry": "sssf", "gt-seed-1": "ssss", "gt-seed-2": "ssfs"}
    lines = [{**x, "depth_rmse_m": 0.0} for x in _lines(outcomes, dict.fromkeys(outcomes, 0.0))]
    # Ground truth's depth RMSE is 0 whatever its cloud: no sign of the same fits. By the specs
    # alone the retry's seeds would pool with the first gt-depth, which lacks the retry.
    assert draw_groups(specs, lines) == {"gt-depth": ["gt-depth", "gt-seed-1", "gt-seed-2"]}
    assert draw_groups(specs, lines, records) == {
        "gt-retry": ["gt-retry", "gt-seed-1", "gt-seed-2"]
    }
    # The pooled reference is compared with the first gt-depth, never with itself.
    rows = pooled_rows(lines, specs, [("pile", "mixed")], ("gt-retry", "gt-depth"), None, records)
    assert {(r["configuration"], r["reference"], r["scene"]) for r in rows} == {
        ("gt-retry", "gt-depth", "pile"),
        ("gt-retry", "gt-depth", "all"),
    }
    row = rows[0]
    assert (row["fits"], row["states"], row["reference_draws"]) == (3, 4, "gt-depth")
    assert row["success_rate"] == pytest.approx(10 / 12, abs=1e-4)
    assert row["difference"] == pytest.approx(10 / 12 - 1, abs=1e-4)


def test_same_fits_by_cache_by_machine_or_by_depth():
    from benchmarks.decision.draws import same_fits

    def lines(rmse: float, machine: str = "A", reused: bool = False) -> list[dict]:
        timing = {"reconstruction_reused": 1.0} if reused else {}
        return [{"state": "s0", "depth_rmse_m": rmse, "machine": machine, "timing": timing}]

    default, front = _spec(), _spec(depth_estimate="first-opaque")
    cached, cached_front = _spec(fit_cache="c"), _spec(fit_cache="c", depth_estimate="first-opaque")
    assert same_fits(cached, lines(0.1), cached_front, lines(0.2, "B", reused=True))  # one cache
    assert same_fits(default, lines(0.1), front, lines(0.2))  # trained alike on machine A
    assert not same_fits(default, lines(0.1), front, lines(0.2, "B"))
    assert not same_fits(default, lines(0.1), _spec(**{"trainer.seed": 1}), lines(0.2))
    # Loaded from another cache: the machine says nothing, the depth to the bit does.
    assert not same_fits(default, lines(0.1), _spec(fit_cache="d"), lines(0.2, reused=True))
    assert same_fits(default, lines(0.1), _spec(fit_cache="d"), lines(0.1, reused=True))


def test_verify_makes_logged_decisions_again_and_names_a_difference(states_file, tmp_path, capsys):
    out = tmp_path / "run"
    common = ["--states", str(states_file), "--out", str(out), "--results", str(tmp_path)]
    main(["run", *common, "--methods", "gt-depth", *OBSERVATION])
    before = (out / "decisions.jsonl").read_text()
    capsys.readouterr()
    main(["verify", "gt-depth", *common[:4], "--count", "5"])
    printed = capsys.readouterr().out
    assert "2 of 2 decisions made again as logged" in printed  # the pool holds two states
    assert (out / "decisions.jsonl").read_text() == before  # nothing written
    lines = read_jsonl(out / "decisions.jsonl")
    lines[0]["width"] += 0.001  # as if the code had changed the grasp
    (out / "decisions.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    with pytest.raises(SystemExit) as stop:
        main(["verify", "gt-depth", *common[:4]])
    assert stop.value.code == 1
    printed = capsys.readouterr().out
    assert f"gt-depth {lines[0]['state']}: width" in printed
    assert "1 of 2 decisions made again as logged" in printed
    assert "built otherwise" not in printed
    records = json.loads((out / "policies.json").read_text())
    records["gt-depth"]["record"]["select"] = "another:rule"  # as a changed default would
    records["gt-depth"]["sha256"] = "0" * 64
    (out / "policies.json").write_text(json.dumps(records))
    with pytest.raises(SystemExit):
        main(["verify", "gt-depth", *common[:4]])
    printed = capsys.readouterr().out
    assert "gt-depth is built otherwise than when it was logged (select:" in printed
    with pytest.raises(SystemExit, match="no variant"):
        main(["verify", "rgbgrasp", *common[:4]])


def test_a_resume_with_a_variant_built_otherwise_is_refused(states_file, tmp_path):
    out = tmp_path / "run"
    common = ["--states", str(states_file), "--out", str(out), "--results", str(tmp_path)]
    main(["run", *common, "--methods", "gt-depth", *OBSERVATION, "--max-decisions", "1"])
    records = json.loads((out / "policies.json").read_text())
    assert records["gt-depth"]["record"]["hand"]["max_width"] == 0.08
    records["gt-depth"]["record"]["select"] = "another:rule"  # as a changed default would
    records["gt-depth"]["sha256"] = "0" * 64
    (out / "policies.json").write_text(json.dumps(records))
    with pytest.raises(SystemExit, match="built otherwise .*select"):
        main(["run", *common, "--methods", "gt-depth", *OBSERVATION, "--resume"])
    assert len(read_jsonl(out / "decisions.jsonl")) == 1
