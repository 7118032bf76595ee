"""The clutter-removal evaluation protocol: any policy, N seeded rounds per cell, a run directory
that survives crashes, and the statistics, replays and diagnoses read from it.

It ships with the environment, which owns the task, its ground truth and its judgement (as
VGN's experiment loop sits with its simulation), and imports no agent code: a policy is any
object with `reset()` and `act(obs, info) -> action` (`rgbgrasp_task.policy`), handed over as a
`PolicySpec` that names its factory, so worker processes and Ray actors rebuild it.

Evaluating a policy::

    from pathlib import Path
    from rgbgrasp_env.protocol import ProtocolConfig, method_spec, run_benchmark, user_policy_spec

    config = ProtocolConfig(
        policies=(
            method_spec("rgbd-fused"),                        # the built-in agent's method
            user_policy_spec("mypolicies:make", name="mine"),  # make(workspace, **options)
        ),
        scenes=("pile",), materials=("mixed",), rounds=10,
    )
    errors = run_benchmark(config, Path("runs/mine"), workers=2)   # again: resumes

One round, with any policy and an observer (`round_loop.Observer`: `before_step(obs, info,
decision)`, `after_step(obs, reward, terminated, truncated, info)`, `on_step(index, step)`; a
hook returning True stops the round)::

    from rgbgrasp_env.protocol import make_env, play_round
    env = make_env(config, "pile", "mixed", "approach")
    result = play_round(env, policy, seed=3, observer=None, rmse_stride=2)
    result.steps[0].decision.action, result.end, result.removed

Modules, one concern each:
- `config`: `PolicySpec` (name, factory "module:attr", options, labels), `method_spec` (the
  built-in agent's named methods, `rgbgrasp_agent.policy:method_policy`), `user_policy_spec`,
  `ProtocolConfig` (policies x scenes x materials x trajectories, rounds, seed, ...; user
  trajectory files by label), `load_config` (also the config.json of runs logged before
  policies were specs);
- `round_loop`: `play_round`, the project's one round loop, and its `Step` / `RoundResult`;
- `runner`: `make_env` (a cell's environment) and `RoundRunner` (a config's environments and
  policies, built once per process; `run(key, emit)` -> the round's lines);
- `records`: the attempt and round lines, `round_key`, `load_runs`, `load_round`;
- `run_dir`: config.json, the crash-safe logs (`RunLog`) and `recover_run_dir`;
- `executors`: `run_tasks` in this process, in spawned processes, or on Ray actors;
- `progress`: the tqdm bar and the line per finished round;
- `benchmark`: `run_benchmark(config, run_dir, workers, max_rounds, backend, report)`, and
  `check_run`, which refuses a bad config or option before anything runs;
- `compare`: whether a rerun made a reference run's records (`compare_runs`, `compare_rounds`);
- `statistics`: SR / DR with 95 % intervals inside [0, 1] (`summarize`), paired differences
  on the same scenes (`paired_comparisons`), how decisions ended (`outcomes`);
- `replay`: `replay_round` (the logged actions through `play_round`, each step checked against
  its line), `replay_to` (the state before a logged decision);
- `diagnosis`: logged grasps against the true surfaces (`diagnose_runs`, `summarize_diagnoses`);
- `decision_states`: frozen states of logged rounds (`DecisionState`: seed and object poses),
  a pool drawn alike from several methods' rounds (`build_pool`), and one decision on a
  restored state (`play_state`), what `benchmarks.decision_benchmark` is made of.

The run directory holds `config.json`; `attempts.jsonl`, one line per decision, written as it
happens; `rounds.jsonl`, one line per finished round. A round counts only once its line is
written: on resume, committed rounds are skipped and the attempt lines of uncommitted ones are
dropped, so nothing is lost or counted twice. Round r of every cell uses scene seed
`seed + r`, and the environment always simulates the depth sensor (it draws from the
environment's random stream), so every policy sees the same scenes. A policy sees only the
observation; the protocol alone reads `info` (ground truth) for the depth RMSE, and hands it
only to a policy whose `uses_ground_truth` is True (the `gt-depth` oracle). Tables and plots
are the reader's (`benchmarks.clutter_removal_report`); `run_benchmark(report=...)` writes them
into the run directory.
"""

from rgbgrasp_env.protocol.benchmark import check_run, rounds_to_run, run_benchmark
from rgbgrasp_env.protocol.config import (
    METHOD_POLICY_FACTORY,
    PolicySpec,
    ProtocolConfig,
    config_from_json,
    config_to_json,
    load_config,
    method_spec,
    trajectory_file_entry,
    user_policy_spec,
)
from rgbgrasp_env.protocol.executors import BACKENDS, run_tasks
from rgbgrasp_env.protocol.records import (
    TIMING_KEYS,
    MissingRoundError,
    RoundKey,
    load_round,
    load_runs,
    read_jsonl,
    round_key,
)
from rgbgrasp_env.protocol.replay import LoggedPolicy, Replay, replay_round, replay_to
from rgbgrasp_env.protocol.round_loop import Observer, RoundResult, Step, play_round
from rgbgrasp_env.protocol.runner import RoundRunner, make_env

__all__ = [
    "BACKENDS",
    "METHOD_POLICY_FACTORY",
    "TIMING_KEYS",
    "LoggedPolicy",
    "MissingRoundError",
    "Observer",
    "PolicySpec",
    "ProtocolConfig",
    "Replay",
    "RoundKey",
    "RoundResult",
    "RoundRunner",
    "Step",
    "check_run",
    "config_from_json",
    "config_to_json",
    "load_config",
    "load_round",
    "load_runs",
    "make_env",
    "method_spec",
    "play_round",
    "read_jsonl",
    "replay_round",
    "replay_to",
    "round_key",
    "rounds_to_run",
    "run_benchmark",
    "run_tasks",
    "trajectory_file_entry",
    "user_policy_spec",
]
