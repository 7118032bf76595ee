"""The paper's form of the clutter-removal figures: Markdown tables of `summarize` rows, one per
trajectory with the circular view ranges together (Tables I-II), methods as rows."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from rgbgrasp_env.protocol.statistics import is_circular, named_view_range, view_range_order


def _percent(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.1f}"


def _millimetres(value: float | None) -> str:
    return "-" if value is None else f"{1000 * value:.1f}"


def paper_form_tables(
    rows: Sequence[dict],
    method_order: Sequence[str] = (),
    view_ranges: Mapping[str, float | None] | None = None,
) -> str:
    """`summarize` rows as Markdown tables in the paper's form: one per trajectory, the
    circular view ranges together (Tables I-II), a row per method and view range, SR and DR
    in % and depth RMSE in mm per scene; each cell joins its materials with '/' (Table III's
    diffuse/mixed), '-' where that cell was not run. Methods come in `method_order` (the runs'
    config order), the others after them by name; view ranges (degrees per trajectory label,
    `statistics.view_ranges`; by default from built-in names) ascending."""
    order_of = {m: i for i, m in enumerate(dict.fromkeys(method_order))}

    def order(method_trajectory: tuple[str, str]) -> tuple:
        method, trajectory = method_trajectory
        degrees = (view_ranges or {}).get(trajectory, named_view_range(trajectory))
        return (order_of.get(method, len(order_of)), method, view_range_order(degrees))

    groups: dict[str, list[dict]] = {}
    for r in rows:
        title = "circular view ranges" if is_circular(r["trajectory"]) else r["trajectory"]
        groups.setdefault(title, []).append(r)
    measures = (
        ("rounds", "rounds", lambda n: "-" if n is None else str(n)),
        ("SR", "success_rate", _percent),
        ("DR", "declutter_rate", _percent),
        ("RMSE", "depth_rmse_m", _millimetres),
    )
    tables = []
    for title, group in sorted(groups.items(), key=lambda kv: kv[0] == "circular view ranges"):
        scenes = sorted({r["scene"] for r in group})
        materials = sorted({r["materials"] for r in group})
        by_cell = {(r["method"], r["trajectory"], r["scene"], r["materials"]): r for r in group}
        header = ["method", "trajectory"] + [f"{s} {m}" for s in scenes for m, _, _ in measures]
        lines = [
            f"### {title}: rounds, SR %, DR %, depth RMSE mm; each cell {'/'.join(materials)}",
            "",
            "| " + " | ".join(header) + " |",
            "|" + "---|" * len(header),
        ]
        for method, trajectory in sorted(
            {(r["method"], r["trajectory"]) for r in group}, key=order
        ):
            cells = [method, trajectory]
            for scene in scenes:
                picked = [by_cell.get((method, trajectory, scene, m)) for m in materials]
                for _, key, fmt in measures:
                    cells.append("/".join(fmt(r[key] if r else None) for r in picked))
            lines.append("| " + " | ".join(cells) + " |")
        tables.append("\n".join(lines))
    return "\n\n".join(tables)
