"""The run directory: its config, its policies' records, its crash-safe logs, and recovery after
an interruption.

`policies.json` holds what each policy was built of (`check_policy_records`): a resume after a
changed default is refused. Each session that opens it (a start, every resume) appends what
shaped its results to `sessions.jsonl` (`session_record`: the package versions, the OpenGL
backend, the machine), so that a rerun that does not match can be traced to its install. A
round counts only once its line is in `rounds.jsonl`; its attempt lines reach the disk before
that line. After a crash, `recover_run_dir` keeps the committed rounds and drops the attempt
lines of a round that was cut off (it is rerun from its start), so a resumed run loses and
repeats nothing.
"""

from __future__ import annotations

import datetime
import itertools
import json
import os
import platform
import sys
from collections.abc import Iterable, Mapping, Sequence
from importlib import metadata
from pathlib import Path

from rgbgrasp_env.protocol.config import PolicySpec, ProtocolConfig, config_to_json, same_config
from rgbgrasp_env.protocol.records import (
    contributed_rounds,
    machine_description,
    read_jsonl,
    rewrite_jsonl,
    round_key,
)
from rgbgrasp_env.robot import finger_hand
from rgbgrasp_task.config_record import config_record, record_differences, record_sha256
from rgbgrasp_task.workspace import Workspace

RESULT_SHAPING_PACKAGES = (
    "mujoco", "numpy", "scipy", "torch", "gymnasium", "gymnasium-robotics", "trimesh", "coacd",
    "mink", "opencv-python-headless", "rgbgrasp",
)  # fmt: skip
"""The installed packages whose versions decide a round's records (physics, rendering, the
agent's arithmetic); a run directory records them for every session."""


def session_record() -> dict:
    """What this process would shape results with: package versions, Python, the OpenGL
    backend (`MUJOCO_GL`), the machine, and the date."""
    versions = {}
    for name in RESULT_SHAPING_PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "python": platform.python_version(),
        "packages": versions,
        "mujoco_gl": os.environ.get("MUJOCO_GL"),
        "machine": machine_description(),
        "argv": sys.argv,
    }


class AnotherConfigError(ValueError):
    """The run directory holds a run of another config."""


def open_run_dir(config: ProtocolConfig, run_dir: Path) -> list[dict]:
    """Create `run_dir` with `config`'s config.json, or check that the one there is `config`
    (in either format, `config_from_json`; an old one is left as it is); make the logs
    consistent (`recover_run_dir`) and return the committed round lines. The policies' records
    are checked apart (`check_policy_records`), by the caller that is about to run them:
    building a policy may need what only a machine that runs it has (a checkpoint)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / "config.json"
    if path.exists():
        if not same_config(json.loads(path.read_text()), config):
            raise AnotherConfigError(
                f"{run_dir} holds a run of another config; resume with its own"
            )
    else:
        path.write_text(json.dumps(config_to_json(config), indent=2) + "\n")
    with open(run_dir / "sessions.jsonl", "a") as f:
        f.write(json.dumps(session_record()) + "\n")
    return recover_run_dir(run_dir)


POLICY_RECORDS_FILE = "policies.json"
"""A run directory's record of each policy it was run with: {name: {"sha256", "record"}}
(`rgbgrasp_task.config_record`)."""


def stored_policy_records(run_dir: Path) -> dict[str, dict]:
    """`run_dir`'s `POLICY_RECORDS_FILE`: {name: {"sha256", "record"}}; {} where it has none."""
    path = Path(run_dir) / POLICY_RECORDS_FILE
    return json.loads(path.read_text()) if path.exists() else {}


def policy_records(specs: Iterable[PolicySpec], fingers: str) -> dict[str, dict]:
    """{name: {"sha256", "record"}} of each spec's policy, built here as the workers build it
    (the default workspace, the hand of the environment's `fingers`): what the run's decisions
    are made of, defaults included."""
    hand = finger_hand(fingers)
    records = {}
    for spec in specs:
        record = config_record(spec.build(Workspace(), hand))
        records[spec.name] = {"sha256": record_sha256(record), "record": record}
    return records


def policy_record_changes(run_dir: Path, records: Mapping[str, dict]) -> dict[str, list[str]]:
    """What differs (`record_differences`) for each policy of `records` (`policy_records`)
    that `run_dir`'s `POLICY_RECORDS_FILE` holds a record of and that is built otherwise now (a
    changed default, other weights); a setting added since, with the behaviour the code had
    before it, is no difference. Reads only."""
    stored = stored_policy_records(run_dir)
    changes = {}
    for name, entry in records.items():
        old = stored.get(name)
        if old is not None and old["sha256"] != entry["sha256"]:
            differences = record_differences(old["record"], entry["record"], added=[])
            if differences:
                changes[name] = differences
    return changes


