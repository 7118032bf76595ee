"""Whether two runs of the same rounds made the same records, and where they first part.

A rerun of logged rounds (the same code on another install, or new code on the same one)
should give the logged lines bit for bit, apart from times and the machine (`TIMING_KEYS`).
Where it does not, the first differing field of a round's first differing attempt says at which
stage it parted, read off the records: `observation` (the depth RMSE against the true depth of
the views differs, so the views or the scene do), `cloud` (the number of points), `grasp`
(pose, width, score, number of candidates), `outcome` (how the step ended).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from rgbgrasp_env.protocol.records import TIMING_KEYS, RoundKey, round_key

STAGES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("observation", ("depth_rmse_m",)),
    ("cloud", ("num_points",)),
    ("grasp", ("num_grasps", "grasp_pose", "width", "score")),
    ("outcome", ("outcome", "failure_reason", "grasped_object")),
)
"""The stages of a decision, in order, and the attempt fields that show each."""


def _reproducible(line: Mapping[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in line.items() if k not in TIMING_KEYS}


def first_difference(reference: Mapping[str, Any], rerun: Mapping[str, Any]) -> str | None:
    """The stage (`STAGES`) at which two attempt lines of one decision part; None if equal."""
    a, b = _reproducible(reference), _reproducible(rerun)
    if a == b:
        return None
    for stage, fields in STAGES:
        if any(a.get(f) != b.get(f) for f in fields):
            return stage
    return "other"


def compare_rounds(
    reference: Sequence[Mapping[str, Any]], rerun: Sequence[Mapping[str, Any]]
) -> list[dict[str, Any]]:
    """One row per round that both attempt lists hold: how many attempts are identical, and the
    first differing attempt with its stage (`first_difference`)."""
    by_round: dict[RoundKey, list[list[Mapping[str, Any]]]] = {}
    for side, lines in enumerate((reference, rerun)):
        for line in sorted(lines, key=lambda a: a["attempt"]):
            by_round.setdefault(round_key(line), [[], []])[side].append(line)
    rows = []
    for key, (ref, new) in sorted(by_round.items()):
        if not ref or not new:
            continue
        diverged = next(
            (
                (i, stage)
                for i, (a, b) in enumerate(zip(ref, new, strict=False))
                if (stage := first_difference(a, b)) is not None
            ),
            None,
        )
        if diverged is None and len(ref) != len(new):
            diverged = (min(len(ref), len(new)), "outcome")  # one round ended sooner
        rows.append(
            {
                "method": key[0],
                "scene": key[1],
                "materials": key[2],
                "trajectory": key[3],
                "round": key[4],
                "attempts": len(ref),
                "identical": diverged is None,
                "first_different_attempt": None if diverged is None else diverged[0],
                "first_different_stage": None if diverged is None else diverged[1],
            }
        )
    return rows
