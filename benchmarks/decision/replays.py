"""Replaying the decision benchmark's logged grasps on their frozen states: the records of a
run directory, the environment they were decided in, and a resumable loop that executes each
logged grasp again and appends a line per replay. The studies that replay decisions
(`benchmarks.studies.grasp_disturbance`, `approach_contacts`, `wall_pinches`) share them.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from benchmarks.decision.run_dir import RUN_DIR, STATES_FILE
from benchmarks.results_file import RESULTS_DIR
from rgbgrasp_env.protocol import ProtocolConfig, RoundRunner, read_jsonl
from rgbgrasp_env.protocol.config import config_from_json
from rgbgrasp_env.protocol.decision_states import DecisionState
from rgbgrasp_env.protocol.records import reopen_jsonl

__all__ = [
    "RECORDS_FILE",
    "read_records",
    "records_config",
    "replay_all",
    "replay_key",
    "replay_study_parser",
]

RECORDS_FILE = RUN_DIR / "decisions.jsonl"
"""The committed decision records that the replay studies read by default."""


def read_records(path: Path, variants: Sequence[str]) -> list[dict]:
    """The complete decision lines of `variants` (a torn last line is skipped)."""
    return [x for x in read_jsonl(path) if x["variant"] in variants]


def records_config(records_path: Path, states_path: Path) -> ProtocolConfig:
    """The environment settings the decisions were made in (the run directory's config.json),
    after checking that they were made on the states of `states_path`."""
    stored = json.loads((records_path.parent / "config.json").read_text())
    digest = hashlib.sha256(states_path.read_bytes()).hexdigest()
    if stored["states_sha256"] != digest:
        raise SystemExit(f"{records_path} holds decisions on other states than {states_path}")
    return config_from_json(stored["environment"])


def replay_key(line: Mapping[str, Any]) -> tuple[str, str, str]:
    """(variant, state, logged grasp): a record and its replay line share it."""
    return line["variant"], line["state"], json.dumps(line["grasp_pose"])


def replay_all(
    records: Sequence[dict],
    states: Mapping[str, DecisionState],
    config: ProtocolConfig,
    log: Path,
    replay: Callable[[Any, DecisionState, Mapping[str, Any]], dict],
    progress: Callable[[int, int, Mapping[str, Any]], str],
) -> list[dict]:
    """Replay the records `log` does not hold yet (`replay(env, state, record)` gives a line
    keyed as its record by `replay_key`), appending a line each as it finishes and printing
    `progress(count, total, line)`; every replay line of `records` (old and new)."""
    lines = reopen_jsonl(log)
    wanted = {replay_key(r) for r in records}
    done = {replay_key(x): x for x in lines if replay_key(x) in wanted}
    todo = [r for r in records if replay_key(r) not in done]
    print(f"{log}: {len(done)} replays held, {len(todo)} to run", flush=True)
    runner = RoundRunner(config)
    start = time.perf_counter()
    try:
        with open(log, "a") as f:
            for count, record in enumerate(todo, 1):
                state = states[record["state"]]
                line = replay(runner.env(*state.cell), state, record)
                f.write(json.dumps(line) + "\n")
                f.flush()
                done[replay_key(line)] = line
                print(progress(count, len(todo), line), flush=True)
    finally:
        runner.close()
    if todo:
        print(f"{len(todo)} replays in {time.perf_counter() - start:.0f} s", flush=True)
    return [done[replay_key(r)] for r in records]


def replay_study_parser(
    module: str, doc: str, variants: Sequence[str], limit_help: str
) -> argparse.ArgumentParser:
    """The command line of a study that replays logged decisions of the decision benchmark:
    which variants, the decision records, the frozen states, a limit and the results folder."""
    parser = argparse.ArgumentParser(prog=f"python -m {module}", description=doc.split("\n\n")[0])
    parser.add_argument("--variants", nargs="+", default=list(variants))
    parser.add_argument("--records", type=Path, default=RECORDS_FILE, help="(%(default)s)")
    parser.add_argument("--states", type=Path, default=STATES_FILE, help="(%(default)s)")
    parser.add_argument("--limit", type=int, default=None, help=limit_help)
    parser.add_argument("--out", type=Path, default=RESULTS_DIR, help="(%(default)s)")
    return parser
