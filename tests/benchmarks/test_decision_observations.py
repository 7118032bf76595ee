"""The study that sets decision-benchmark runs of other observations side by side: draws pooled
per state, paired by state across run directories, and run directories of other pools or
without the variants named refused."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks.studies.decision_observations import main, parse_entry


def _run_dir(root: Path, name: str, num_views: int, outcomes: dict[str, str], pool="abc"):
    """A run directory whose variants decided states s0, s1, ... ("s" success, "a" approach
    collision, "n" no grasp), each fit taking 10 s."""
    run_dir = root / name
    run_dir.mkdir()
    environment = {"num_views": num_views, "image_size": [48, 64], "robot": "panda"}
    config = {"environment": environment, "states_file": "x", "states_sha256": pool}
    (run_dir / "config.json").write_text(json.dumps(config))
    outcome = {"s": "success", "a": "failure", "n": "no_grasp"}
    lines = [
        {
            "variant": v,
            "state": f"s{i}",
            "scene": "pile",
            "materials": "mixed",
            "outcome": outcome[c],
            "failure_reason": "approach_collision" if c == "a" else "",
            "timing": {"reconstruct_s": 10.0},
            "depth_rmse_m": 0.006,
            "machine": "M",
        }
        for v, seq in outcomes.items()
        for i, c in enumerate(seq)
    ]
    (run_dir / "decisions.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    return run_dir


def test_draws_are_pooled_and_paired_by_state_across_run_dirs(tmp_path):
    twelve = _run_dir(tmp_path, "twelve", 12, {"seed-0": "ssaa", "seed-3": "sssa", "gt": "ssss"})
    twentyfour = _run_dir(tmp_path, "twentyfour", 24, {"rgbgrasp": "ssna"})
    out = tmp_path / "out"
    main(
        [
            "--entry",
            f"12 views={twelve}:seed-0,seed-3",
            "--entry",
            f"24 views={twentyfour}:rgbgrasp",
        ]
        + ["--entry", f"ceiling={twelve}:gt", "--out", str(out)]
    )
    rows = json.loads((out / "decision_observations.json").read_text())["rows"]
    by = {(r["entry"], r["scene"]): r for r in rows}
    pooled = by[("12 views", "all")]
    assert (pooled["num_views"], pooled["states"]) == (12, 4)
    assert pooled["success_rate"] == pytest.approx(5 / 8, abs=1e-4)
    assert pooled["success_rate_per_draw"] == [0.5, 0.75]
    assert pooled["failed_approach_collision"] == pytest.approx(3 / 8, abs=1e-4)
    more = by[("24 views", "pile")]
    assert (more["num_views"], more["no_grasp"], more["reconstruct_s"]) == (24, 0.25, 10.0)
    paired = json.loads((out / "decision_observations_paired.json").read_text())["rows"]
    pairs = {(r["entry"], r["against"], r["scene"]): r for r in paired}
    assert set(pairs) == {
        (e, "12 views", scene) for e in ("24 views", "ceiling") for scene in ("pile", "all")
    }
    diff = pairs[("24 views", "12 views", "all")]
    assert diff["difference"] == pytest.approx(2 / 4 - 5 / 8, abs=1e-4)
    lo, hi = diff["difference_ci95"]
    assert lo < diff["difference"] < hi
    assert (out / "decision_observations_paired.md").read_text().count("| 24 views |") == 2


def test_other_pools_missing_variants_and_bad_entries_are_refused(tmp_path):
    a = _run_dir(tmp_path, "a", 12, {"x": "ss"})
    b = _run_dir(tmp_path, "b", 24, {"x": "sa"}, pool="other")
    with pytest.raises(SystemExit, match="different pools"):
        main(["--entry", f"A={a}:x", "--entry", f"B={b}:x", "--out", str(tmp_path / "o")])
    with pytest.raises(SystemExit, match="holds no decisions of y"):
        main(["--entry", f"A={a}:x", "--entry", f"B={a}:y", "--out", str(tmp_path / "o")])
    with pytest.raises(ValueError, match="LABEL=RUN_DIR:VARIANT"):
        parse_entry(f"{a}:x")
    assert parse_entry("12 views=runs/d:a, b") == ("12 views", Path("runs/d"), ("a", "b"))


def test_cells_can_be_picked_and_the_view_trajectory_is_shown(tmp_path):
    arc = _run_dir(tmp_path, "arc", 12, {"rgbgrasp": "ssaa"})
    lines = [json.loads(x) for x in (arc / "decisions.jsonl").read_text().splitlines()]
    for x in lines[2:]:
        x["materials"] = "diffuse"  # s2, s3: another cell, which the 360 run did not decide
    (arc / "decisions.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    circle = _run_dir(tmp_path, "circle", 12, {"rgbgrasp": "sa"})
    config = json.loads((circle / "config.json").read_text())
    config["environment"]["view_trajectory"] = "circular-360"
    (circle / "config.json").write_text(json.dumps(config))
    out = tmp_path / "out"
    entries = ["--entry", f"arc={arc}:rgbgrasp", "--entry", f"360={circle}:rgbgrasp"]
    main([*entries, "--materials", "mixed", "--out", str(out)])
    rows = json.loads((out / "decision_observations.json").read_text())["rows"]
    by = {(r["entry"], r["materials"]): r for r in rows}
    assert set(by) == {(e, m) for e in ("arc", "360") for m in ("mixed", "all")}
    assert by[("arc", "all")]["states"] == 2 and by[("arc", "all")]["success_rate"] == 1.0
    assert by[("arc", "all")]["views_along"] == "the pool's trajectory"
    assert by[("360", "all")]["views_along"] == "circular-360"
    with pytest.raises(SystemExit, match="holds no decisions of rgbgrasp in the cells asked"):
        main([*entries, "--materials", "specular", "--out", str(out)])


def test_pairs_add_single_comparisons(tmp_path, capsys):
    arc = _run_dir(tmp_path, "arc", 12, {"rgbgrasp": "ssaa", "fused": "saaa", "gt": "ssss"})
    out = tmp_path / "out"
    entries = [f"rgbgrasp={arc}:rgbgrasp", f"fused={arc}:fused", f"ceiling={arc}:gt"]
    args = [x for e in entries for x in ("--entry", e)] + ["--out", str(out)]
    main([*args, "--against", "ceiling", "--pair", "rgbgrasp=fused", "--pair", "fused=ceiling"])
    paired = json.loads((out / "decision_observations_paired.json").read_text())["rows"]
    pairs = [(r["entry"], r["against"]) for r in paired if r["scene"] == "all"]
    # The --against rows first, then each pair not already among them, once.
    assert pairs == [("rgbgrasp", "ceiling"), ("fused", "ceiling"), ("rgbgrasp", "fused")]
    (mine,) = [r for r in paired if r["scene"] == "all" and r["against"] == "fused"]
    assert mine["difference"] == pytest.approx(2 / 4 - 1 / 4, abs=1e-4)
    main([*args, "--pair", "rgbgrasp=fused"])  # a pair alone: no default --against
    paired = json.loads((out / "decision_observations_paired.json").read_text())["rows"]
    assert {(r["entry"], r["against"]) for r in paired} == {("rgbgrasp", "fused")}
    for bad, message in [("rgbgrasp", "LABEL=AGAINST"), ("rgbgrasp=vgn", "names no entry")]:
        with pytest.raises(SystemExit):
            main([*args, "--pair", bad])
        assert message in capsys.readouterr().err
