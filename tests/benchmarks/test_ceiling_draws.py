"""The agent and its ceiling pooled over their own draws, on made-up decision lines whose
rates are known."""

from __future__ import annotations

import json

import pytest

from benchmarks.studies import ceiling_draws


def _line(variant: str, state: int, success: bool, scene: str = "pile") -> dict:
    return {
        "variant": variant,
        "state": f"s{state}",
        "scene": scene,
        "materials": "mixed",
        "outcome": "success" if success else "failure",
        "machine": "test machine",
    }


def test_pools_each_side_over_its_draws_on_the_states_all_decided(tmp_path):
    # 4 states; agent a1 wins s0, s1; a2 wins s0; ceiling c1 wins all, c2 all but s3.
    wins = {"a1": {0, 1}, "a2": {0}, "c1": {0, 1, 2, 3}, "c2": {0, 1, 2}}
    lines = [_line(v, s, s in won) for v, won in wins.items() for s in range(4)]
    lines.append(_line("a1", 9, True))  # decided by one draw only: left out
    run = tmp_path / "run"
    run.mkdir()
    (run / "decisions.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    ceiling_draws.main(
        [
            "--run-dir",
            str(run),
            "--agent",
            "a1",
            "a2",
            "--ceiling",
            "c1",
            "c2",
            "--out-dir",
            str(tmp_path),
            "--name",
            "cd",
        ]  # fmt: skip
    )
    rows = json.loads((tmp_path / "cd.json").read_text())["rows"]
    assert [(r["scene"], r["states"]) for r in rows] == [("pile", 4), ("all", 4)]
    overall = rows[-1]
    assert overall["agent_success_rate"] == pytest.approx(3 / 8)
    assert overall["agent_success_rate_per_draw"] == [0.5, 0.25]
    assert overall["ceiling_success_rate"] == pytest.approx(7 / 8)
    assert overall["difference"] == pytest.approx(3 / 8 - 7 / 8)
    low, high = overall["difference_ci95"]
    assert low < overall["difference"] < high

    with pytest.raises(SystemExit, match="no decisions of c3"):
        ceiling_draws.main(
            [
                "--run-dir",
                str(run),
                "--agent",
                "a1",
                "--ceiling",
                "c3",
                "--out-dir",
                str(tmp_path),
            ]  # fmt: skip
        )
