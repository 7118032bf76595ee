"""What the hand touches first when a grasp's approach fails, on the frozen states of the
decision-level benchmark.

    python -m benchmarks.studies.approach_contacts
    python -m benchmarks.studies.approach_contacts --variants gt-depth --limit 5 --out /tmp/ac

For every logged decision of `--variants` in the decision benchmark's `decisions.jsonl` that
failed with `approach_collision` (the hand touched something on its straight way in), the
decision's frozen state is restored and its logged grasp executed again
(`studies.grasp_disturbance`'s replay: the run directory's own environment settings). The robot's
contact query (`RobotController.hand_contacts`, which stops a move on contact) is watched
during the replay, and two moments are kept:

- the first *near* contact: MuJoCo reports a contact of a finger geom from 1 mm away (its
  contact margin) and pushes already there, while the approach stops only at touch;
- the first *touch* (distance <= 0), which stopped the approach: the hand geom, the object,
  and the contact point in the logged grasp's TCP frame (x across the finger's breadth, y the
  closing axis, z the approach, millimetres), so `|y|` next to half the grasp's width is the
  inner face of a finger (the pad).

Per line also: whether the touched object is the grasp's target (the object with the most
true surface between the fingers, `diagnosis.diagnose_grasp`), how far the TCP still was from
the grasp at the near contact and at the touch, and how far the touched object had moved by
the touch (pushed from within the margin). A replay that does not fail as logged is kept but
left out of the figures (`mismatches`).

Each replay is one line of `<--out>/approach_contacts_replays.jsonl`, written as it finishes;
a rerun skips the ones there. The table goes to `<--out>/approach_contacts.{json,md}`: per
group of variants (`GROUPS`: the default agent's draws together, gt-depth, rgbd-fused, each
other variant alone), `collisions` (replays that matched), `target_share` (first touch on the
grasp's own target, Wilson 95 %), `pad_share` (on a finger's inner face: `|y|` within
`PAD_TOLERANCE_MM` of half the width), `tips_share` (on the fingertips past the TCP, z > 0),
`pushed_median_m` (the touched object's displacement by the touch), `near_remaining_median_m`
and `touch_remaining_median_m` (TCP to grasp, metres).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Mapping, Sequence
from typing import Any

import mujoco
import numpy as np

from benchmarks.decision.draws import NO_FLOOR_AGENT_DRAWS
from benchmarks.decision.replays import (
    read_records,
    records_config,
    replay_all,
    replay_study_parser,
)
from benchmarks.results_file import write_results
from rgbgrasp_env.grasp_execution import GraspExecutionConfig
from rgbgrasp_env.protocol.decision_states import DecisionState, read_states, restore
from rgbgrasp_env.protocol.diagnosis import diagnose_grasp, logged_grasp, true_surfaces
from rgbgrasp_env.protocol.records import machine_description
from rgbgrasp_env.protocol.replay import compared, logged_action
from rgbgrasp_env.protocol.statistics import proportion_ci95, round4, round_interval

NAME = "approach_contacts"
REPLAYS_FILE = f"{NAME}_replays.jsonl"
GROUPS = {"rgbgrasp (5 draws, no floor)": NO_FLOOR_AGENT_DRAWS}
VARIANTS = (*NO_FLOOR_AGENT_DRAWS, "gt-depth", "rgbd-fused")
PAD_TOLERANCE_MM = 1.5
"""A touch within this of a finger's inner face (|y| = width / 2) is on the pad."""


class ContactWatch:
    """Wraps a robot's `hand_contacts` and keeps the first near contact (a hand geom within
    its margin of a body that is not the hand's) and the first touch it reported."""

    def __init__(self, robot: Any) -> None:
        self.robot = robot
        self.model, self.data = robot.model, robot.data
        self.start = self.data.xpos.copy()
        self.near: dict | None = None
        self.touch: dict | None = None
        query = robot.hand_contacts

        def watched() -> set[int]:
            touching = query()
            self._look(touching)
            return touching

        robot.hand_contacts = watched  # this robot only: it is rebuilt at every reset

    def _look(self, touching: set[int]) -> None:
        if self.touch is not None:
            return
        m, d = self.model, self.data
        for c, own, other in self.robot.hand_contact_pairs():
            found = {
                "hand_geom": mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, own)
                or mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.geom_bodyid[own])),
                "body": other,
                "distance_m": float(c.dist),
                "point": np.array(c.pos, dtype=float),
                "tcp": self.robot.tcp_pose()[:3, 3].copy(),
                "pushed_m": float(np.linalg.norm(d.xpos[other] - self.start[other])),
            }
            if self.near is None:
                self.near = found
            if touching and c.dist <= 0.0:
                self.touch = found
                return


