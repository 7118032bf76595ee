"""Which machine logged which rounds: stage times are comparable only within one machine."""

from __future__ import annotations

import statistics
from collections import Counter
from collections.abc import Sequence

from rgbgrasp_env.protocol.records import round_key
from rgbgrasp_env.protocol.statistics import made_reconstruction_seconds, round4

NOT_RECORDED = "machine not recorded"


def machine_of(round_line: dict) -> str:
    """The machine a round line names; rounds logged before the field existed name none."""
    return round_line.get("machine", NOT_RECORDED)


def machines_of(rounds: Sequence[dict]) -> str | None:
    """Where `rounds` ran: the one machine, or each with its round count when several machines
    added to the logs (their times are then not from one machine); None for no rounds. Rounds
    logged before the field existed count as "machine not recorded"."""
    counts = Counter(machine_of(r) for r in rounds)
    if len(counts) <= 1:
        return next(iter(counts), None)
    return "; ".join(
        f"{name} ({n} round{'' if n == 1 else 's'})" for name, n in counts.most_common()
    )


def seconds_by_machine(rounds: Sequence[dict], attempts: Sequence[dict]) -> list[dict]:
    """Seconds per decision of each (method, trajectory) on each machine that logged its rounds,
    pooled over scenes and materials: `reconstruct_s` (reconstruction and its point cloud; mean
    and median) and `detect_s` (mean). A decision counts for the machine of its round line, so
    only committed rounds count."""
    machine = {round_key(r): machine_of(r) for r in rounds}
    groups: dict[tuple[str, str, str], list[dict]] = {}
    for a in attempts:
        where = machine.get(round_key(a))
        if where is not None:
            groups.setdefault((a["method"], a["trajectory"], where), []).append(a.get("timing", {}))
    round_counts = Counter((key[0], key[3], where) for key, where in machine.items())
    rows = []
    for (method, trajectory, where), timing in sorted(groups.items()):
        reconstruct = made_reconstruction_seconds(timing)
        detect = [t["detect_s"] for t in timing if "detect_s" in t]
        rows.append(
            {
                "method": method,
                "trajectory": trajectory,
                "machine": where,
                "rounds": round_counts[(method, trajectory, where)],
                "decisions": len(timing),
                "reconstruct_s": round4(
                    sum(reconstruct) / len(reconstruct) if reconstruct else None
                ),
                "reconstruct_s_median": round4(
                    statistics.median(reconstruct) if reconstruct else None
                ),
                "detect_s": round4(sum(detect) / len(detect) if detect else None),
            }
        )
    return rows
