"""Whether two runs of the same rounds made the same records, and where they first part.

A rerun of logged rounds (the same code on another install, or new code on the same one)
should give the logged lines bit for bit, apart from times and the machine (`TIMING_KEYS`).
Where it does not, the first differing field of a round's first differing attempt says at which
stage it parted, read off the records: `observation` (the depth RMSE against the true depth of
the views differs, so the views or the scene do), `cloud` (the number of points), `grasp`
(pose, width, score, number of candidates), `outcome` (how the step ended).

Two run directories (`compare_runs`) match only if, besides every shared round, they hold the
same config and the rerun holds every committed round of the reference.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rgbgrasp_env.protocol.config import config_to_json, load_config
from rgbgrasp_env.protocol.records import TIMING_KEYS, RoundKey, load_runs, round_key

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


@dataclass(frozen=True)
class RunComparison:
    """Two run directories compared (`compare_runs`)."""

    rows: list[dict[str, Any]]
    """`compare_rounds`' row of every round both hold."""
    missing: list[RoundKey]
    """Committed rounds of the reference that the rerun lacks, sorted."""
    extra: list[RoundKey]
    """Committed rounds of the rerun that the reference lacks, sorted."""
    config_differences: dict[str, tuple[Any, Any]]
    """config.json field -> (reference value, rerun value), as `config_to_json` writes them
    (policies: name -> spec, None where a run lacks the policy); empty when the configs are
    the same (`config_from_json` reads either format)."""

    @property
    def identical(self) -> bool:
        """Whether the rerun made the reference's records: the same config, every reference
        round held by the rerun, and every shared round identical."""
        return (
            not self.missing
            and not self.config_differences
            and all(row["identical"] for row in self.rows)
        )


def config_differences(reference: Mapping[str, Any], rerun: Mapping[str, Any]) -> dict:
    """The fields in which two `config_to_json` outputs differ: field -> (reference, rerun);
    `policies` compared by name (name -> (spec or None, spec or None), the differing ones)."""
    differences: dict[str, tuple[Any, Any]] = {}
    for name in sorted(set(reference) | set(rerun)):
        a, b = reference.get(name), rerun.get(name)
        if name == "policies":
            specs_a = {p["name"]: p for p in a or ()}
            specs_b = {p["name"]: p for p in b or ()}
            for policy in sorted(set(specs_a) | set(specs_b)):
                if specs_a.get(policy) != specs_b.get(policy):
                    differences[f"policy {policy}"] = (specs_a.get(policy), specs_b.get(policy))
        elif a != b:
            differences[name] = (a, b)
    return differences


def compare_runs(reference_dir: str | Path, rerun_dir: str | Path) -> RunComparison:
    """Compare the committed rounds of a reference run directory and of a rerun of it, and
    their configs (`load_config`: ValueError or FileNotFoundError for a directory that is not
    a clutter-removal run)."""
    configs = [config_to_json(load_config(d)) for d in (reference_dir, rerun_dir)]
    (ref_rounds, ref_attempts), (new_rounds, new_attempts) = (
        load_runs([Path(d)]) for d in (reference_dir, rerun_dir)
    )
    ref_keys = {round_key(r) for r in ref_rounds}
    new_keys = {round_key(r) for r in new_rounds}
    return RunComparison(
        rows=compare_rounds(ref_attempts, new_attempts),
        missing=sorted(ref_keys - new_keys),
        extra=sorted(new_keys - ref_keys),
        config_differences=config_differences(*configs),
    )


def comparison_problems(comparison: RunComparison, shown: int = 5) -> list[str]:
    """One line for each way the rerun is not the reference apart from differing rounds: the
    reference's rounds it lacks (the first `shown` named), the rounds only it holds, and each
    differing config field."""

    def named(keys: Sequence[RoundKey]) -> str:
        text = ", ".join(" / ".join(map(str, key)) for key in keys[:shown])
        return text + (f" and {len(keys) - shown} more" if len(keys) > shown else "")

    lines = []
    if comparison.missing:
        lines.append(
            f"the rerun lacks {len(comparison.missing)} committed rounds of the reference: "
            + named(comparison.missing)
        )
    if comparison.extra:
        lines.append(
            f"the rerun holds {len(comparison.extra)} rounds the reference lacks (not compared): "
            + named(comparison.extra)
        )
    for field, (reference, rerun) in comparison.config_differences.items():
        lines.append(f"another config: {field} {json.dumps(reference)} -> {json.dumps(rerun)}")
    return lines
