"""How often a depth prior orders the NeRF rank loss's pixel pairs wrongly, per tie gap.

The rank loss (`rgbgrasp_agent.nerf.losses.depth_rank_loss`) draws pixel pairs within local
patches (`LossConfig.rank_patch_fraction` of the view's height), normalises the prior per view
(`normalize_prior`: 2nd-98th percentile to [0, 1]) and skips pairs whose normalised prior gap
is at most `rank_min_prior_gap`. This study draws such pairs on rendered test-split views
(pairs with at least one object pixel, since the table's order is easy) and counts, per tie
gap, how many pairs the loss keeps, the share of those the prior orders against the true depth
(true gaps over 1 mm), and the share of kept pairs whose true gap is under 1 cm (the rims and
walls a hand grazes) with the error rate among them. Beside the learned prior it scores the
ground-truth stand-in of `benchmarks.reconstruction.nerf_reconstruction --prior stand-in`
(`stand_in_prior`: the true depth's square root, smoothly distorted, with noise): about the
ceiling any prior could reach.

    python -m benchmarks.studies.prior_pair_order --shards 8

Writes `benchmarks/results/prior_pair_order.{json,md}`. The views come from the shards of
`benchmarks.depth_prior.depth_prior_eval` (its docstring gives the command that renders them).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from benchmarks.reconstruction.nerf_reconstruction import stand_in_prior
from benchmarks.results_file import RESULTS_DIR, write_results
from rgbgrasp_agent.depth_prior import load_depth_prior
from rgbgrasp_agent.depth_prior.dataset import iter_shards, shard_paths
from rgbgrasp_agent.nerf.config import LossConfig
from rgbgrasp_agent.nerf.trainer import normalize_prior

PRIORS = ("learned", "stand-in")
"""The shipped (or --weights) network, and the ground-truth stand-in."""

TIE_GAPS = (0.02, 0.05, 0.1)
"""Normalised prior gaps at or under which a pair is a tie (the loss's default is 0.1)."""

ORDERED_GAP_M = 0.001
"""True gaps over this count as ordered (under it a pair's true order is noise)."""

FINE_GAP_M = 0.01
"""True gaps under this are the fine steps (rims, walls)."""


def local_pairs(
    h: int, w: int, patches: int, per_patch: int, patch_fraction: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """(rows, columns), each (P, 2): pixel pairs drawn uniformly within random local patches."""
    size = max(2, int(round(patch_fraction * h)))
    top = rng.integers(0, h - size + 1, patches)[:, None]
    left = rng.integers(0, w - size + 1, patches)[:, None]
    per_patch -= per_patch % 2
    rows = (top + rng.integers(0, size, (patches, per_patch))).reshape(-1, 2)
    cols = (left + rng.integers(0, size, (patches, per_patch))).reshape(-1, 2)
    return rows, cols


def count_pairs(
    learned, shards: Sequence[Path], patches_per_view: int, seed: int
) -> tuple[dict[tuple[str, float], np.ndarray], int]:
    """Per (prior, tie gap): [kept, wrong, kept fine, wrong fine] pair counts over the views of
    `shards`, and the number of views."""
    loss = LossConfig()
    rng = np.random.default_rng(seed)
    counts = {(name, g): np.zeros(4, dtype=np.int64) for name in PRIORS for g in TIE_GAPS}
    views = 0
    for index, shard in enumerate(iter_shards(shards)):
        truth = {rgb.tobytes(): d for rgb, d in zip(shard["rgb"], shard["depth_m"], strict=True)}
        priors = {"learned": learned, "stand-in": stand_in_prior(truth, seed + 1 + index)}
        views += len(shard["rgb"])
        for rgb, depth_m, seg in zip(
            shard["rgb"], shard["depth_m"], shard["segmentation"], strict=True
        ):
            rows, cols = local_pairs(
                *depth_m.shape,
                patches_per_view,
                loss.rank_pixels_per_patch,
                loss.rank_patch_fraction,
                rng,
            )
            z = depth_m[rows, cols]
            valid = (z > 0).all(1)
            on_object = (seg[rows, cols] > 0).any(1) & valid
            true_gap = z[:, 0] - z[:, 1]
            ordered = np.abs(true_gap) > ORDERED_GAP_M
            fine = np.abs(true_gap) < FINE_GAP_M
            for name, prior in priors.items():
                p = normalize_prior(np.asarray(prior(rgb), dtype=np.float64))[rows, cols]
                prior_gap = p[:, 0] - p[:, 1]
                wrong_sign = ordered & (np.sign(prior_gap) != np.sign(true_gap))
                for g in TIE_GAPS:
                    kept = on_object & (np.abs(prior_gap) > g)
                    counts[(name, g)] += [
                        kept.sum(),
                        (kept & wrong_sign).sum(),
                        (kept & fine).sum(),
                        (kept & fine & wrong_sign).sum(),
                    ]
    return counts, views


def rows_of(counts: dict[tuple[str, float], np.ndarray], views: int) -> list[dict]:
    rows = []
    for (name, gap), (kept, wrong, fine, fine_wrong) in counts.items():
        rows.append(
            {
                "prior": name,
                "tie_gap": gap,
                "views": views,
                "pairs_kept": int(kept),
                "wrong_rate": round(wrong / max(kept, 1), 4),
                "fine_share": round(fine / max(kept, 1), 4),
                "fine_wrong_rate": round(fine_wrong / max(fine, 1), 4),
            }
        )
    return rows


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.studies.prior_pair_order",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--data", type=Path, default=Path("runs/depth_prior/data/env_test"), help="test shards"
    )
    parser.add_argument("--shards", type=int, default=8, help="how many of the shards to use")
    parser.add_argument("--patches", type=int, default=400, help="patches drawn per view")
    parser.add_argument("--weights", default=None, help="the learned prior's weights (shipped)")
    parser.add_argument("--seed", type=int, default=0, help="seeds the pairs and the noise")
    parser.add_argument(
        "--out-dir", type=Path, default=RESULTS_DIR, help="where the tables go (benchmarks/results)"
    )
    parser.add_argument("--name", default="prior_pair_order", help="stem of the tables")
    args = parser.parse_args(argv)
    shards = shard_paths([args.data])[: args.shards]
    if not shards:
        parser.error(
            f"{args.data}: no shards (render them: see benchmarks.depth_prior.depth_prior_eval)"
        )
    torch.set_num_threads(1)
    counts, views = count_pairs(load_depth_prior(args.weights), shards, args.patches, args.seed)
    path = write_results(
        args.name,
        rows_of(counts, views),
        "Depth priors on the rank loss's local pairs: what each tie gap keeps, and how often "
        "wrongly",
        out_dir=args.out_dir,
        notes=(
            f"Shards: the first {len(shards)} of {args.data}; {args.patches} patches a view of "
            f"the rank loss's size, {LossConfig().rank_pixels_per_patch} pixels each, pairs with "
            f"an object pixel. wrong_rate: kept pairs the prior orders against the true depth "
            f"(true gaps over {ORDERED_GAP_M * 1e3:.0f} mm); fine_share: kept pairs whose true "
            f"gap is under {FINE_GAP_M * 1e2:.0f} cm; fine_wrong_rate: the wrong share among "
            "those. learned: the shipped prior unless --weights; stand-in: ground truth's square "
            "root, smoothly distorted, with noise (nerf_reconstruction --prior stand-in)."
        ),
    )
    print(path)


if __name__ == "__main__":
    main()
