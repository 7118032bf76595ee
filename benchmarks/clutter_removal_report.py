"""Tables from clutter-removal run directories: success rate, declutter rate, their 95 %
confidence half-widths over rounds, depth RMSE and seconds per stage, one row per cell.

    python -m benchmarks.clutter_removal_report runs/clutter_removal/<run> [<run> ...] \\
        [--out benchmarks/results --name clutter_removal]

Only committed rounds count (a line in `rounds.jsonl`); a round found in several run directories
counts once (the first directory given wins). Definitions, pooled over the rounds of a cell
(VGN / GraspNeRF protocol):
- SR = successful grasps / executed grasps (a "no grasp" decision is not an attempt);
- DR = objects removed / objects placed;
- CI95: t x the standard error of the ratio estimator with rounds as the independent units,
  se = sqrt(sum_i (y_i - R x_i)^2 / (n (n - 1))) / mean(x), for R = sum y / sum x, and t the
  97.5 % quantile of Student's t with n - 1 degrees of freedom (2.45 for 7 rounds, 2.09 for 20:
  a normal 1.96 would be too narrow at the rounds a CPU affords);
- depth RMSE: mean over the cell's reconstructions of each one's RMSE (metres);
- reconstruct_s (reconstruction and its point cloud) and detect_s: means per decision.

Besides `<name>.json` / `<name>.md` (`benchmarks.results_file`; the Markdown ends with the
same figures in the paper's form, `paper_form_tables`), it writes
`<name>_outcomes.{json,md}` (`outcomes`: how each cell's decisions ended, success or each
failure reason, as fractions, split into a round's first decision and the later ones),
`<name>_paired.{json,md}` (`paired_comparisons`: SR/DR differences between methods, and between
view ranges, over the rounds they played on the same scenes, with paired 95 % half-widths),
`<name>_seconds_by_machine.{json,md}` when several machines added rounds (`seconds_by_machine`:
the stage times of each method on each machine, so that no time mixes two machines) and draws
`<name>_sr_dr.png` (SR and DR per method, error bars CI95), `<name>_paired.png` (the paired
differences) and, for circular trajectories, `<name>_rmse_view_range.png` (depth RMSE against
view range).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from collections import Counter
from collections.abc import Iterable, Sequence
from pathlib import Path

import scipy.stats

from benchmarks.results_file import RESULTS_DIR, write_results

CellKey = tuple[str, str, str, str]


RoundKey = tuple[str, str, str, str, int]
"""(method, scene, materials, trajectory, round index)."""


def round_key(record: dict) -> RoundKey:
    """The round a log line belongs to."""
    return (
        record["method"],
        record["scene"],
        record["materials"],
        record["trajectory"],
        int(record["round"]),
    )


def read_jsonl(path: Path) -> list[dict]:
    """The complete lines of a JSON-lines file; a line torn by a crash mid-write is skipped."""
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue  # a line torn by a crash; its round is not committed
    return out


def load_runs(run_dirs: Iterable[Path]) -> tuple[list[dict], list[dict]]:
    """(round lines, attempt lines) of the committed rounds of `run_dirs`, each round once."""
    rounds: list[dict] = []
    attempts: list[dict] = []
    seen: set[tuple] = set()
    for run_dir in run_dirs:
        run_dir = Path(run_dir)
        new = []
        for r in read_jsonl(run_dir / "rounds.jsonl"):
            if round_key(r) not in seen:
                seen.add(round_key(r))
                new.append(r)
        keys = {round_key(r) for r in new}
        rounds += new
        attempts += [a for a in read_jsonl(run_dir / "attempts.jsonl") if round_key(a) in keys]
    return rounds, attempts


def _linearised_ratio(pairs: Sequence[tuple[float, float]]) -> tuple[float, list[float]] | None:
    """R = sum(y) / sum(x) over pairs [(y, x), ...] and each pair's linearised contribution
    (y_i - R x_i) / mean(x) to it (the ratio estimator's delta method); None without
    denominators."""
    total = sum(x for _, x in pairs)
    if not pairs or total <= 0:
        return None
    ratio = sum(y for y, _ in pairs) / total
    mean_x = total / len(pairs)
    return ratio, [(y - ratio * x) / mean_x for y, x in pairs]


def _half_width95(contributions: Sequence[float]) -> float | None:
    """t x the standard error sqrt(sum u^2 / (n (n - 1))) of the mean-zero contributions u of n
    independent units, t the 97.5 % quantile of Student's t with n - 1 degrees of freedom;
    None if n < 2."""
    n = len(contributions)
    if n < 2:
        return None
    t975 = float(scipy.stats.t.ppf(0.975, n - 1))
    return t975 * math.sqrt(sum(u * u for u in contributions) / (n * (n - 1)))


def ratio_ci95(numerators: Sequence[float], denominators: Sequence[float]) -> float | None:
    """95 % half-width of sum(num) / sum(den) with the pairs as independent units; None if n < 2."""
    linearised = _linearised_ratio(list(zip(numerators, denominators, strict=True)))
    return None if linearised is None else _half_width95(linearised[1])


def _mean(values: Sequence[float]) -> float | None:
    return sum(values) / len(values) if values else None


def _round4(value: float | None) -> float | None:
    return None if value is None else round(value, 4)


def _reconstruct_seconds(timing: dict) -> float:
    """Seconds of a decision's reconstruction and its point cloud, from its `timing` field."""
    return timing.get("reconstruct_s", 0.0) + timing.get("cloud_s", 0.0)


def summarize(rounds: Sequence[dict], attempts: Sequence[dict]) -> list[dict]:
    """One row per (method, scene, materials, trajectory) in the shared results shape."""
    cells: dict[CellKey, list[dict]] = {}
    for r in rounds:
        cells.setdefault(round_key(r)[:4], []).append(r)
    decisions: dict[CellKey, list[dict]] = {}
    for a in attempts:
        decisions.setdefault(round_key(a)[:4], []).append(a)
    rows = []
    for cell, rs in cells.items():
        ds = decisions.get(cell, [])
        executed = sum(r["attempts"] for r in rs)
        rmses = [a["depth_rmse_m"] for a in ds if a.get("depth_rmse_m") is not None]
        timing = [a.get("timing", {}) for a in ds]
        rows.append(
            {
                "method": cell[0],
                "scene": cell[1],
                "materials": cell[2],
                "trajectory": cell[3],
                "rounds": len(rs),
                "attempts": executed,
                "success_rate": _round4(sum(r["successes"] for r in rs) / executed)
                if executed
                else None,
                "declutter_rate": _round4(
                    sum(r["removed"] for r in rs) / max(sum(r["objects"] for r in rs), 1)
                ),
                "success_rate_ci95": _round4(
                    ratio_ci95([r["successes"] for r in rs], [r["attempts"] for r in rs])
                ),
                "declutter_rate_ci95": _round4(
                    ratio_ci95([r["removed"] for r in rs], [r["objects"] for r in rs])
                ),
                "depth_rmse_m": _round4(_mean(rmses)),
                "reconstruct_s": _round4(_mean([_reconstruct_seconds(t) for t in timing])),
                "detect_s": _round4(_mean([t["detect_s"] for t in timing if "detect_s" in t])),
            }
        )
    rows.sort(key=lambda row: (row["scene"], row["materials"], row["trajectory"], row["method"]))
    return rows


def paired_ratio_difference(
    a: Sequence[tuple[float, float]], b: Sequence[tuple[float, float]]
) -> tuple[float | None, float | None]:
    """sum(y_a) / sum(x_a) - sum(y_b) / sum(x_b) over paired rounds [(y, x), ...] (round i of
    `a` played the scene of round i of `b`), and its 95 % half-width with the pairs as the
    independent units: pair i contributes the difference of its two linearised contributions
    (`ratio_ci95`'s), so the variance the two share through the scene drops out. (None, None)
    without denominators, a None half-width below two pairs."""
    if len(a) != len(b):
        raise ValueError(f"paired rounds differ in number: {len(a)} and {len(b)}")
    linear_a, linear_b = _linearised_ratio(a), _linearised_ratio(b)
    if linear_a is None or linear_b is None:
        return None, None
    (ra, ua), (rb, ub) = linear_a, linear_b
    return ra - rb, _half_width95([x - y for x, y in zip(ua, ub, strict=True)])


def paired_comparisons(rounds: Sequence[dict], reference: str = "rgbgrasp") -> list[dict]:
    """Differences a - b in SR and DR between cells that played the same scenes, paired by
    scene seed: `reference` against every other method on the same scene, materials and
    trajectory; and, per method, each circular view range against the widest one run. A
    difference is significant at 95 % when its magnitude exceeds its half-width."""
    cells: dict[CellKey, dict[int, dict]] = {}
    for r in rounds:
        cells.setdefault(round_key(r)[:4], {})[int(r["seed"])] = r
    pairs = [
        (cell, (method, *cell[1:]))
        for cell in cells
        if cell[0] == reference
        for method in sorted({c[0] for c in cells if c[1:] == cell[1:] and c[0] != reference})
    ]
    for method, scene, materials in sorted({(c[0], c[1], c[2]) for c in cells}):
        circular = sorted(
            (_view_range(c[3]), c)
            for c in cells
            if c[:3] == (method, scene, materials) and c[3].startswith("circular-")
        )
        pairs += [(cell, circular[-1][1]) for _, cell in circular[:-1]]
    rows = []
    for cell_a, cell_b in pairs:
        seeds = sorted(cells[cell_a].keys() & cells[cell_b].keys())
        if not seeds:
            continue
        ra, rb = [cells[cell_a][s] for s in seeds], [cells[cell_b][s] for s in seeds]
        row = {
            "scene": cell_a[1],
            "materials": cell_a[2],
            "a_method": cell_a[0],
            "a_trajectory": cell_a[3],
            "b_method": cell_b[0],
            "b_trajectory": cell_b[3],
            "paired_rounds": len(seeds),
        }
        for rate, num, den in (
            ("success_rate", "successes", "attempts"),
            ("declutter_rate", "removed", "objects"),
        ):
            diff, ci95 = paired_ratio_difference(
                [(r[num], r[den]) for r in ra], [(r[num], r[den]) for r in rb]
            )
            row[f"{rate}_diff"], row[f"{rate}_diff_ci95"] = _round4(diff), _round4(ci95)
        rows.append(row)
    rows.sort(
        key=lambda r: (
            r["scene"],
            r["materials"],
            _view_range(r["a_trajectory"]),
            r["a_trajectory"],
            r["b_method"],
        )
    )
    return rows


def outcome_label(attempt: dict) -> str:
    """'success', the failure reason (e.g. 'nothing_grasped', 'approach_collision'), or for a
    "no grasp" decision its reason prefixed 'no_grasp:'."""
    outcome, reason = attempt["outcome"], attempt.get("failure_reason") or ""
    if outcome == "success":
        return "success"
    if outcome == "no_grasp":
        return f"no_grasp:{reason}" if reason else "no_grasp"
    return reason or outcome


def outcomes(attempts: Sequence[dict]) -> list[dict]:
    """One row per (cell, decisions 'first' of a round or 'later'): the decision count and the
    fraction of them that ended in each `outcome_label`. Later decisions reconstruct a scene
    that lost objects, where a method that remembers the previous scene can go wrong."""
    groups: dict[tuple, list[str]] = {}
    for a in attempts:
        which = "first" if a.get("attempt", 0) == 0 else "later"
        groups.setdefault((*round_key(a)[:4], which), []).append(outcome_label(a))
    labels = sorted({label for group in groups.values() for label in group})
    labels.sort(key=lambda label: label != "success")  # success first, then alphabetical
    rows = []
    for key, group in groups.items():
        row = dict(
            zip(("method", "scene", "materials", "trajectory", "decisions"), key, strict=True)
        )
        row["count"] = len(group)
        row.update({label: round(group.count(label) / len(group), 4) for label in labels})
        rows.append(row)
    rows.sort(
        key=lambda r: (r["scene"], r["materials"], r["trajectory"], r["method"], r["decisions"])
    )
    return rows


def _percent(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.1f}"


def _millimetres(value: float | None) -> str:
    return "-" if value is None else f"{1000 * value:.1f}"


def paper_form_tables(rows: Sequence[dict]) -> str:
    """`summarize` rows as Markdown tables in the paper's form: one per trajectory, the
    circular view ranges together (Tables I-II), a row per method and view range, SR and DR
    in % and depth RMSE in mm per scene; each cell joins its materials with '/' (Table III's
    diffuse/mixed), '-' where that cell was not run."""
    from rgbgrasp_agent.policy import METHODS

    def order(method_trajectory: tuple[str, str]) -> tuple:
        method, trajectory = method_trajectory
        known = list(METHODS).index(method) if method in METHODS else len(METHODS)
        return (known, method, _view_range(trajectory))

    groups: dict[str, list[dict]] = {}
    for r in rows:
        circular = r["trajectory"].startswith("circular-")
        groups.setdefault("circular view ranges" if circular else r["trajectory"], []).append(r)
    measures = (
        ("rounds", "rounds", lambda n: "-" if n is None else str(n)),
        ("SR", "success_rate", _percent),
        ("DR", "declutter_rate", _percent),
        ("RMSE", "depth_rmse_m", _millimetres),
    )
    tables = []
    for title, group in sorted(groups.items(), key=lambda kv: kv[0].startswith("circular")):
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


def _view_range(trajectory: str) -> int:
    """Degrees of a 'circular-<deg>' trajectory; 0 for any other."""
    return int(trajectory.split("-")[1]) if trajectory.startswith("circular-") else 0


def write_plots(
    rows: Sequence[dict],
    out_dir: Path,
    stem: str = "clutter_removal",
    paired: Sequence[dict] = (),
) -> list[Path]:
    """PNG figures of `summarize` rows: SR and DR per method with CI95 error bars, one panel per
    (scene, materials, trajectory); depth RMSE against view range for circular trajectories
    when there are some; and the `paired_comparisons` rows, when given, as differences with
    their half-widths around zero. Returns the paths written."""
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

    circular = [
        r for r in rows if r["trajectory"].startswith("circular-") and r["depth_rmse_m"] is not None
    ]
    if circular:
        fig, ax = plt.subplots(figsize=(5, 3.6))
        # One line per method and scene type: a line through pile and packed at one view range
        # would draw a step that is no change of view range.
        methods = sorted({r["method"] for r in circular})
        for method, scene, materials in sorted(
            {(r["method"], r["scene"], r["materials"]) for r in circular}
        ):
            points = sorted(
                (_view_range(r["trajectory"]), 1000 * r["depth_rmse_m"])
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
        ax.set_xticks(sorted({_view_range(r["trajectory"]) for r in circular}))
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


def _machine_of(round_line: dict) -> str:
    """The machine a round line names; rounds logged before the field existed name none."""
    return round_line.get("machine", "machine not recorded")


def seconds_by_machine(rounds: Sequence[dict], attempts: Sequence[dict]) -> list[dict]:
    """Seconds per decision of each (method, trajectory) on each machine that logged its rounds,
    pooled over scenes and materials: `reconstruct_s` (reconstruction and its point cloud; mean
    and median) and `detect_s` (mean). A decision counts for the machine of its round line, so
    only committed rounds count."""
    machine_of = {round_key(r): _machine_of(r) for r in rounds}
    groups: dict[tuple[str, str, str], list[dict]] = {}
    for a in attempts:
        machine = machine_of.get(round_key(a))
        if machine is not None:
            groups.setdefault((a["method"], a["trajectory"], machine), []).append(
                a.get("timing", {})
            )
    round_counts = Counter((key[0], key[3], machine) for key, machine in machine_of.items())
    rows = []
    for (method, trajectory, machine), timing in sorted(groups.items()):
        reconstruct = [_reconstruct_seconds(t) for t in timing]
        rows.append(
            {
                "method": method,
                "trajectory": trajectory,
                "machine": machine,
                "rounds": round_counts[(method, trajectory, machine)],
                "decisions": len(timing),
                "reconstruct_s": _round4(_mean(reconstruct)),
                "reconstruct_s_median": _round4(
                    statistics.median(reconstruct) if reconstruct else None
                ),
                "detect_s": _round4(_mean([t["detect_s"] for t in timing if "detect_s" in t])),
            }
        )
    return rows


def machines_of(rounds: Sequence[dict]) -> str | None:
    """Where `rounds` ran: the one machine, or each with its round count when several machines
    added to the logs (their times are then not from one machine); None for no rounds. Rounds
    logged before the field existed count as "machine not recorded"."""
    counts = Counter(_machine_of(r) for r in rounds)
    if len(counts) <= 1:
        return next(iter(counts), None)
    return "; ".join(
        f"{name} ({n} round{'' if n == 1 else 's'})" for name, n in counts.most_common()
    )


def write_report(
    rounds: Sequence[dict],
    attempts: Sequence[dict],
    out_dir: Path,
    stem: str = "clutter_removal",
    reference: str = "rgbgrasp",
) -> tuple[Path, list[Path]]:
    """Every table and plot of committed `rounds` / `attempts` under `out_dir`: `<stem>` (a row
    per cell, then the paper's form), `<stem>_outcomes`, `<stem>_paired` (when `reference` has
    something to be compared with), `<stem>_seconds_by_machine` (when several machines added
    rounds) and the PNGs. Returns (the main table's JSON, the plots)."""
    rows = summarize(rounds, attempts)
    machine = machines_of(rounds)
    path = write_results(
        stem,
        rows,
        "Clutter removal",
        out_dir=out_dir,
        notes="## In the paper's form\n\n" + paper_form_tables(rows),
        machine=machine,
    )
    write_results(
        f"{stem}_outcomes",
        outcomes(attempts),
        "Clutter removal: how the decisions ended",
        out_dir=out_dir,
        notes="Fractions of each row's decisions (count); `first`: the first decision of a "
        "round, `later`: the others.",
        machine=machine,
    )
    paired = paired_comparisons(rounds, reference)
    if paired:
        write_results(
            f"{stem}_paired",
            paired,
            "Clutter removal: paired differences on the same scenes",
            out_dir=out_dir,
            notes="Differences a - b of success and declutter rate (fractions) over the rounds "
            "both cells played on the same seeded scene; a difference larger than its 95 % "
            "half-width (Student's t over the paired rounds) is significant.",
            machine=machine,
        )
    if len({_machine_of(r) for r in rounds}) > 1:
        write_results(
            f"{stem}_seconds_by_machine",
            seconds_by_machine(rounds, attempts),
            "Clutter removal: seconds per decision on each machine",
            out_dir=out_dir,
            notes="The main table's times pool every machine that added rounds; here each "
            "machine's own, pooled over scenes and materials. Compare times within a machine.",
            machine=machine,
        )
    return path, write_plots(rows, out_dir, stem, paired)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dirs", nargs="+", type=Path, help="run directories to pool")
    parser.add_argument("--out", type=Path, default=RESULTS_DIR, help="where tables go")
    parser.add_argument("--name", default="clutter_removal", help="file stem of the tables")
    parser.add_argument(
        "--reference", default="rgbgrasp", help="method the paired table compares the others to"
    )
    args = parser.parse_args(argv)
    rounds, attempts = load_runs(args.run_dirs)
    if not rounds:
        raise SystemExit("no committed rounds in " + ", ".join(map(str, args.run_dirs)))
    path, plots = write_report(rounds, attempts, args.out, args.name, args.reference)
    print(path.with_suffix(".md").read_text())
    print("plots: " + ", ".join(map(str, plots)))


if __name__ == "__main__":
    main()
