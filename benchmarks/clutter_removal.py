"""The clutter-removal benchmark: N rounds per (method x scene x materials x trajectory), with the
same seeded scenes for every method, logged to a run directory that survives crashes.

    python -m benchmarks.clutter_removal --methods rgbgrasp rgbd-single rgbd-fused gt-depth \\
        --scenes pile packed --materials diffuse mixed --rounds 20 --workers 2
    python -m benchmarks.clutter_removal --resume runs/clutter_removal/<run>   # after a crash
    python -m benchmarks.clutter_removal_report runs/clutter_removal/<run>     # tables only
    RAY_ADDRESS=<head>:6379 python -m benchmarks.clutter_removal --backend ray --workers 0 ...

The run directory holds:
- `config.json`: the exact configuration (`BenchmarkConfig`);
- `attempts.jsonl`: one line per decision of the agent, written as it happens: method, scene,
  materials, trajectory, round index and seed, attempt index, TCP pose (xyz m + quaternion wxyz,
  world), width (m), score, cloud size, outcome ("success" | "failure" | "no_grasp"), failure
  reason, depth RMSE of the reconstruction (m) and seconds per stage (`timing`);
- `rounds.jsonl`: one line per finished round (objects placed and removed, attempts, successes,
  how it ended, seconds, the machine that ran it). A round counts only once its line is
  written: on `--resume`, committed rounds are skipped and the attempt lines of uncommitted ones
  are dropped, so nothing is lost or counted twice;
- `summary.{json,md}`, `summary_outcomes.*`, `summary_paired.*`, `summary_*.png`: the tables
  and plots of `benchmarks.clutter_removal_report.write_report`.

Round r of every cell uses scene seed `seed + r`; the environment always simulates the depth
sensor (it draws from the environment's random stream), so every method sees the same scenes.
The agent sees only the observation; the benchmark alone reads `info` (ground truth) for the
depth RMSE and hands it to the agent only for the `gt-depth` oracle.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing as mp
import os
import queue
import signal
import sys
import time
import traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.clutter_removal_report import RoundKey, read_jsonl, round_key
from benchmarks.results_file import machine_description

RUNS_DIR = Path(__file__).resolve().parent.parent / "runs" / "clutter_removal"
TIMING_KEYS = ("timing", "wall_s", "machine")
"""Fields of the logs that vary from run to run (times, and the machine that measured them);
everything else is reproducible."""


@dataclass(frozen=True)
class BenchmarkConfig:
    """Everything that decides a benchmark's records (the worker count does not)."""

    methods: tuple[str, ...] = ("rgbgrasp", "rgbd-single", "rgbd-fused", "gt-depth")
    """Methods of `rgbgrasp_agent.policy.METHODS`: rgbgrasp, rgbgrasp-no-rank, instant-ngp (the
    NeRF ones, trained on every observation), rgbd-single, rgbd-fused, gt-depth (the oracle)."""
    scenes: tuple[str, ...] = ("pile", "packed")
    """Scene types: pile | packed."""
    materials: tuple[str, ...] = ("diffuse", "mixed")
    """Material modes: diffuse | specular | transparent | mixed."""
    trajectories: tuple[str, ...] = ("approach",)
    """Camera trajectories: approach | circular-90 | circular-180 | circular-270 | circular-360."""
    rounds: int = 20
    """Clutter-removal rounds per cell."""
    seed: int = 0
    """Scene seed of round 0; round r uses seed + r in every cell."""
    num_objects: int = 5
    """Objects per scene."""
    num_views: int = 12
    """Views per trajectory."""
    image_size: tuple[int, int] = (240, 320)
    """(height, width) of the views, pixels."""
    robot: str = "panda"
    """panda (the full arm, IK) | flying (a free hand, as VGN simulates)."""
    object_set: str = "test"
    """train | test (procedural split) or a folder of meshes."""
    nerf_steps: int | None = None
    """Training steps per NeRF reconstruction (None: the preset's)."""
    nerf_warm_start_steps: int | None = None
    """None: every NeRF reconstruction from scratch (the paper). An int: the attempts after the
    first of a round warm-start from the round's previous NeRF and train this many steps
    (`benchmarks/nerf_warm_start.py` measures what it costs in depth RMSE)."""
    rmse_stride: int = 2
    """Depth RMSE over every rmse_stride-th pixel of each view (all methods alike)."""

    def cells(self) -> list[tuple[str, str, str, str]]:
        """(method, scene, materials, trajectory) of every cell, in run order."""
        return [
            (m, s, mat, t)
            for s in self.scenes
            for mat in self.materials
            for t in self.trajectories
            for m in self.methods
        ]


