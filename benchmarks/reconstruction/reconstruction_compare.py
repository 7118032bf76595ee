"""Paired comparison of `benchmarks.reconstruction.nerf_reconstruction` runs: variants against a
baseline.

Each argument is a run's scenes file (``<out>_scenes.jsonl``), the first one the baseline. A
variant's lines are paired with the baseline's on the same (preset, scene kind, materials,
trajectory, seed), so the scenes' own difficulty drops out; per cell and over all scenes the
rows give the means of every run and, for each variant, its paired difference from the baseline
with a 95 % Student-t interval over the scenes (depth RMSE, the objects' and all points' share
within 5 mm) and its training time as a ratio of the baseline's. The runs must share their
setting (machine, threads, sizes, prior, torch: `nerf_reconstruction`'s `setting`), or their
seconds and depths would not compare; their presets' configs may differ, which is the point.
A setting that is itself under study (the rank loss's prior, say) is named with ``--vary`` and
may then differ; the notes give each run's value.

    python -m benchmarks.reconstruction.reconstruction_compare runs/rec_a_scenes.jsonl \\
        runs/rec_b_scenes.jsonl --labels default off-table --out-dir runs/compare --name off_table
    python -m benchmarks.reconstruction.reconstruction_compare runs/a_scenes.jsonl \\
        runs/stand_in_scenes.jsonl --labels learned stand-in --vary prior --out-dir runs/compare \\
        --name prior
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from benchmarks.reconstruction.nerf_reconstruction import scene_key
from benchmarks.results_file import RESULTS_DIR, write_results
from rgbgrasp_env.protocol.records import read_jsonl
from rgbgrasp_env.protocol.statistics import paired_mean_difference

PAIRED = ("depth_rmse_m", "objects_within_5mm", "within_5mm")
"""Figures compared as paired differences."""

ALL = "all"
"""The row over every cell's scenes."""


def _round(value: float | None, digits: int = 6) -> float | None:
    return None if value is None else round(float(value), digits)


def load_run(path: Path) -> dict[tuple, dict]:
    """A run's scene lines by `scene_key`; SystemExit naming the file when it holds none."""
    lines = read_jsonl(path)
    if not lines:
        raise SystemExit(f"{path}: no scene lines (a nerf_reconstruction <out>_scenes.jsonl?)")
    return {scene_key(line): line for line in lines}


def run_settings(runs: Mapping[str, Mapping[tuple, dict]]) -> dict[str, dict | None]:
    """Each run's setting (its first line's; None for lines written before settings were)."""
    return {label: next(iter(lines.values())).get("setting") for label, lines in runs.items()}


def check_settings(settings: Mapping[str, dict | None], vary: Sequence[str] = ()) -> None:
    """SystemExit naming the differing fields when the runs' settings (`run_settings`) differ
    in a field not in `vary`."""
    (first, reference), *others = settings.items()
    if reference is None:
        raise SystemExit(f"{first}: its lines record no setting (written before 2026-12-24)")
    for label, setting in others:
        if setting is None:
            raise SystemExit(f"{label}: its lines record no setting (written before 2026-12-24)")
        differ = [
            f"{k}: {reference.get(k)!r} / {setting.get(k)!r}"
            for k in sorted(set(reference) | set(setting))
            if k not in vary and reference.get(k) != setting.get(k)
        ]
        if differ:
            raise SystemExit(
                f"{first} and {label} were made in other settings ({'; '.join(differ)}): "
                "compare runs of one setting, or name the field under study with --vary"
            )


def comparison_rows(runs: Mapping[str, Mapping[tuple, dict]]) -> list[dict]:
    """Per variant (every run after the first) and cell (scene kind, materials, and `ALL`):
    the scenes both hold, both runs' means, the paired differences and the seconds' ratio."""
    (base_label, base), *variants = runs.items()
    rows = []
    for label, lines in variants:
        shared = [k for k in base if k in lines]
        cells = sorted({(k[1], k[2]) for k in shared}) + [(ALL, ALL)]
        for kind, materials in cells:
            keys = [k for k in shared if kind == ALL or (k[1], k[2]) == (kind, materials)]
            row = {
                "baseline": base_label,
                "variant": label,
                "scene": kind,
                "materials": materials,
                "scenes": len(keys),
            }
            for measure in PAIRED:
                pairs = [(lines[k].get(measure), base[k].get(measure)) for k in keys]
                pairs = [(a, b) for a, b in pairs if a is not None and b is not None]
                diff, interval = paired_mean_difference(
                    [a for a, _ in pairs], [b for _, b in pairs]
                )
                row[f"{measure}_baseline"] = _round(
                    np.mean([b for _, b in pairs]) if pairs else None
                )
                row[measure] = _round(np.mean([a for a, _ in pairs]) if pairs else None)
                row[f"{measure}_diff"] = _round(diff)
                row[f"{measure}_diff_ci95"] = (
                    None if interval is None else [_round(v) for v in interval]
                )
            base_s = float(np.mean([base[k]["train_s"] for k in keys]))
            mine_s = float(np.mean([lines[k]["train_s"] for k in keys]))
            row.update(
                train_s_baseline=round(base_s, 2),
                train_s=round(mine_s, 2),
                train_s_vs_baseline=round(mine_s / base_s, 3),
            )
            rows.append(row)
    return rows


