"""Figures of the clutter-removal tables: SR and DR per method with their 95 % intervals,
depth RMSE against view range, and the paired differences around zero."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

from rgbgrasp_env.protocol.statistics import is_circular, named_view_range


def _degrees(trajectory: str, view_ranges: Mapping[str, float | None] | None) -> float | int:
    """A circular trajectory's view range, as an int where it is whole (tick labels)."""
    value = (view_ranges or {}).get(trajectory, named_view_range(trajectory))
    value = float(value)
    return int(value) if value.is_integer() else value


def write_plots(
    rows: Sequence[dict],
    out_dir: Path,
    stem: str = "clutter_removal",
    paired: Sequence[dict] = (),
    view_ranges: Mapping[str, float | None] | None = None,
) -> list[Path]:
    """PNG figures of `summarize` rows: SR and DR per method with CI95 error bars, one panel per
    (scene, materials, trajectory); depth RMSE against view range for circular trajectories
    when there are some (view ranges per label: `statistics.view_ranges`, by default from the
    built-in names); and the `paired_comparisons` rows, when given, as differences with their
    intervals around zero. Panels sit in a grid of at most three columns, each titled, at
    screen size. Returns the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    panels = sorted(
        {(r["scene"], r["materials"], r["trajectory"]) for r in rows},
        key=lambda p: (p[0], p[1], is_circular(p[2]), _order(p[2], view_ranges), p[2]),
    )
    columns = min(3, len(panels))
    grid_rows = math.ceil(len(panels) / columns)
    fig, axes = plt.subplots(
        grid_rows, columns, figsize=(5.0 * columns, 3.9 * grid_rows), squeeze=False, sharey=True
    )
    for ax, panel in zip(axes.flat, panels, strict=False):
        cell = [r for r in rows if (r["scene"], r["materials"], r["trajectory"]) == panel]
        x = range(len(cell))
        for offset, (rate, label) in zip(
            (-0.2, 0.2), (("success_rate", "SR"), ("declutter_rate", "DR")), strict=True
        ):
            values = [100 * (r[rate] or 0.0) for r in cell]
            errors = _error_bars(values, [r[f"{rate}_ci95"] for r in cell])
            ax.bar([i + offset for i in x], values, 0.4, yerr=errors, capsize=3, label=label)
        ax.set_xticks(list(x), [r["method"] for r in cell], rotation=30, ha="right")
        scene, materials, trajectory = panel
        ax.set_title(f"{scene}, {materials} materials, {_trajectory_title(trajectory)}")
        ax.set_ylim(0, 105)
        ax.set_ylabel("rate (%)")
        ax.legend(loc="lower right", fontsize="small")
    for ax in list(axes.flat)[len(panels) :]:
        ax.set_visible(False)
    fig.suptitle("Success (SR) and declutter (DR) rate; error bars: 95 % interval over rounds")
    fig.tight_layout()
    written.append(out_dir / f"{stem}_sr_dr.png")
    fig.savefig(written[-1], dpi=100)
    plt.close(fig)

    circular = [r for r in rows if is_circular(r["trajectory"]) and r["depth_rmse_m"] is not None]
    if circular:
        fig, ax = plt.subplots(figsize=(8, 4.8))
        # One line per method and scene type: a line through pile and packed at one view range
        # would draw a step that is no change of view range.
        methods = sorted({r["method"] for r in circular})
        for method, scene, materials in sorted(
            {(r["method"], r["scene"], r["materials"]) for r in circular}
        ):
            points = sorted(
                (_degrees(r["trajectory"], view_ranges), 1000 * r["depth_rmse_m"])
                for r in circular
                if (r["method"], r["scene"], r["materials"]) == (method, scene, materials)
            )
            ax.plot(
                *zip(*points, strict=True),
                marker="o",
                color=f"C{methods.index(method) % 10}",
                linestyle="-" if scene == "pile" else "--",
                label=f"{method}, {scene} {materials}",
            )
        ax.set_xticks(sorted({_degrees(r["trajectory"], view_ranges) for r in circular}))
        ax.set_xlabel("view range (degrees)")
        ax.set_ylabel("depth RMSE (mm)")
        ax.set_title("Depth RMSE of the reconstructions against view range")
        ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
        fig.tight_layout()
        written.append(out_dir / f"{stem}_rmse_view_range.png")
        fig.savefig(written[-1], dpi=120)
        plt.close(fig)

    if paired:
        labels = [
            f"{r['scene']} {r['materials']}: {_cell_label(r, 'a')} - {_cell_label(r, 'b')}"
            for r in paired
        ]
        fig, axes = plt.subplots(
            1, 2, figsize=(13, 1.6 + 0.3 * len(paired)), sharey=True, squeeze=False
        )
        for ax, (rate, title) in zip(
            axes[0],
            (("success_rate", "Success rate"), ("declutter_rate", "Declutter rate")),
            strict=True,
        ):
            y = range(len(paired))
            values = [100 * (r[f"{rate}_diff"] or 0.0) for r in paired]
            intervals = [r[f"{rate}_diff_ci95"] for r in paired]
            ax.errorbar(values, list(y), xerr=_error_bars(values, intervals), fmt="o", capsize=3)
            ax.axvline(0.0, color="grey", linewidth=0.8)
            ends = [100 * e for i in intervals if i for e in i] + values
            ax.set_xlim(max(-100.0, min(ends) - 5), min(100.0, max(ends) + 5))
            ax.set_title(f"{title}: a - b")
            ax.set_xlabel("difference (points)")
        axes[0][0].set_yticks(list(range(len(paired))), labels)
        axes[0][0].invert_yaxis()
        fig.suptitle("Paired differences on the same seeded scenes; error bars: 95 % interval")
        fig.tight_layout()
        written.append(out_dir / f"{stem}_paired.png")
        fig.savefig(written[-1], dpi=100)
        plt.close(fig)
    return written


def _error_bars(values: Sequence[float], intervals: Sequence) -> list[list[float]]:
    """Matplotlib's asymmetric (2, n) error bars, in points, from [lower, upper] intervals
    (fractions); none where an interval is missing."""
    below = [v - 100 * i[0] if i else 0.0 for v, i in zip(values, intervals, strict=True)]
    above = [100 * i[1] - v if i else 0.0 for v, i in zip(values, intervals, strict=True)]
    return [[max(0.0, b) for b in below], [max(0.0, a) for a in above]]


def _order(trajectory: str, view_ranges: Mapping[str, float | None] | None) -> float:
    """Sort key of a panel's trajectory: a circular one by its view range."""
    return float(_degrees(trajectory, view_ranges)) if is_circular(trajectory) else 0.0


def _trajectory_title(trajectory: str) -> str:
    """'approach arc' or the trajectory label as it is."""
    return "approach arc" if trajectory == "approach" else trajectory


def _cell_label(row: dict, side: str) -> str:
    """'method' or 'method trajectory' of side 'a' or 'b' of a `paired_comparisons` row."""
    method, trajectory = row[f"{side}_method"], row[f"{side}_trajectory"]
    return method if trajectory == "approach" else f"{method} {trajectory}"
