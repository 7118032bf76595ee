"""The figures of committed rounds: success and declutter rates per cell with their 95 %
intervals over rounds, paired differences on the same seeded scenes, and how decisions ended.

Definitions, pooled over the rounds of a cell (VGN / GraspNeRF protocol):
- SR = successful grasps / executed grasps (a "no grasp" decision is not an attempt);
- DR = objects removed / objects placed;
- CI95: a 95 % interval [lower, upper] that stays inside [0, 1] at any number of rounds. The
  rounds are the independent units (a round's grasps share its scene): the ratio estimator's
  variance over rounds, var(R) = sum_i (y_i - R x_i)^2 / (n (n - 1) mean(x)^2) for
  R = sum y / sum x, gives an effective number of trials R (1 - R) / var(R), and Wilson's score
  interval is taken on it, shrunk by (1.96 / t_{n-1})^2 (Korn and Graubard's interval for
  clustered proportions: Student's t for the few rounds a CPU affords). Paired differences take
  the two rates' intervals and the correlation of their rounds (Newcombe's square-and-add,
  MOVER), so they stay inside [-1, 1]; one is significant when its interval excludes 0;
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


# -- intervals ----------------------------------------------------------------------------------

Interval = tuple[float, float]
"""A 95 % confidence interval (lower, upper) of a rate in [0, 1] or of a difference in [-1, 1]."""

Z975 = float(scipy.stats.norm.ppf(0.975))


def wilson_interval(rate: float, n: float, z: float = Z975) -> Interval:
    """Wilson's score interval of a proportion `rate` observed on `n` (possibly effective, not
    whole) independent trials; inside [0, 1] for any n > 0."""
    if n <= 0:
        return (0.0, 1.0)
    z2n = z * z / n
    centre = (rate + z2n / 2) / (1 + z2n)
    half = z * math.sqrt(rate * (1 - rate) / n + z * z / (4 * n * n)) / (1 + z2n)
    # Exact at the ends (rate 0 or 1 is a bound), whatever the rounding.
    return (max(0.0, min(rate, centre - half)), min(1.0, max(rate, centre + half)))


def proportion_ci95(successes: int, trials: int) -> Interval | None:
    """Wilson's 95 % interval of successes / trials over independent trials (e.g. one decision
    per frozen state); None without trials."""
    return None if trials <= 0 else wilson_interval(successes / trials, trials)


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


def _clustered_interval(ratio: float, contributions: Sequence[float], trials: float) -> Interval:
    """Korn and Graubard's interval of a proportion estimated over clusters (rounds of several
    grasps): Wilson's interval on the effective number of trials R (1 - R) / var(R) (at most
    the actual `trials`: clustering never adds information), shrunk by (z / t_{n-1})^2 so the
    few clusters a CPU affords widen it as Student's t would."""
    n = len(contributions)
    variance = sum(u * u for u in contributions) / (n * (n - 1))
    spread = ratio * (1 - ratio)
    effective = trials if variance <= 0 or spread <= 0 else min(trials, spread / variance)
    t975 = float(scipy.stats.t.ppf(0.975, n - 1))
    return wilson_interval(ratio, effective * (Z975 / t975) ** 2)


def ratio_ci95(numerators: Sequence[float], denominators: Sequence[float]) -> Interval | None:
    """95 % interval of the rate sum(num) / sum(den) (each num <= its den) with the pairs
    (rounds) as the independent units (`_clustered_interval`); None below two units or without
    denominators."""
    linearised = _linearised_ratio(list(zip(numerators, denominators, strict=True)))
    if linearised is None or len(numerators) < 2:
        return None
    return _clustered_interval(linearised[0], linearised[1], sum(denominators))


def _correlation(u: Sequence[float], v: Sequence[float]) -> float:
    """Pearson correlation of two mean-zero sequences; 0 where either does not vary."""
    suu, svv = sum(x * x for x in u), sum(y * y for y in v)
    if suu <= 0 or svv <= 0:
        return 0.0
    return max(-1.0, min(1.0, sum(x * y for x, y in zip(u, v, strict=True)) / math.sqrt(suu * svv)))


def mover_difference(
    a: float, interval_a: Interval, b: float, interval_b: Interval, correlation: float
) -> Interval:
    """Interval of the difference a - b of two correlated proportions from their own intervals
    (Newcombe's square-and-add, the MOVER of Zou and Donner, with the correlation of the paired
    estimates); inside [-1, 1] whenever both intervals are inside [0, 1]."""
    (la, ua), (lb, ub) = interval_a, interval_b
    d = a - b
    lower = math.sqrt(
        max(0.0, (a - la) ** 2 - 2 * correlation * (a - la) * (ub - b) + (ub - b) ** 2)
    )
    upper = math.sqrt(
        max(0.0, (ua - a) ** 2 - 2 * correlation * (ua - a) * (b - lb) + (b - lb) ** 2)
    )
    return (max(-1.0, d - lower), min(1.0, d + upper))