def _with_interval(
    diff: float | None, interval: Sequence[float] | None, scale: float, digits: int
) -> str:
    """`diff` times `scale` with its interval, as "+1.23 [+0.45, +2.01]"."""
    if diff is None:
        return ""
    shown = f"{scale * diff:+.{digits}f}"
    if interval is None:
        return shown
    return f"{shown} [{scale * interval[0]:+.{digits}f}, {scale * interval[1]:+.{digits}f}]"


def markdown_rows(rows: Sequence[Mapping]) -> list[dict]:
    """The rows for people: depths in millimetres, each difference beside its interval."""
    return [
        {
            "variant": r["variant"],
            "scene": r["scene"],
            "materials": r["materials"],
            "scenes": r["scenes"],
            "depth RMSE, mm": f"{1000 * r['depth_rmse_m_baseline']:.2f} -> "
            f"{1000 * r['depth_rmse_m']:.2f}",
            "RMSE diff, mm": _with_interval(
                r["depth_rmse_m_diff"], r["depth_rmse_m_diff_ci95"], 1000, 2
            ),
            "objects within 5 mm": f"{r['objects_within_5mm_baseline']:.3f} -> "
            f"{r['objects_within_5mm']:.3f}"
            if r["objects_within_5mm"] is not None
            else "",
            "objects diff": _with_interval(
                r["objects_within_5mm_diff"], r["objects_within_5mm_diff_ci95"], 1, 3
            ),
            "train_s": f"{r['train_s_baseline']:.1f} -> {r['train_s']:.1f}",
            "train_s ratio": r["train_s_vs_baseline"],
        }
        for r in rows
    ]


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "scenes", nargs="+", type=Path, help="scenes files, the baseline's first (two at least)"
    )
    parser.add_argument("--labels", nargs="+", default=None, help="one name per file")
    parser.add_argument(
        "--name", default="reconstruction_compare", help="stem of the <name>.json / .md written"
    )
    parser.add_argument(
        "--out-dir", type=Path, default=RESULTS_DIR, help="where they go (benchmarks/results)"
    )
    parser.add_argument(
        "--vary",
        nargs="+",
        default=[],
        metavar="FIELD",
        help="setting fields the runs may differ in (the ones under study, e.g. prior)",
    )
    args = parser.parse_args(argv)
    if len(args.scenes) < 2:
        parser.error("give a baseline's scenes file and at least one variant's")
    labels = args.labels or [p.name.removesuffix("_scenes.jsonl") for p in args.scenes]
    if len(labels) != len(args.scenes) or len(set(labels)) != len(labels):
        parser.error(f"--labels: {len(args.scenes)} distinct names needed, got {labels}")
    runs = {label: load_run(path) for label, path in zip(labels, args.scenes, strict=True)}
    settings = run_settings(runs)
    unknown = [k for k in args.vary if all(k not in s for s in settings.values() if s)]
    if unknown:
        parser.error(f"--vary: no run's setting has {', '.join(unknown)}")
    check_settings(settings, args.vary)
    rows = comparison_rows(runs)
    if not any(row["scenes"] for row in rows):
        raise SystemExit("the variants share no scene with the baseline")
    setting = settings[labels[0]]
    varied = "".join(
        f"; {k} varied: " + ", ".join(f"{label} {s.get(k)!r}" for label, s in settings.items())
        for k in args.vary
    )
    path = write_results(
        args.name,
        rows,
        "NeRF reconstruction variants, paired per scene against a baseline",
        out_dir=args.out_dir,
        machine=setting["machine"],
        markdown_rows=markdown_rows(rows),
        notes=(
            f"{setting['threads']} threads, torch {setting['torch']}, prior {setting['prior']}, "
            f"{setting['max_steps']} steps at most; baseline {labels[0]}; a diff is the "
            "variant's figure minus the baseline's on the same scenes, with its 95 % Student-t "
            "interval; objects within 5 mm: the share of the ground-truth points higher than "
            "5 mm above the table with a cloud point within 5 mm"
            f"{varied}."
        ),
    )
    print(path)
    for row in rows:
        print(
            f"{row['variant']:>24} {row['scene']:>6} {row['materials']:>8} n={row['scenes']:>2} "
            f"rmse {row['depth_rmse_m_diff'] or 0:+.5f} {row['depth_rmse_m_diff_ci95']} "
            f"objects {row['objects_within_5mm_diff'] or 0:+.4f} "
            f"{row['objects_within_5mm_diff_ci95']} s x{row['train_s_vs_baseline']}"
        )


if __name__ == "__main__":
    main()