def replay_record(env: Any, state: DecisionState, record: Mapping[str, Any]) -> dict:
    """Restore `state`, execute the record's logged grasp with the contacts watched, and
    return the replay line (see the module docstring)."""
    start = time.perf_counter()
    restore(env, state)
    world = env.unwrapped.world
    grasp = logged_grasp(record)
    target = diagnose_grasp(
        true_surfaces(world), grasp, env.unwrapped.hand, GraspExecutionConfig().transit_distance
    ).target
    watch = ContactWatch(env.unwrapped._robot)
    _, _, _, _, info = env.step(logged_action(record))
    logged, replayed = compared(record, info)
    names = {
        world.objects[i].body_name: world.objects[i].mesh.name for i in range(len(world.objects))
    }

    def described(contact: dict | None) -> dict | None:
        if contact is None:
            return None
        body = mujoco.mj_id2name(world.model, mujoco.mjtObj.mjOBJ_BODY, contact["body"])
        local = grasp.rotation.T @ (contact["point"] - grasp.position)
        return {
            "hand_geom": contact["hand_geom"],
            "object": names.get(body, body),
            "distance_m": round(contact["distance_m"], 6),
            "point_tcp_mm": [round(float(v) * 1000.0, 2) for v in local],
            "remaining_m": round(float(np.linalg.norm(contact["tcp"] - grasp.position)), 5),
            "pushed_m": round(contact["pushed_m"], 5),
        }

    return {
        **{k: record[k] for k in ("variant", "state", "scene", "materials", "grasp_pose")},
        "width": record["width"],
        "target": target,
        "near": described(watch.near),
        "touch": described(watch.touch),
        "logged": logged,
        "replayed": replayed,
        "matches": logged == replayed,
        "wall_s": round(time.perf_counter() - start, 3),
        "machine": machine_description(),
    }


def progress_line(count: int, total: int, line: Mapping[str, Any]) -> str:
    touch = line["touch"] or {}
    return (
        f"[{count}/{total}] {line['variant']} {line['state']}: touched {touch.get('object')} "
        f"with {touch.get('hand_geom')}, target {line['target']}, {line['wall_s']:.1f} s"
    )


def on_pad(line: Mapping[str, Any]) -> bool:
    """Whether the first touch lies on a finger's inner face."""
    y = abs(line["touch"]["point_tcp_mm"][1])
    return abs(y - 500.0 * line["width"]) <= PAD_TOLERANCE_MM


def summary_row(group: str, lines: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """One row of the table for the replays `lines` of one group."""
    matched = [x for x in lines if x["matches"] and x["touch"] is not None]
    n = len(matched)

    def share(flags: list[bool]) -> tuple[float | None, Any]:
        k = sum(flags)
        return (round4(k / n) if n else None), round_interval(proportion_ci95(k, n))

    target, target_ci = share([x["touch"]["object"] == x["target"] for x in matched])
    pad, pad_ci = share([on_pad(x) for x in matched])
    tip, _ = share([x["touch"]["point_tcp_mm"][2] > 0.0 for x in matched])

    def median(values: list[float]) -> float | None:
        return round4(float(np.median(values))) if values else None

    return {
        "variants": group,
        "collisions": n,
        "target_share": target,
        "target_share_ci95": target_ci,
        "pad_share": pad,
        "pad_share_ci95": pad_ci,
        "tips_share": tip,
        "pushed_median_m": median([x["touch"]["pushed_m"] for x in matched]),
        "near_remaining_median_m": median(
            [x["near"]["remaining_m"] for x in matched if x["near"] is not None]
        ),
        "touch_remaining_median_m": median([x["touch"]["remaining_m"] for x in matched]),
        "mismatches": len(lines) - n,
    }


def rows(lines: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The table: each group of `GROUPS` present, then every other variant alone."""
    grouped = {name: set(members) for name, members in GROUPS.items()}
    taken = set().union(*grouped.values())
    out = [
        summary_row(name, [x for x in lines if x["variant"] in members])
        for name, members in grouped.items()
        if any(x["variant"] in members for x in lines)
    ]
    for variant in dict.fromkeys(x["variant"] for x in lines):
        if variant not in taken:
            out.append(summary_row(variant, [x for x in lines if x["variant"] == variant]))
    return out


NOTES = (
    "Replays of the decision benchmark's approach collisions (`benchmarks/studies/"
    "approach_contacts.py`). `target_share`: the first touch is on the grasp's own target; "
    "`pad_share`: on a finger's inner face; `tips_share`: on the fingertips past the TCP (z > 0); "
    "`pushed_median_m`: how far the touched object had moved by the touch (MuJoCo pushes "
    "from within the finger geoms' 1 mm contact margin); `near_remaining_median_m` and "
    "`touch_remaining_median_m`: the TCP's distance to the grasp at the first near contact "
    "and at the touch."
)


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = replay_study_parser(
        "benchmarks.studies.approach_contacts", __doc__, VARIANTS, "only the first N collisions"
    )
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> None:
    args = parse_args(argv)
    records = read_records(args.records, args.variants)
    collisions = [x for x in records if x["failure_reason"] == "approach_collision"]
    if not collisions:
        raise SystemExit(f"{args.records} holds no approach collision of {args.variants}")
    if args.limit is not None:
        collisions = collisions[: args.limit]
    states = {s.id: s for s in read_states(args.states)}
    config = records_config(args.records, args.states)
    log = args.out / REPLAYS_FILE
    lines = replay_all(collisions, states, config, log, replay_record, progress_line)
    machines = "; ".join(sorted({x["machine"] for x in lines})) or None
    title = "Approach contacts: what the hand touches first when its approach fails"
    path = write_results(NAME, rows(lines), title, args.out, NOTES, machine=machines)
    print(path.with_suffix(".md").read_text())


if __name__ == "__main__":
    main()
