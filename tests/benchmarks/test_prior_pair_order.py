"""The rank loss's local pairs scored for a prior: a reversed prior is always wrong, the
ground-truth stand-in almost never, and a wider tie gap keeps fewer pairs."""

from __future__ import annotations

import json

import numpy as np

from benchmarks.studies import prior_pair_order


def _shard(path, views: int = 3, h: int = 48, w: int = 64) -> None:
    rng = np.random.default_rng(0)
    rows = np.linspace(0.45, 0.6, h)[:, None] * np.ones((1, w))
    depth = np.repeat(rows[None], views, 0).astype(np.float32)
    seg = np.zeros((views, h, w), np.int16)
    for v in range(views):  # a box of 2-3 cm height and a 4 mm rim on each view
        top, left = rng.integers(4, h - 24), rng.integers(4, w - 30)
        depth[v, top : top + 20, left : left + 26] -= 0.025
        depth[v, top + 9 : top + 11, left : left + 26] -= 0.004
        seg[v, top : top + 20, left : left + 26] = 1
    rgb = rng.integers(0, 255, (views, h, w, 3), dtype=np.uint8)
    np.savez(path, rgb=rgb, depth_m=depth, segmentation=seg, material=np.array(["diffuse"] * 3))


def test_pairs_of_a_reversed_prior_are_wrong_and_the_stand_ins_right(tmp_path) -> None:
    _shard(tmp_path / "shard_00000.npz")
    shards = [tmp_path / "shard_00000.npz"]
    truth = {}
    with np.load(shards[0]) as z:
        for rgb, d in zip(z["rgb"], z["depth_m"], strict=True):
            truth[rgb.tobytes()] = d

    def reversed_prior(rgb: np.ndarray) -> np.ndarray:
        return -truth[rgb.tobytes()]

    counts, views = prior_pair_order.count_pairs(reversed_prior, shards, 200, seed=0)
    rows = {(r["prior"], r["tie_gap"]): r for r in prior_pair_order.rows_of(counts, views)}
    assert views == 3
    for gap in prior_pair_order.TIE_GAPS:
        assert rows[("learned", gap)]["wrong_rate"] > 0.95
        assert rows[("stand-in", gap)]["wrong_rate"] < 0.05
    kept = [rows[("stand-in", g)]["pairs_kept"] for g in prior_pair_order.TIE_GAPS]
    assert kept[0] > kept[-1] > 0
    # The rim's pairs are fine steps: a narrow tie gap keeps some, the loss's default fewer.
    assert rows[("stand-in", 0.02)]["fine_share"] > rows[("stand-in", 0.1)]["fine_share"]


def test_the_study_writes_its_table_from_the_shipped_prior(tmp_path) -> None:
    (tmp_path / "data").mkdir()
    _shard(tmp_path / "data" / "shard_00000.npz")
    prior_pair_order.main(
        ["--data", str(tmp_path / "data"), "--patches", "20", "--out-dir", str(tmp_path)]
    )
    result = json.loads((tmp_path / "prior_pair_order.json").read_text())
    assert {r["prior"] for r in result["rows"]} == {"learned", "stand-in"}
    assert all(0 <= r["wrong_rate"] <= 1 for r in result["rows"])
    assert (tmp_path / "prior_pair_order.md").exists()