# -- one round ----------------------------------------------------------------------------------


def make_env(
    config: BenchmarkConfig,
    scene: str,
    materials: str,
    trajectory: str,
    render_mode: str | None = None,
):
    """The environment of one cell, as the benchmark builds it (sensor depth on, for the RGB-D
    methods); `render_mode="rgb_array"` adds the overview camera and changes nothing else."""
    import gymnasium as gym

    import rgbgrasp_env  # noqa: F401  (registers the environments)

    return gym.make(
        "RGBGrasp/Packed-v0" if scene == "packed" else "RGBGrasp/Pile-v0",
        num_objects=config.num_objects,
        materials=materials,
        trajectory=trajectory,
        num_views=config.num_views,
        image_size=tuple(config.image_size),
        robot=config.robot,
        sensor_depth=True,
        object_set=config.object_set,
        render_mode=render_mode,
    )


class RoundRunner:
    """Builds environments and agents on first use and runs rounds with them (one per process)."""

    def __init__(self, config: BenchmarkConfig) -> None:
        self.config = config
        self._envs: dict[tuple[str, str, str], Any] = {}
        self._agents: dict[str, Any] = {}
        self._detector = None

    def _env(self, scene: str, materials: str, trajectory: str):
        key = (scene, materials, trajectory)
        if key not in self._envs:
            self._envs[key] = make_env(self.config, scene, materials, trajectory)
        return self._envs[key]

    def _agent(self, method: str, workspace: Any):
        if method not in self._agents:
            from rgbgrasp_agent.grasping import SIMULATED_PANDA_HAND, make_detector
            from rgbgrasp_agent.policy import METHODS, make_agent

            if self._detector is None:
                self._detector = make_detector("antipodal", hand=SIMULATED_PANDA_HAND)
            options = {}
            if METHODS[method].reconstructor == "nerf":
                if self.config.nerf_steps is not None:
                    options["steps"] = self.config.nerf_steps
                if self.config.nerf_warm_start_steps is not None:
                    options["warm_start_steps"] = self.config.nerf_warm_start_steps
            self._agents[method] = make_agent(
                method, workspace, detector=self._detector, reconstructor_options=options
            )
        return self._agents[method]

    def run(self, key: RoundKey, emit: Callable[[str, dict], None]) -> dict:
        """Run one round, calling `emit("attempt", line)` after every step; returns its line."""
        from rgbgrasp_agent.reconstruction import reconstruction_depth_rmse

        method, scene, materials, trajectory, index = key
        seed = self.config.seed + index
        env = self._env(scene, materials, trajectory)
        workspace = env.unwrapped.workspace
        agent = self._agent(method, workspace)
        labels = dict(
            method=method, scene=scene, materials=materials, trajectory=trajectory, round=index
        )
        start = time.perf_counter()
        obs, info = env.reset(seed=seed)
        agent.reset()
        objects = int(info["objects_at_start"])
        attempt, rmses = 0, []
        end, step_info = "failures", info
        while True:
            plan = agent.plan(obs, info if agent.uses_ground_truth else None)
            rmse = reconstruction_depth_rmse(
                plan.reconstruction,
                info["gt_depth"],
                obs["cam2world_cv"],
                obs["intrinsic_cv"],
                workspace,
                self.config.rmse_stride,
            )
            if rmse is not None:
                rmses.append(rmse)
            obs, reward, terminated, truncated, step_info = env.step(plan.action)
            grasp = plan.grasp
            line = {
                **labels,
                "seed": seed,
                "attempt": attempt,
                "grasp_pose": None if grasp is None else np.round(grasp.pose7(), 6).tolist(),
                "width": None if grasp is None else round(grasp.width, 6),
                "score": None if grasp is None else round(grasp.score, 6),
                "num_points": plan.num_points,
                "num_grasps": plan.num_grasps,
                "outcome": step_info["outcome"],
                "failure_reason": plan.no_grasp_reason or step_info.get("failure_reason", ""),
                "grasped_object": step_info.get("grasped_object"),
                "depth_rmse_m": None if rmse is None else round(rmse, 6),
                "timing": {**plan.timing, **step_info.get("timing", {})},
            }
            emit("attempt", line)
            if grasp is None:
                end = "no_grasp"
                break
            attempt += 1
            if terminated or truncated:
                end = "cleared" if step_info["objects_remaining"] == 0 else "failures"
                break
            info = step_info
        return {
            **labels,
            "seed": seed,
            "objects": objects,
            "removed": int(step_info["objects_removed"]),
            "attempts": int(step_info["attempts"]),
            "successes": int(step_info["successes"]),
            "end": end,
            "depth_rmse_m": round(float(np.mean(rmses)), 6) if rmses else None,
            "wall_s": round(time.perf_counter() - start, 3),
            "machine": machine_description(),
        }

    def close(self) -> None:
        for env in self._envs.values():
            env.close()


