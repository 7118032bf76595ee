"""Running (or continuing) a config's rounds into a run directory."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rgbgrasp_env.protocol.config import ProtocolConfig, check_whole_number
from rgbgrasp_env.protocol.executors import check_workers, run_tasks
from rgbgrasp_env.protocol.progress import Progress
from rgbgrasp_env.protocol.records import RoundKey, round_key
from rgbgrasp_env.protocol.run_dir import (
    RunLog,
    check_policy_records,
    open_run_dir,
    policy_records,
)
from rgbgrasp_env.protocol.runner import RoundWorker


def rounds_to_run(config: ProtocolConfig, committed: set[RoundKey]) -> list[RoundKey]:
    """The config's rounds not yet committed, round-major: a run stopped part-way has about as
    many rounds in every cell, so its partial tables compare policies on the same scenes."""
    return [
        (*cell, r)
        for r in range(config.rounds)
        for cell in config.cells()
        if (*cell, r) not in committed
    ]


def check_run(
    config: ProtocolConfig, workers: int = 1, max_rounds: int | None = None, backend: str = "local"
) -> None:
    """What `run_benchmark` checks before it writes or runs anything, and a command line before
    it builds anything: a policy to run, every cell's environment arguments
    (`ProtocolConfig.check`), `workers` and `backend` (`executors.check_workers`) and
    `max_rounds` (None or a whole number >= 0). ValueError (FileNotFoundError for a missing
    mesh folder) with a one-line message naming the bad value."""
    if not config.policies:
        raise ValueError("the config names no policy")
    check_workers(workers, backend)
    if max_rounds is not None:
        check_whole_number("max_rounds", max_rounds, 0)
    config.check()


def run_benchmark(
    config: ProtocolConfig,
    run_dir: Path,
    workers: int = 1,
    max_rounds: int | None = None,
    backend: str = "local",
    report: Callable[[Path], Any] | None = None,
) -> int:
    """Run (or continue) the config's rounds in `run_dir`; returns the number of rounds that
    failed with an error (they are not committed: `--resume` retries them).

    `max_rounds` stops after that many new rounds (chunked runs, tests). `backend` and
    `workers` choose where rounds run (`executors.run_tasks`); only this process writes the run
    directory. `report(run_dir)`, when given, writes the run's tables at the end, and also when
    a KeyboardInterrupt (Ctrl-C, or SIGTERM turned into one) stops the run, from the rounds
    committed before the stop; the interrupt is then raised again.

    Before anything is written, `check_run` refuses a bad config or option (ValueError or
    FileNotFoundError naming the value). The policies with rounds to run are built here once
    and their records checked against the run's (`run_dir.check_policy_records`):
    AnotherConfigError when one is built otherwise than the rounds it already has (a changed
    default), before any round runs.
    """
    check_run(config, workers, max_rounds, backend)
    run_dir = Path(run_dir)
    committed = open_run_dir(config, run_dir)
    todo = rounds_to_run(config, {round_key(r) for r in committed})
    if max_rounds is not None:
        todo = todo[:max_rounds]
    running = [spec for spec in config.policies if spec.name in {key[0] for key in todo}]
    records = policy_records(running, config.fingers)
    held = {r["method"] for r in committed}
    for warning in check_policy_records(run_dir, records, held):
        print(warning, file=sys.stderr, flush=True)
    print(f"{run_dir}: {len(committed)} rounds done, {len(todo)} to run", flush=True)
    log = RunLog(run_dir)
    progress = Progress(
        len(todo), len(committed), workers, committed, methods=[key[0] for key in todo]
    )
    handler = _Handler(log, progress)
    try:
        run_tasks(RoundWorker(config), todo, handler, workers=workers, backend=backend)
    except KeyboardInterrupt:
        handler.progress.close()
        log.close()
        if report is not None:
            report(run_dir)
        print(f"\ninterrupted; continue with --resume {run_dir}", file=sys.stderr)
        raise
    finally:
        handler.progress.close()
        log.close()
    if report is not None:
        report(run_dir)
    return handler.errors


class _Handler:
    """Writes what the workers send: attempt lines as they come, a round's line to commit it."""

    def __init__(self, log: RunLog, progress: Progress) -> None:
        self.log, self.progress, self.errors = log, progress, 0

    def on_event(self, kind: str, payload: dict) -> None:
        if kind == "attempt":
            self.log.attempt(payload)
            self.progress.attempt(payload)

    def on_done(self, key: RoundKey, line: dict) -> None:
        self.log.commit(line)
        self.progress.round(line)

    def on_error(self, key: RoundKey, traceback: str) -> None:
        self.errors += 1
        print(f"round {list(key)} failed:\n{traceback}", file=sys.stderr)