def check_pooled_policies(run_dirs: Sequence[Path]) -> list[str]:
    """Pooling `run_dirs` (`records.contributed_rounds`) must not put rounds of one policy name
    built two ways in one row: AnotherConfigError naming the policy and what differs when two
    directories that give rounds of it hold different `POLICY_RECORDS_FILE` records of it.
    Returns a warning per policy whose rounds come from several directories, one of them
    without a record (a run from before records were kept: unchecked)."""
    sources: dict[str, list[Path]] = {}
    for run_dir, rounds in contributed_rounds(run_dirs):
        for name in dict.fromkeys(r["method"] for r in rounds):
            sources.setdefault(name, []).append(run_dir)
    stored = {d: stored_policy_records(d) for d in dict.fromkeys(sum(sources.values(), []))}
    warnings = []
    for name, dirs in sources.items():
        if len(dirs) < 2:
            continue
        recorded = {d: stored[d][name] for d in dirs if name in stored[d]}
        for first, run_dir in itertools.pairwise(recorded):
            if recorded[run_dir]["sha256"] != recorded[first]["sha256"]:
                differences = record_differences(
                    recorded[first]["record"], recorded[run_dir]["record"], added=[]
                )
                shown = "; ".join(differences[:8]) or "its record"
                raise AnotherConfigError(
                    f"policy {name!r} has rounds in {first} and in {run_dir}, built "
                    f"otherwise ({shown}); pool the directories where it is built alike"
                )
        unrecorded = [str(d) for d in dirs if d not in recorded]
        if unrecorded:
            warnings.append(
                f"policy {name!r} has rounds in {', '.join(map(str, dirs))}; "
                f"{', '.join(unrecorded)} {'holds' if len(unrecorded) == 1 else 'hold'} "
                "no record of how it was built "
                f"({POLICY_RECORDS_FILE}): pooled unchecked"
            )
    return warnings


def check_policy_records(
    run_dir: Path, records: Mapping[str, dict], held: Iterable[str] = ()
) -> list[str]:
    """Check `records` (`policy_records`) against `run_dir`'s `POLICY_RECORDS_FILE` and add the
    new ones to it. AnotherConfigError when a policy the run holds a record of is built
    otherwise now (a changed default, other weights, a setting removed), naming what differs:
    its old and new decisions would be mixed under one name. A setting the stored record lacks
    is one the code gained since, whose default, by this project's rule, does what the code did
    before: it is added to the record with a warning. Also warns for policies in `held` (names
    with results in the run) without any record: a run made before records were kept, its
    record taken from this build, unchecked. Returns the warnings."""
    path = Path(run_dir) / POLICY_RECORDS_FILE
    stored = stored_policy_records(run_dir)
    warnings, held = [], set(held)
    for name, entry in records.items():
        old = stored.get(name)
        if old is None:
            if name in held:
                warnings.append(
                    f"{run_dir} holds results of {name!r} but no record of how it was built "
                    f"(a run from before {POLICY_RECORDS_FILE}); recording this build's, "
                    "unchecked against the earlier results"
                )
            stored[name] = dict(entry)
            continue
        if old["sha256"] == entry["sha256"]:
            continue
        added: list[str] = []
        differences = record_differences(old["record"], entry["record"], added=added)
        if differences:
            shown = "; ".join(differences[:8]) + (" ..." if len(differences) > 8 else "")
            raise AnotherConfigError(
                f"{run_dir}: policy {name!r} is built otherwise than the run's records of it "
                f"({shown}); run it under another name or in another run directory, or, "
                "where the change leaves its results as they were (a replay of logged rounds, "
                f"`rgbgrasp-decisions verify`), delete its entry from {path} to record "
                "this build"
            )
        if added:  # else only settings removed at what the code now always does
            warnings.append(
                f"policy {name!r} has settings its record in {path} lacks, added to the code "
                f"since ({'; '.join(added)}); taking them as their defaults were"
            )
        stored[name] = dict(entry)
    path.write_text(json.dumps(stored, indent=2, sort_keys=True) + "\n")
    return warnings


def recover_run_dir(run_dir: Path) -> list[dict]:
    """Make the logs consistent after an interruption; returns the committed round lines.

    Keeps the first rounds.jsonl line of each round and the attempt lines of committed rounds
    only (those of a round that was cut off are dropped: the round is rerun from its start).
    """
    rounds, committed = [], set()
    for r in read_jsonl(run_dir / "rounds.jsonl"):
        if round_key(r) not in committed:
            committed.add(round_key(r))
            rounds.append(r)
    attempts = [a for a in read_jsonl(run_dir / "attempts.jsonl") if round_key(a) in committed]
    rewrite_jsonl(run_dir / "rounds.jsonl", rounds)
    rewrite_jsonl(run_dir / "attempts.jsonl", attempts)
    return rounds


class RunLog:
    """Appends log lines as they arrive; a round's line is flushed to disk before it counts."""

    def __init__(self, run_dir: Path) -> None:
        self.attempts = open(run_dir / "attempts.jsonl", "a")
        self.rounds = open(run_dir / "rounds.jsonl", "a")

    def attempt(self, line: dict) -> None:
        self.attempts.write(json.dumps(line) + "\n")
        self.attempts.flush()

    def commit(self, line: dict) -> None:
        # The round's attempts reach the disk before the line that commits them.
        os.fsync(self.attempts.fileno())
        self.rounds.write(json.dumps(line) + "\n")
        self.rounds.flush()
        os.fsync(self.rounds.fileno())

    def close(self) -> None:
        self.attempts.close()
        self.rounds.close()