# -- the run directory --------------------------------------------------------------------------


def rewrite_jsonl(path: Path, records: Iterable[dict]) -> None:
    """Replace a JSON-lines file, atomically, by `records` (a line each)."""
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w") as f:
        for r in records:
            f.write(json.dumps(r) + "\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def recover_run_dir(run_dir: Path) -> set[RoundKey]:
    """Make the logs consistent after an interruption; returns the committed rounds.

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
    return committed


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


# -- scheduling ---------------------------------------------------------------------------------


def _share_cores(threads: int) -> None:
    """Give this process `threads` torch threads: workers that each took every core (torch's
    default) would oversubscribe the machine with the NeRF's OpenMP threads."""
    import torch

    torch.set_num_threads(max(1, threads))


def _worker(config: BenchmarkConfig, tasks: Any, events: Any, threads: int) -> None:
    """Worker process: run the rounds it is given, send every line to the parent."""
    _share_cores(threads)
    runner = RoundRunner(config)
    try:
        while (key := tasks.get()) is not None:
            try:
                line = runner.run(key, lambda kind, rec: events.put((kind, rec)))
                events.put(("round", line))
            except Exception:
                events.put(("error", {"key": list(key), "traceback": traceback.format_exc()}))
    finally:
        runner.close()
        events.put(("exit", {}))


class Progress:
    """Prints rounds done, running SR/DR over this session's rounds, and time left.

    `parallel` is how many rounds run at once. When one finishes, the others are on average
    half-way through theirs; the time-left estimate counts that work, so it is not twice too
    high early in a run with two workers.
    """

    def __init__(self, total: int, done_before: int, parallel: int = 1) -> None:
        self.total, self.done_before, self.parallel = total, done_before, max(parallel, 1)
        self.done = 0
        self.successes = self.attempts = self.removed = self.objects = 0
        self.start = time.perf_counter()

    def seconds_left(self, elapsed: float) -> float:
        """Estimated seconds until all `total` rounds are done, after `elapsed` seconds."""
        in_flight = min(self.parallel - 1, self.total - self.done)
        work = self.done + 0.5 * in_flight
        return (self.total - work) * elapsed / work

    def round(self, line: dict) -> None:
        self.done += 1
        self.successes += line["successes"]
        self.attempts += line["attempts"]
        self.removed += line["removed"]
        self.objects += line["objects"]
        elapsed = time.perf_counter() - self.start
        sr = self.successes / max(self.attempts, 1)
        dr = self.removed / max(self.objects, 1)
        print(
            f"[{self.done_before + self.done}/{self.done_before + self.total}] "
            f"{line['method']} {line['scene']} {line['materials']} {line['trajectory']} "
            f"seed {line['seed']}: {line['successes']}/{line['attempts']} grasps, "
            f"{line['removed']}/{line['objects']} removed ({line['end']}) | running SR "
            f"{sr:.0%} DR {dr:.0%} | {elapsed:.0f} s, ~{self.seconds_left(elapsed):.0f} s left",
            flush=True,
        )


BACKENDS = ("local", "ray")


def run_benchmark(
    config: BenchmarkConfig,
    run_dir: Path,
    workers: int = 1,
    max_rounds: int | None = None,
    backend: str = "local",
) -> int:
    """Run (or continue) the benchmark in `run_dir`; returns the number of rounds that failed
    with an error. `max_rounds` stops after that many new rounds (chunked runs, tests).

    `backend="local"` runs rounds in this process (`workers` 1) or in `workers` spawned
    processes; `backend="ray"` runs them as Ray actor tasks on the cluster that `ray.init()`
    finds (the usual `RAY_ADDRESS` setting, else a local instance), `workers` actors at a time
    (0: one per CPU of the cluster). Either way only this process writes the run directory.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}: use one of {BACKENDS}")
    run_dir.mkdir(parents=True, exist_ok=True)
    config_path = run_dir / "config.json"
    if config_path.exists():
        stored = json.loads(config_path.read_text())
        if stored != _config_json(config):
            raise ValueError(f"{run_dir} holds a run of another config; resume with its own")
    else:
        config_path.write_text(json.dumps(_config_json(config), indent=2) + "\n")
    committed = recover_run_dir(run_dir)
    # Round-major: a run stopped part-way has about as many rounds in every cell, so its
    # partial tables compare methods on the same scenes.
    todo = [
        (*cell, r)
        for r in range(config.rounds)
        for cell in config.cells()
        if (*cell, r) not in committed
    ]
    if max_rounds is not None:
        todo = todo[:max_rounds]
    print(f"{run_dir}: {len(committed)} rounds done, {len(todo)} to run", flush=True)
    log, progress, errors = RunLog(run_dir), Progress(len(todo), len(committed), workers), 0

    def handle(kind: str, record: dict) -> None:
        nonlocal errors
        if kind == "attempt":
            log.attempt(record)
        elif kind == "round":
            log.commit(record)
            progress.round(record)
        elif kind == "error":
            errors += 1
            print(f"round {record['key']} failed:\n{record['traceback']}", file=sys.stderr)

    try:
        if not todo:
            pass  # a finished run resumed: nothing to start, the summary is rewritten below
        elif backend == "ray":
            errors += _run_ray(config, todo, workers, handle)
        elif workers <= 1:
            runner = RoundRunner(config)
            try:
                for key in todo:
                    try:
                        handle("round", runner.run(key, handle))
                    except Exception:
                        handle("error", {"key": list(key), "traceback": traceback.format_exc()})
            finally:
                runner.close()
        else:
            errors += _run_parallel(config, todo, workers, handle)
    except KeyboardInterrupt:
        log.close()
        write_summary(run_dir)  # the table of the rounds committed before the stop
        print(f"\ninterrupted; continue with --resume {run_dir}", file=sys.stderr)
        raise
    finally:
        log.close()
    write_summary(run_dir)
    return errors


def _run_parallel(
    config: BenchmarkConfig, todo: list, workers: int, handle: Callable[[str, dict], None]
) -> int:
    # spawn, not fork: MuJoCo's EGL contexts and torch's threads do not survive a fork.
    ctx = mp.get_context("spawn")
    tasks, events = ctx.Queue(), ctx.Queue()
    for key in todo:
        tasks.put(key)
    count = min(workers, len(todo))
    for _ in range(count):
        tasks.put(None)
    threads = (os.cpu_count() or 1) // count
    procs = [
        ctx.Process(target=_worker, args=(config, tasks, events, threads)) for _ in range(count)
    ]
    for p in procs:
        p.start()
    running = count
    try:
        while running:
            try:
                kind, record = events.get(timeout=5.0)
            except queue.Empty:
                if not any(p.is_alive() for p in procs):
                    break
                continue
            if kind == "exit":
                running -= 1
            else:
                handle(kind, record)
    finally:
        for p in procs:
            if p.is_alive():
                p.terminate()
            p.join()
    return 0


class _RoundActor:
    """A Ray actor: one `RoundRunner`, so environments and agents are built once per actor."""

    def __init__(self, config: BenchmarkConfig) -> None:
        _share_cores(1)  # the actor holds one of the cluster's CPUs
        self.runner = RoundRunner(config)

    def run(self, key: RoundKey) -> dict:
        attempts: list[dict] = []
        try:
            line = self.runner.run(key, lambda kind, rec: attempts.append(rec))
            return {"attempts": attempts, "round": line}
        except Exception:
            return {"error": {"key": list(key), "traceback": traceback.format_exc()}}


def _run_ray(
    config: BenchmarkConfig, todo: list, workers: int, handle: Callable[[str, dict], None]
) -> int:
    import ray
    from ray.util import ActorPool

    if not todo:
        return 0
    if not ray.is_initialized():
        ray.init(
            runtime_env={"env_vars": {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}},
            log_to_driver=False,
        )
    count = workers if workers > 0 else int(ray.cluster_resources().get("CPU", 1))
    actor_cls = ray.remote(num_cpus=1)(_RoundActor)
    actors = [actor_cls.remote(config) for _ in range(min(count, len(todo)))]
    # A round's attempt lines arrive with its result, so they are written just before the
    # line that commits the round: resume semantics are the same as with local workers.
    for result in ActorPool(actors).map_unordered(lambda a, key: a.run.remote(key), todo):
        if "error" in result:
            handle("error", result["error"])
            continue
        for attempt in result["attempts"]:
            handle("attempt", attempt)
        handle("round", result["round"])
    for actor in actors:
        ray.kill(actor)
    return 0


def _config_json(config: BenchmarkConfig) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(config)))


def load_config(run_dir: Path) -> BenchmarkConfig:
    """The `BenchmarkConfig` stored in a run directory."""
    data = json.loads((run_dir / "config.json").read_text())
    return BenchmarkConfig(
        **{
            k: tuple(v) if isinstance(v, list) else v
            for k, v in data.items()
            if k in {f.name for f in dataclasses.fields(BenchmarkConfig)}
        }
    )


def write_summary(run_dir: Path) -> None:
    """Write the run directory's `summary*` tables and plots (committed rounds only; see
    `benchmarks.clutter_removal_report.write_report`)."""
    from benchmarks.clutter_removal_report import load_runs, write_report

    rounds, attempts = load_runs([run_dir])
    if rounds:
        write_report(rounds, attempts, run_dir, "summary")


# -- command line -------------------------------------------------------------------------------


def _field_docs() -> dict[str, str]:
    """Each config field's docstring (the string literal under it in the class body)."""
    import ast
    import inspect

    body = ast.parse(inspect.getsource(BenchmarkConfig)).body[0].body
    docs = {}
    for node, nxt in zip(body, body[1:], strict=False):
        if isinstance(node, ast.AnnAssign) and isinstance(nxt, ast.Expr):
            if isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str):
                docs[node.target.id] = nxt.value.value
    return docs


