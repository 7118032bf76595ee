"""The run directory: its config, its crash-safe logs, and recovery after an interruption.

Each session that opens it (a start, every resume) appends what shaped its results to
`sessions.jsonl` (`session_record`: the package versions, the OpenGL backend, the machine), so
that a rerun that does not match can be traced to its install. A round counts only once its
line is in `rounds.jsonl`; its attempt lines reach the disk
before that line. After a crash, `recover_run_dir` keeps the committed rounds and drops the
attempt lines of a round that was cut off (it is rerun from its start), so a resumed run loses
and repeats nothing.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import sys
from importlib import metadata
from pathlib import Path

from rgbgrasp_env.protocol.config import ProtocolConfig, config_to_json, same_config
from rgbgrasp_env.protocol.records import machine_description, read_jsonl, rewrite_jsonl, round_key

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
    consistent (`recover_run_dir`) and return the committed round lines."""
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
