"""Figures of the clutter-removal tables: SR and DR per method with their 95 % half-widths,
depth RMSE against view range, and the paired differences around zero."""

from __future__ import annotations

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
    half-widths around zero. Returns the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    panels = sorted({(r["scene"], r["materials"], r["trajectory"]) for r in rows})
    fig, axes = plt.subplots(
        1, len(panels), figsize=(4.5 * len(panels), 3.6), squeeze=False, sharey=True
    )
    for ax, panel in zip(axes[0], panels, strict=True):
        cell = [r for r in rows if (r["scene"], r["materials"], r["trajectory"]) == panel]
        x = range(len(cell))
        for offset, (rate, label) in zip(
            (-0.2, 0.2), (("success_rate", "SR"), ("declutter_rate", "DR")), strict=True
        ):
            values = [100 * (r[rate] or 0.0) for r in cell]
            errors = [100 * (r[f"{rate}_ci95"] or 0.0) for r in cell]
            ax.bar([i + offset for i in x], values, 0.4, yerr=errors, capsize=3, label=label)
        ax.set_xticks(list(x), [r["method"] for r in cell], rotation=30, ha="right")
        ax.set_title(" / ".join(panel))
        ax.set_ylim(0, 105)
    axes[0][0].set_ylabel("% (error bars: 95 % CI over rounds)")
    axes[0][0].legend()
    fig.tight_layout()
    written.append(out_dir / f"{stem}_sr_dr.png")
    fig.savefig(written[-1], dpi=120)
    plt.close(fig)

    circular = [r for r in rows if is_circular(r["trajectory"]) and r["depth_rmse_m"] is not None]
    if circular:
        fig, ax = plt.subplots(figsize=(5, 3.6))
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
        ax.legend(fontsize="small")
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
            1, 2, figsize=(11, 1.2 + 0.28 * len(paired)), sharey=True, squeeze=False
        )
        for ax, (rate, label) in zip(
            axes[0], (("success_rate", "SR"), ("declutter_rate", "DR")), strict=True
        ):
            y = range(len(paired))
            values = [100 * (r[f"{rate}_diff"] or 0.0) for r in paired]
            errors = [100 * (r[f"{rate}_diff_ci95"] or 0.0) for r in paired]
            ax.errorbar(values, list(y), xerr=errors, fmt="o", capsize=3)
            ax.axvline(0.0, color="grey", linewidth=0.8)
            ax.set_xlabel(f"{label} difference, points (95 % CI, paired rounds)")
        axes[0][0].set_yticks(list(range(len(paired))), labels)
        axes[0][0].invert_yaxis()
        fig.tight_layout()
        written.append(out_dir / f"{stem}_paired.png")
        fig.savefig(written[-1], dpi=120)
        plt.close(fig)
    return written


def _cell_label(row: dict, side: str) -> str:
    """'method' or 'method trajectory' of side 'a' or 'b' of a `paired_comparisons` row."""
    method, trajectory = row[f"{side}_method"], row[f"{side}_trajectory"]
    return method if trajectory == "approach" else f"{method} {trajectory}"