def paired_ratio_difference(
    a: Sequence[tuple[float, float]], b: Sequence[tuple[float, float]]
) -> tuple[float | None, Interval | None]:
    """sum(y_a) / sum(x_a) - sum(y_b) / sum(x_b) over paired rounds [(y, x), ...] (round i of
    `a` played the scene of round i of `b`), and its 95 % interval: `mover_difference` of the
    two rates' `ratio_ci95` intervals with the correlation of the rounds' linearised
    contributions, so the variance the two share through the scene drops out. (None, None)
    without denominators, a None interval below two pairs."""
    if len(a) != len(b):
        raise ValueError(f"paired rounds differ in number: {len(a)} and {len(b)}")
    linear_a, linear_b = _linearised_ratio(a), _linearised_ratio(b)
    if linear_a is None or linear_b is None:
        return None, None
    (ra, ua), (rb, ub) = linear_a, linear_b
    if len(a) < 2:
        return ra - rb, None
    interval_a = _clustered_interval(ra, ua, sum(x for _, x in a))
    interval_b = _clustered_interval(rb, ub, sum(x for _, x in b))
    return ra - rb, mover_difference(ra, interval_a, rb, interval_b, _correlation(ua, ub))


def paired_proportion_difference(
    a: Sequence[bool], b: Sequence[bool]
) -> tuple[float | None, Interval | None]:
    """mean(a) - mean(b) of paired successes (item i of both on the same unit, e.g. two
    methods' decisions on one frozen state) and its 95 % interval: `mover_difference` of the
    two Wilson intervals with the phi correlation of the pairs. (None, None) without pairs."""
    if len(a) != len(b):
        raise ValueError(f"paired outcomes differ in number: {len(a)} and {len(b)}")
    n = len(a)
    if n == 0:
        return None, None
    pa, pb = sum(map(bool, a)) / n, sum(map(bool, b)) / n
    phi = _correlation([x - pa for x in map(bool, a)], [y - pb for y in map(bool, b)])
    return pa - pb, mover_difference(pa, wilson_interval(pa, n), pb, wilson_interval(pb, n), phi)


def paired_mean_difference(
    a: Sequence[float], b: Sequence[float]
) -> tuple[float | None, Interval | None]:
    """mean(a - b) of paired measurements (item i of both on the same unit, e.g. two codes'
    depth RMSE on one scene) and its 95 % Student-t interval. (None, None) without pairs, a
    None interval below two."""
    if len(a) != len(b):
        raise ValueError(f"paired measurements differ in number: {len(a)} and {len(b)}")
    d = [x - y for x, y in zip(a, b, strict=True)]
    if not d:
        return None, None
    mean = sum(d) / len(d)
    if len(d) < 2:
        return mean, None
    sd = (sum((x - mean) ** 2 for x in d) / (len(d) - 1)) ** 0.5
    half = float(scipy.stats.t.ppf(0.975, len(d) - 1)) * sd / len(d) ** 0.5
    return mean, (mean - half, mean + half)


def round_interval(interval: Interval | None) -> list[float] | None:
    """An interval as a JSON pair rounded to 1e-4."""
    return None if interval is None else [round(interval[0], 4), round(interval[1], 4)]


def excludes_zero(interval: Sequence[float] | None) -> bool:
    """Whether a difference's interval lies wholly on one side of zero (significant at 95 %)."""
    return interval is not None and (interval[0] > 0 or interval[1] < 0)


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


def reconstruct_seconds(timing: Mapping) -> float | None:
    """Seconds of a decision's reconstruction and its point cloud, from its `timing` field;
    None where the reconstruction was loaded, not made (`reconstruction_reused`: a study's
    cached fit), which is no reconstruction time."""
    if timing.get("reconstruction_reused"):
        return None
    return timing.get("reconstruct_s", 0.0) + timing.get("cloud_s", 0.0)


def made_reconstruction_seconds(timings: Sequence[Mapping]) -> list[float]:
    """`reconstruct_seconds` of the decisions whose reconstruction was made, not loaded."""
    seconds = [reconstruct_seconds(t) for t in timings]
    return [s for s in seconds if s is not None]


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
                "success_rate_ci95": round_interval(
                    ratio_ci95([r["successes"] for r in rs], [r["attempts"] for r in rs])
                ),
                "declutter_rate_ci95": round_interval(
                    ratio_ci95([r["removed"] for r in rs], [r["objects"] for r in rs])
                ),
                "depth_rmse_m": round4(_mean(rmses)),
                "reconstruct_s": round4(_mean(made_reconstruction_seconds(timing))),
                "detect_s": round4(_mean([t["detect_s"] for t in timing if "detect_s" in t])),
            }
        )
    rows.sort(key=lambda row: (row["scene"], row["materials"], row["trajectory"], row["method"]))
    return rows


def paired_comparisons(rounds: Sequence[dict], reference: str = "rgbgrasp") -> list[dict]:
    """Differences a - b in SR and DR between cells that played the same scenes, paired by
    scene seed: `reference` against every other method on the same scene, materials and
    trajectory; and, per method, each circular view range against the widest one run. A
    difference is significant at 95 % when its interval excludes 0 (`excludes_zero`)."""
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
            row[f"{rate}_diff"], row[f"{rate}_diff_ci95"] = round4(diff), round_interval(ci95)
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