def parse_args(argv: list[str] | None = None) -> tuple[BenchmarkConfig | None, argparse.Namespace]:
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    docs = _field_docs()
    for f in dataclasses.fields(BenchmarkConfig):
        flag = "--" + f.name.replace("_", "-")
        if isinstance(f.default, tuple):
            kind = int if f.name == "image_size" else str
            parser.add_argument(flag, nargs="+", type=kind, default=None, help=docs.get(f.name))
        elif f.name in ("nerf_steps", "nerf_warm_start_steps"):
            parser.add_argument(flag, type=int, default=None, help=docs.get(f.name))
        else:
            parser.add_argument(flag, type=type(f.default), default=None, help=docs.get(f.name))
    parser.add_argument(
        "--workers",
        type=int,
        default=1,
        help="parallel worker processes (local) or actors (ray; 0 = one per cluster CPU)",
    )
    parser.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="local processes, or Ray tasks on the cluster ray.init() finds (RAY_ADDRESS)",
    )
    parser.add_argument("--out", type=Path, default=None, help="run directory (default: new)")
    parser.add_argument("--resume", type=Path, default=None, help="continue this run directory")
    parser.add_argument("--max-rounds", type=int, default=None, help="stop after this many")
    args = parser.parse_args(argv)
    given = {
        f.name: getattr(args, f.name)
        for f in dataclasses.fields(BenchmarkConfig)
        if getattr(args, f.name) is not None
    }
    if args.resume is not None:
        if given:
            parser.error(f"--resume takes the run's own config; drop {sorted(given)}")
        return None, args
    given = {k: tuple(v) if isinstance(v, list) else v for k, v in given.items()}
    return BenchmarkConfig(**given), args


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def main(argv: list[str] | None = None) -> None:
    # A job scheduler's stop (SIGTERM) takes the same path as Ctrl-C: the logs are closed on a
    # committed round and the summary of the rounds so far is written.
    signal.signal(signal.SIGTERM, _interrupt)
    config, args = parse_args(argv)
    if config is None:
        run_dir = args.resume
        config = load_config(run_dir)
    else:
        from rgbgrasp_agent.policy import method_unavailable_reason

        for method in config.methods:
            if reason := method_unavailable_reason(method):
                raise SystemExit(reason)
        stamp = time.strftime("%Y%m%d-%H%M%S")
        run_dir = args.out or RUNS_DIR / f"{'+'.join(config.methods)}_{config.robot}_{stamp}"
        if (run_dir / "rounds.jsonl").exists():
            raise SystemExit(f"{run_dir} already holds a run: continue it with --resume {run_dir}")
    try:
        errors = run_benchmark(config, run_dir, args.workers, args.max_rounds, args.backend)
    except KeyboardInterrupt:
        raise SystemExit(130) from None
    summary = run_dir / "summary.md"
    if summary.exists():
        print(summary.read_text())
    if errors:
        raise SystemExit(f"{errors} rounds failed; rerun with --resume {run_dir} to retry them")


if __name__ == "__main__":
    main()
