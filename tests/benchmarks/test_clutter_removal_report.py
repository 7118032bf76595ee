"""The report: its numbers from run directories against a hand computation (torn lines and
uncommitted rounds left out, a round in two directories counted once), the paper's form,
plots, view ranges any label can have (circular-22.5, a user's poses), and where it writes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks.clutter_removal_report import main, output_dir, published_command
from benchmarks.report.plots import write_plots
from benchmarks.report.tables import paper_form_tables
from benchmarks.report.write import write_report
from benchmarks.results_file import RESULTS_DIR
from rgbgrasp_env.protocol import load_runs
from rgbgrasp_env.protocol.statistics import paired_comparisons, summarize, view_ranges


def _write_jsonl(path: Path, records: list[dict]) -> None:
    path.write_text("".join(json.dumps(r) + "\n" for r in records))


def _round(method: str, index: int, objects: int, removed: int, attempts: int, successes: int):
    return {
        "method": method,
        "scene": "pile",
        "materials": "mixed",
        "trajectory": "approach",
        "round": index,
        "seed": index,
        "objects": objects,
        "removed": removed,
        "attempts": attempts,
        "successes": successes,
    }


def _decision(method: str, index: int, outcome: str, rmse: float) -> dict:
    return {
        **_round(method, index, 0, 0, 0, 0),
        "attempt": 0,
        "outcome": outcome,
        "depth_rmse_m": rmse,
        "timing": {"reconstruct_s": 1.0, "cloud_s": 0.5, "detect_s": 0.1},
    }


def test_run_directories_are_read_and_tabled_as_a_hand_computation(tmp_path: Path):
    first, second = tmp_path / "a", tmp_path / "b"
    first.mkdir()
    second.mkdir()
    rounds = [_round("m", 0, 5, 4, 5, 4), _round("m", 1, 5, 2, 3, 2)]
    attempts = [
        _decision("m", 0, "success", 0.010),
        {**_decision("m", 0, "failure", 0.030), "attempt": 1},
        _decision("m", 1, "no_grasp", 0.020),
        _decision("m", 2, "success", 9.0),  # round 2 never committed: ignored
    ]
    _write_jsonl(first / "rounds.jsonl", rounds)
    _write_jsonl(first / "attempts.jsonl", attempts)
    with open(first / "attempts.jsonl", "a") as f:
        f.write('{"method": "m", "torn')
    # A second run directory repeating round 1 (counted once) and adding round 2.
    _write_jsonl(second / "rounds.jsonl", [rounds[1], _round("m", 2, 4, 4, 4, 4)])
    _write_jsonl(second / "attempts.jsonl", [_decision("m", 2, "success", 0.0)])
    (row,) = summarize(*load_runs([first]))
    assert (row["rounds"], row["attempts"], row["success_rate"]) == (2, 8, 0.75)
    assert row["depth_rmse_m"] == pytest.approx(0.02)
    (pooled,) = summarize(*load_runs([first, second]))
    assert pooled["rounds"] == 3 and pooled["attempts"] == 12
    assert pooled["success_rate"] == pytest.approx(10 / 12, abs=1e-4)
    assert pooled["declutter_rate"] == pytest.approx(10 / 14, abs=1e-4)

    circular = [
        {**pooled, "trajectory": f"circular-{d}", "depth_rmse_m": d / 1e5} for d in (90, 360)
    ]
    approach, view_ranges_table = paper_form_tables([pooled, *circular]).split("\n\n###")
    assert "each cell mixed" in approach
    # The pooled cell: 3 rounds, SR 10/12, DR 10/14, RMSE the mean of 10, 30, 20 and 0 mm.
    assert "| m | approach | 3 | 83.3 | 71.4 | 15.0 |" in approach
    assert "| m | circular-90 | 3 | 83.3 | 71.4 | 0.9 |" in view_ranges_table
    assert view_ranges_table.index("circular-90 |") < view_ranges_table.index("circular-360 |")
    plots = write_plots([pooled, *circular], tmp_path / "plots")
    assert [p.name for p in plots] == [
        "clutter_removal_sr_dr.png",
        "clutter_removal_rmse_view_range.png",
    ]
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in plots)


def test_two_rounds_give_intervals_inside_the_possible_range(tmp_path: Path):
    # Two rounds that disagree widely: a t half-width would pass both ends of [0, 1].
    rounds = [_round("a", 0, 5, 1, 5, 1), _round("a", 1, 5, 5, 5, 5)]
    rounds += [_round("b", 0, 5, 5, 5, 5), _round("b", 1, 5, 0, 5, 0)]
    rows = summarize(rounds, [])
    for row in rows:
        for rate in ("success_rate", "declutter_rate"):
            lower, upper = row[f"{rate}_ci95"]
            assert 0.0 <= lower <= row[rate] <= upper <= 1.0
    (paired,) = paired_comparisons(rounds, reference="a")
    for rate in ("success_rate", "declutter_rate"):
        lower, upper = paired[f"{rate}_diff_ci95"]
        assert -1.0 <= lower <= paired[f"{rate}_diff"] <= upper <= 1.0


def _view_range_rounds() -> list[dict]:
    rounds = []
    for trajectory, degrees in (
        ("circular-22.5", 22.5),
        ("circular-90", 90.0),
        ("user-0123456789", 57.3),
        ("approach", 90.0),
    ):
        for i in range(2):
            line = {**_round("rgbgrasp", i, 5, 4 - i, 5, 4 - i), "trajectory": trajectory}
            rounds.append({**line, "view_range_deg": degrees, "depth_rmse_m": 0.004})
    return rounds


def test_any_circular_range_and_a_users_trajectory_are_reported(tmp_path: Path):
    rounds = _view_range_rounds()
    attempts = [
        {**_decision("rgbgrasp", r["round"], "success", 0.001 * (1 + i)), **r, "attempt": 0}
        for i, r in enumerate(rounds)
    ]
    rows = summarize(rounds, attempts)
    tables = paper_form_tables(rows, ["rgbgrasp"], view_ranges(rounds))
    titles = [t.split(":")[0] for t in tables.split("### ")[1:]]
    assert titles == ["approach", "user-0123456789", "circular view ranges"]
    circular_table = tables.split("### circular view ranges")[1]
    assert circular_table.index("circular-22.5 |") < circular_table.index("circular-90 |")
    (pair,) = paired_comparisons(rounds)
    assert (pair["a_trajectory"], pair["b_trajectory"]) == ("circular-22.5", "circular-90")
    _, plots = write_report(rounds, attempts, tmp_path, "vr", method_order=["rgbgrasp"])
    assert {p.name for p in plots} == {"vr_sr_dr.png", "vr_rmse_view_range.png", "vr_paired.png"}
    assert "user-0123456789" in (tmp_path / "vr.md").read_text()


def test_the_report_writes_into_the_run_directory_and_publishes_only_when_asked(
    tmp_path: Path, capsys
):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    rounds = _view_range_rounds()
    _write_jsonl(run_dir / "rounds.jsonl", rounds)
    _write_jsonl(run_dir / "attempts.jsonl", [])
    main([str(run_dir)])
    assert (run_dir / "clutter_removal.md").is_file()
    assert "circular-22.5" in capsys.readouterr().out
    main([str(run_dir), "--out", str(tmp_path / "elsewhere"), "--name", "t"])
    assert (tmp_path / "elsewhere" / "t_paired.json").is_file()
    committed = RESULTS_DIR / "runs" / "approach_rgbd"
    assert output_dir([committed], None, False) != RESULTS_DIR
    assert not output_dir([committed], None, False).is_relative_to(RESULTS_DIR)
    assert output_dir([committed], None, True) == RESULTS_DIR
    assert published_command(["runs/a/", "runs/b/", "--publish"], "clutter_removal") == (
        "python -m benchmarks.clutter_removal_report runs/a/ runs/b/ "
        "--out benchmarks/results --name clutter_removal"
    )
    with pytest.raises(SystemExit):
        main([str(run_dir), "--publish", "--out", str(tmp_path)])  # one or the other
    with pytest.raises(SystemExit, match="no committed rounds"):
        main([str(tmp_path / "elsewhere")])


def test_rounds_of_one_name_built_otherwise_are_not_pooled(tmp_path: Path, capsys):
    """Two directories giving rounds of `m`: pooled where their records agree, refused where
    they differ (naming what), warned where one has no record."""
    dirs = [tmp_path / name for name in ("new", "old")]
    for index, run_dir in enumerate(dirs):
        run_dir.mkdir()
        _write_jsonl(run_dir / "rounds.jsonl", [_round("m", index, 5, 5, 5, 5)])
        _write_jsonl(run_dir / "attempts.jsonl", [_decision("m", index, "success", 0.01)])
    record = {"sha256": "a" * 64, "record": {"class": "x.Policy", "floor": 0.014}}
    (dirs[0] / "policies.json").write_text(json.dumps({"m": record}))
    out = ["--out", str(tmp_path / "tables"), "--reference", "m"]
    main([*map(str, dirs), *out])
    assert "holds no record of how it was built" in capsys.readouterr().err
    (dirs[1] / "policies.json").write_text(json.dumps({"m": record}))
    main([*map(str, dirs), *out])
    assert "no record" not in capsys.readouterr().err
    other = {"sha256": "b" * 64, "record": {"class": "x.Policy", "floor": 0.0}}
    (dirs[1] / "policies.json").write_text(json.dumps({"m": other}))
    with pytest.raises(SystemExit, match="built otherwise .floor: 0.014 -> 0.0"):
        main([*map(str, dirs), *out])
    # A directory whose rounds of `m` are all shadowed by the first gives none: no conflict.
    _write_jsonl(dirs[1] / "rounds.jsonl", [_round("m", 0, 5, 5, 5, 5)])
    main([*map(str, dirs), *out])
