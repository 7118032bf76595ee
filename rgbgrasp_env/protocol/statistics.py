"""The figures of committed rounds: success and declutter rates per cell with their 95 %
half-widths over rounds, paired differences on the same seeded scenes, and how decisions ended.

Definitions, pooled over the rounds of a cell (VGN / GraspNeRF protocol):
- SR = successful grasps / executed grasps (a "no grasp" decision is not an attempt);
- DR = objects removed / objects placed;
- CI95: t x the standard error of the ratio estimator with rounds as the independent units,
  se = sqrt(sum_i (y_i - R x_i)^2 / (n (n - 1))) / mean(x), for R = sum y / sum x, and t the
  97.5 % quantile of Student's t with n - 1 degrees of freedom (2.45 for 7 rounds, 2.09 for 20:
  a normal 1.96 would be too narrow at the rounds a CPU affords);
- depth RMSE: mean over the cell's reconstructions of each one's RMSE (metres);
- reconstruct_s (reconstruction and its point cloud) and detect_s: means per decision.

A cell's view range comes from its round lines (`view_range_deg`, what the environment
reported); rounds logged before that field existed fall back to the view range of the
trajectory their label names (`rgbgrasp_env.trajectories.view_range_of_label`), None for a user
trajectory's label. The view-range comparisons take the circular trajectories.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

import scipy.stats

from rgbgrasp_env.protocol.records import round_key

CellKey = tuple[str, str, str, str]
"""(method, scene, materials, trajectory)."""


# -- ratio estimators ---------------------------------------------------------------------------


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


def half_width95(contributions: Sequence[float]) -> float | None:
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
    return None if linearised is None else half_width95(linearised[1])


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
    return ra - rb, half_width95([x - y for x, y in zip(ua, ub, strict=True)])


# -- view ranges --------------------------------------------------------------------------------


def is_circular(trajectory: str) -> bool:
    """Whether a trajectory label names a built-in circular trajectory ("circular-<deg>")."""
    from rgbgrasp_env.trajectories import parse_trajectory_name

    try:
        return parse_trajectory_name(trajectory)[0] == "circular"
    except ValueError:
        return False


def named_view_range(trajectory: str) -> float | None:
    """Degrees of a trajectory the label names (`trajectories.view_range_of_label`: built-in
    and registered names, entry points); None for a "user-..." label or one that does not
    build."""
    from rgbgrasp_env.trajectories import view_range_of_label

    try:
        degrees = view_range_of_label(trajectory)
    except (ValueError, TypeError, ImportError, FileNotFoundError):
        return None
    return None if degrees is None else float(degrees)


def view_ranges(rounds: Iterable[Mapping]) -> dict[str, float | None]:
    """Trajectory label -> view range in degrees: the first `view_range_deg` its round lines
    recorded, else `named_view_range`."""
    out: dict[str, float | None] = {}
    for r in rounds:
        label = r["trajectory"]
        if out.get(label) is None:
            recorded = r.get("view_range_deg")
            out[label] = float(recorded) if recorded is not None else named_view_range(label)
    return out


def view_range_order(view_range: float | None) -> float:
    """Sort key of a view range: trajectories without one first."""
    return -math.inf if view_range is None else view_range


# -- tables -------------------------------------------------------------------------------------


def _mean(values: Sequence[float]) -> float | None:
    return sum(values) / len(values) if values else None


def round4(value: float | None) -> float | None:
    return None if value is None else round(value, 4)


def reconstruct_seconds(timing: Mapping) -> float:
    """Seconds of a decision's reconstruction and its point cloud, from its `timing` field."""
    return timing.get("reconstruct_s", 0.0) + timing.get("cloud_s", 0.0)


def summarize(rounds: Sequence[dict], attempts: Sequence[dict]) -> list[dict]:
    """One row per (method, scene, materials, trajectory): rounds, attempts, SR, DR and their
    CI95, depth RMSE, reconstruct_s, detect_s (module docstring)."""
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
                "success_rate": round4(sum(r["successes"] for r in rs) / executed)
                if executed
                else None,
                "declutter_rate": round4(
                    sum(r["removed"] for r in rs) / max(sum(r["objects"] for r in rs), 1)
                ),
                "success_rate_ci95": round4(
                    ratio_ci95([r["successes"] for r in rs], [r["attempts"] for r in rs])
                ),
                "declutter_rate_ci95": round4(
                    ratio_ci95([r["removed"] for r in rs], [r["objects"] for r in rs])
                ),
                "depth_rmse_m": round4(_mean(rmses)),
                "reconstruct_s": round4(_mean([reconstruct_seconds(t) for t in timing])),
                "detect_s": round4(_mean([t["detect_s"] for t in timing if "detect_s" in t])),
            }
        )
    rows.sort(key=lambda row: (row["scene"], row["materials"], row["trajectory"], row["method"]))
    return rows


def paired_comparisons(rounds: Sequence[dict], reference: str = "rgbgrasp") -> list[dict]:
    """Differences a - b in SR and DR between cells that played the same scenes, paired by
    scene seed: `reference` against every other method on the same scene, materials and
    trajectory; and, per method, each circular view range against the widest one run. A
    difference is significant at 95 % when its magnitude exceeds its half-width."""
    cells: dict[CellKey, dict[int, dict]] = {}
    for r in rounds:
        cells.setdefault(round_key(r)[:4], {})[int(r["seed"])] = r
    degrees = view_ranges(rounds)
    pairs = [
        (cell, (method, *cell[1:]))
        for cell in cells
        if cell[0] == reference
        for method in sorted({c[0] for c in cells if c[1:] == cell[1:] and c[0] != reference})
    ]
    for method, scene, materials in sorted({(c[0], c[1], c[2]) for c in cells}):
        circular = sorted(
            (degrees[c[3]], c)
            for c in cells
            if c[:3] == (method, scene, materials)
            and is_circular(c[3])
            and degrees[c[3]] is not None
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
            row[f"{rate}_diff"], row[f"{rate}_diff_ci95"] = round4(diff), round4(ci95)
        rows.append(row)
    rows.sort(
        key=lambda r: (
            r["scene"],
            r["materials"],
            _circular_order(r["a_trajectory"], degrees),
            r["a_trajectory"],
            r["b_method"],
        )
    )
    return rows


def _circular_order(trajectory: str, degrees: Mapping[str, float | None]) -> float:
    """Sort key putting the other trajectories first, then the circular ones by view range."""
    return view_range_order(degrees.get(trajectory)) if is_circular(trajectory) else -math.inf


def outcome_label(attempt: Mapping) -> str:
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
