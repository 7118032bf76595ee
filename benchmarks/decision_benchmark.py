"""The decision-level benchmark: every policy decides once on each of a frozen pool of states
taken from logged clutter-removal rounds, and its grasp is executed from that very state.

    python -m benchmarks.decision_benchmark --build-states          # the pool (committed)
    python -m benchmarks.decision_benchmark --methods gt-depth rgbd-fused
    python -m benchmarks.decision_benchmark --methods rgbgrasp --resume --threads 2
    python -m benchmarks.decision_benchmark --methods rgbd-fused --detector vgn  # a variant
    python -m benchmarks.decision_benchmark --report-only           # tables from the run dir
    python -m benchmarks.decision_benchmark --verify rgbgrasp gt-depth  # logged = made again?

A full clutter-removal table costs many hours on a CPU; this one costs one decision per state
(seconds for the depth methods, about 20 s for a NeRF one). The pool
(`benchmarks/decision_states.jsonl`, `rgbgrasp_env.protocol.decision_states`) holds, per cell
(pile / packed x diffuse / mixed, the approach trajectory, 5 objects), the same number of first
and of later decisions from the logged rounds of each source method (gt-depth, rgbd-fused and
rgbgrasp alike: a common pool, so no method is judged only on the states its own mistakes
made), as seeds and object poses: a state is restored by building its seeded scene and moving
the objects (`env.reset(options=...)`), so it stays valid when the robot or its hand changes.

Each (variant, state) decision is one line of `<--out>/decisions.jsonl`, written as it finishes:
its grasp, outcome, failure reason, the failure kind against the true surfaces
(`rgbgrasp_env.protocol.diagnosis`), depth RMSE, seconds per stage, torch threads and machine.
`--resume` skips the pairs already there (a line torn by a crash is dropped and redone); a run
that would decide again on a pair it holds is refused without it. The policy options are the
clutter benchmark's (`benchmarks.policy_args`: `--methods`, `--policy`, `--detector`,
`--reconstructor`, their options, `--policy-config`; a method with replaced parts is the
variant `<method>+<part>`). At the end, and with `--report-only`, the tables of every variant in
the run directory go to `<--results>/decision_benchmark.{json,md}` (one row per variant and
cell, and over all cells) and `decision_benchmark_paired.{json,md}` (each variant against
gt-depth and against rgbd-fused on the states both decided), and
`decision_benchmark_fits.{json,md}`: the variants that are draws of one configuration (another
trainer seed, another machine's fits) pooled over their fits (`benchmarks.decision_draws`),
since one fit's luck moves a NeRF agent's success as much as any lever does.

`policies.json` records what each variant's policy was built of, defaults included
(`rgbgrasp_task.config_record`); a resume with a variant built otherwise (a changed default,
retrained weights) is refused, naming what changed. `--verify VARIANT...` decides again, from
each variant's spec in `variants.json`, a spread of the decisions the run holds of it
(`--verify-count`) and compares them with the logged lines (grasp, outcome, failure kind, depth
RMSE): a refactor that must not change results, or regenerated fit caches, are checked this
way; it writes nothing to the run directory and exits 1 when a decision differs.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import sys
import time
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from benchmarks import decision_draws
from benchmarks.policy_args import add_policy_arguments, build_policies, check_policies_build
from benchmarks.results_file import RESULTS_DIR, write_results
from rgbgrasp_env.clutter_removal_env import TrajectoryUnreachableError
from rgbgrasp_env.protocol import PolicySpec, ProtocolConfig, RoundRunner, read_jsonl
from rgbgrasp_env.protocol.config import (
    METHOD_POLICY_FACTORY,
    check_whole_number,
    config_from_json,
    config_to_json,
    field_docs,
)
from rgbgrasp_env.protocol.decision_states import (
    ALL,
    DecisionState,
    build_pool,
    in_cell,
    play_state,
    read_states,
    write_states,
)
from rgbgrasp_env.protocol.diagnosis import KINDS
from rgbgrasp_env.protocol.executors import check_workers, run_tasks, share_cores
from rgbgrasp_env.protocol.progress import duration_text
from rgbgrasp_env.protocol.records import KEY_FIELDS, machine_description, reopen_jsonl
from rgbgrasp_env.protocol.run_dir import (
    AnotherConfigError,
    check_policy_records,
    policy_record_changes,
    policy_records,
    session_record,
    stored_policy_records,
)
from rgbgrasp_env.protocol.statistics import (
    excludes_zero,
    made_reconstruction_seconds,
    paired_proportion_difference,
    proportion_ci95,
    round4,
    round_interval,
)
from rgbgrasp_env.trajectories import load_trajectory_file, trajectory_label

ROOT = Path(__file__).resolve().parent.parent
STATES_FILE = ROOT / "benchmarks" / "decision_states.jsonl"
RUN_DIR = ROOT / "benchmarks" / "results" / "runs" / "decision_benchmark"
SOURCE_RUNS = ("benchmarks/results/runs/approach_rgbd", "benchmarks/results/runs/approach_nerf")
"""The committed logged rounds the pool is built from (relative to the repository root)."""
SOURCE_METHODS = ("gt-depth", "rgbd-fused", "rgbgrasp")
DEFAULT_METHODS = ("gt-depth", "rgbd-fused", "rgbgrasp")
REFERENCES = ("gt-depth-retry", "rgbd-fused-walls-14mm-retry", "gt-depth", "rgbd-fused")
"""The variants every other one is compared with, state by state: the ceiling and fused sensor
depth as they are built now (the detector's thin-wall floor, `AntipodalDetectorConfig.
min_chord_estimated`, and its second try on more contacts, `retry_contacts`), then both as
logged before either existed."""
CHOSEN = "rgbgrasp-fused-walls-14mm-retry"
"""The agent's default configuration: the variant its row marks as `chosen` (trainer seed 0,
the fused MLP kernel, the thin-wall floor, the detector's second try)."""
OBSERVATION_FLAGS = ("num_views", "image_size", "robot", "rmse_stride")
"""`ProtocolConfig` fields that are options here: how a state is observed and measured."""
VIEW_TRAJECTORY_KEY = "view_trajectory"
"""The key of `config.json`'s environment that names the trajectory a run captured every
state's views along instead of the pool's (`--view-trajectory`); absent when it kept the pool's.
A user's poses are named by their label ("user-<hash>") and kept in `VIEW_POSES_FILE`."""
VIEW_POSES_FILE = "view_trajectory.npy"
"""The run directory's own copy of the poses a `.npy` given to `--view-trajectory` held, so the
run does not depend on where that file was."""
CAPTURE_REFUSED_KEY = "capture_refused"
"""The key of a worker's answer for a state whose views the environment refused to capture
along the run's trajectory (`TrajectoryUnreachableError`: out of the robot's reach, or too
near the clutter): no decision is made or written, and a resume meets the same refusal."""
POOL_SCENES, POOL_MATERIALS = ("pile", "packed"), ("diffuse", "mixed")
"""The cells a pool is built of unless `--scenes` / `--materials` say otherwise."""
RESULTS_NAME = "decision_benchmark"
"""The scene and materials of the rows over every cell."""


# -- the run directory --------------------------------------------------------------------------


def run_config(states: Sequence[DecisionState], args: argparse.Namespace) -> ProtocolConfig:
    """The environment settings of the run: the pool's objects, the options' observation."""
    scene_fields = {(s.num_objects, s.object_set) for s in states}
    if len(scene_fields) != 1:
        raise SystemExit(f"the states mix object counts and sets: {sorted(scene_fields)}")
    num_objects, object_set = scene_fields.pop()
    given = {f: getattr(args, f) for f in OBSERVATION_FLAGS if getattr(args, f) is not None}
    if "image_size" in given:
        given["image_size"] = tuple(given["image_size"])
    return ProtocolConfig(num_objects=num_objects, object_set=object_set, **given)


def environment_json(config: ProtocolConfig) -> dict[str, Any]:
    """What of a config decides a state's decisions (not the policies, cells or rounds)."""
    skip = {"policies", "scenes", "materials", "trajectories", "trajectory_files", "rounds", "seed"}
    return {k: v for k, v in config_to_json(config).items() if k not in skip}


def load_run_config(run_dir: Path) -> ProtocolConfig:
    """The environment settings a decision-benchmark run directory decided in (its
    `config.json`, as `open_run_dir` wrote it), to rebuild its environments: no policies."""
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} is not a decision-benchmark run: it has no config.json")
    stored = json.loads(path.read_text())
    if "environment" not in stored:
        raise ValueError(f"{path} is not a decision-benchmark config (no 'environment')")
    environment = dict(stored["environment"])
    label = environment.pop(VIEW_TRAJECTORY_KEY, None)
    poses = Path(run_dir) / VIEW_POSES_FILE
    if label is not None and poses.is_file():
        environment["trajectory_files"] = {label: str(poses.resolve())}
    return config_from_json(environment)


def run_view_trajectory(run_dir: Path) -> str | None:
    """The trajectory `run_dir` captured the states' views along instead of the pool's, or None
    when it kept each state's own (`--view-trajectory`): a registered name, or the label of the
    poses in its `VIEW_POSES_FILE`."""
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        return None
    return json.loads(path.read_text())["environment"].get(VIEW_TRAJECTORY_KEY)


def view_trajectory_config(
    config: ProtocolConfig, spec: str
) -> tuple[ProtocolConfig, str, np.ndarray | None]:
    """`config` able to capture along `--view-trajectory spec`: (the config, the trajectory's
    label, the poses of a `.npy` spec or None for a name). SystemExit naming the problem when
    `spec` is neither a registered name nor a readable trajectory file."""
    poses = None
    try:
        if spec.lower().endswith(".npy"):
            path = Path(spec).expanduser().resolve()
            poses = load_trajectory_file(path)
            label = trajectory_label(poses)
            config = dataclasses.replace(config, trajectory_files={label: str(path)})
        else:
            label = spec
        dataclasses.replace(config, trajectories=(label,))  # the config checks the name
    except (ValueError, OSError) as error:
        raise SystemExit(f"--view-trajectory: {error}") from None
    return config, label, poses


def open_run_dir(
    run_dir: Path,
    config: ProtocolConfig,
    states_file: Path,
    specs: Sequence[PolicySpec],
    view_trajectory: str | None = None,
    view_poses: np.ndarray | None = None,
) -> list[dict]:
    """Create or check `run_dir` (its `config.json`: the environment settings, the label of
    `view_trajectory` and the pool's hash; `variants.json`: each variant's spec;
    `policies.json`: what each variant's policy is built of, defaults included, checked on every
    resume: `run_dir.check_policy_records`) and return its complete decision lines;
    `sessions.jsonl` gets a line per session that decides (`run_dir.session_record`). A user's
    `view_poses` are kept in `VIEW_POSES_FILE`."""
    run_dir.mkdir(parents=True, exist_ok=True)
    environment = environment_json(config)
    if view_trajectory is not None:
        environment[VIEW_TRAJECTORY_KEY] = view_trajectory
    stored = {
        "environment": environment,
        "states_file": _shown_path(states_file),
        "states_sha256": hashlib.sha256(states_file.read_bytes()).hexdigest(),
    }
    path = run_dir / "config.json"
    if path.exists():
        old = json.loads(path.read_text())
        if (
            old["environment"] != stored["environment"]
            or old["states_sha256"] != (stored["states_sha256"])
        ):
            raise SystemExit(
                f"{run_dir} holds decisions on other states or in other settings "
                f"({old['states_file']}, {old['environment']}); use another --out"
            )
    else:
        path.write_text(json.dumps(stored, indent=2) + "\n")
    if view_poses is not None and not (run_dir / VIEW_POSES_FILE).is_file():
        np.save(run_dir / VIEW_POSES_FILE, view_poses)
    variants_path = run_dir / "variants.json"
    variants = json.loads(variants_path.read_text()) if variants_path.exists() else {}
    for spec in specs:
        new = json.loads(json.dumps(dataclasses.asdict(spec)))
        if variants.get(spec.name, new) != new:
            raise SystemExit(
                f"{run_dir} holds a variant {spec.name!r} built otherwise ({variants[spec.name]}); "
                "use another --out"
            )
        variants[spec.name] = new
    log = run_dir / "decisions.jsonl"
    lines = reopen_jsonl(log)
    records = policy_records(specs, config.fingers)
    try:
        warnings = check_policy_records(run_dir, records, {x["variant"] for x in lines})
    except AnotherConfigError as error:
        raise SystemExit(str(error)) from None
    for warning in warnings:
        print(warning, file=sys.stderr, flush=True)
    variants_path.write_text(json.dumps(variants, indent=2) + "\n")
    return lines


def _shown_path(path: Path) -> str:
    resolved = Path(path).resolve()
    return str(resolved.relative_to(ROOT)) if resolved.is_relative_to(ROOT) else str(resolved)


# -- deciding ------------------------------------------------------------------------------------


def base_method(spec: PolicySpec) -> str:
    """The built-in method a variant is made of; a user's policy is its own."""
    return spec.options["method"] if spec.factory == METHOD_POLICY_FACTORY else spec.name


def torch_threads() -> int | None:
    try:
        import torch
    except ImportError:
        return None
    return torch.get_num_threads()


class DecisionWorker:
    """Executor worker: decides (variant, state id) tasks; environments and policies built once
    per process (`RoundRunner`)."""

    def __init__(
        self,
        config: ProtocolConfig,
        states: Sequence[DecisionState],
        threads: int | None,
        view_trajectory: str | None = None,
    ) -> None:
        self.config, self.threads, self.view_trajectory = config, threads, view_trajectory
        self.states = {s.id: s for s in states}
        self.runner: RoundRunner | None = None

    def __call__(self) -> DecisionWorker:
        if self.threads is not None:
            share_cores(self.threads)
        self.runner = RoundRunner(self.config)
        return self

    def run(self, task: tuple[str, str], emit: Any) -> dict:
        name, state_id = task
        state = self.states[state_id]
        env = self.runner.env(
            state.scene, state.materials, self.view_trajectory or state.trajectory
        )
        unwrapped = env.unwrapped
        policy = self.runner.policy(name, unwrapped.workspace, unwrapped.hand)
        start = time.perf_counter()
        try:
            decided = play_state(env, policy, state, rmse_stride=self.config.rmse_stride)
        except TrajectoryUnreachableError as error:  # before the robot moved: no decision
            return {"variant": name, "state": state.id, CAPTURE_REFUSED_KEY: str(error)}
        wall_s = time.perf_counter() - start
        logged = {k: v for k, v in decided.line.items() if k not in (*KEY_FIELDS, "seed")}
        logged.pop("attempt")
        diagnosis = decided.diagnosis
        return {
            "variant": name,
            "method": base_method(self.config.policy(name)),
            "state": state.id,
            "scene": state.scene,
            "materials": state.materials,
            "trajectory": state.trajectory,
            **({"views_along": self.view_trajectory} if self.view_trajectory else {}),
            "seed": state.seed,
            "attempt": state.attempt,
            "source_method": state.source_method,
            **logged,
            "kind": None if diagnosis is None else diagnosis.kind,
            "target_material": None if diagnosis is None else diagnosis.target_material,
            "threads": torch_threads(),
            "wall_s": round(wall_s, 3),
            "machine": machine_description(),
        }

    def close(self) -> None:
        if self.runner is not None:
            self.runner.close()


class DecisionLog:
    """Appends each decision's line as it arrives; a bar and a printed line per decision.

    With `variants` (the variant of each decision to make, in any order) the line ends with
    the time left: each variant's decisions still to make at the mean wall seconds of its
    decisions made so far, over `parallel` workers. A variant with none made yet counts at the
    slowest variant's mean (a guess until its first decision ends: a NeRF variant's take ten
    times a depth variant's).
    """

    def __init__(
        self,
        path: Path,
        total: int,
        done_before: int,
        variants: Sequence[str] | None = None,
        parallel: int = 1,
    ) -> None:
        self.file = open(path, "a")
        self.errors, self.count, self.total = 0, done_before, done_before + total
        self.refused: list[str] = []  # states whose views could not be captured
        self.successes: Counter[str] = Counter()
        self.decided: Counter[str] = Counter()
        self.to_make = Counter(variants) if variants is not None else None
        self.parallel = max(parallel, 1)
        self.wall_s: Counter[str] = Counter()
        self.bar = tqdm(
            total=done_before + total,
            initial=done_before,
            unit="decision",
            dynamic_ncols=True,
            disable=None,
            file=sys.stderr,
        )

    def on_event(self, kind: str, payload: Any) -> None:
        pass

    def on_done(self, task: tuple[str, str], line: dict) -> None:
        name = line["variant"]
        self.count += 1
        if self.to_make is not None:
            self.to_make[name] -= 1
        if CAPTURE_REFUSED_KEY in line:
            self.refused.append(line["state"])
            said = f"no decision, the views cannot be captured: {line[CAPTURE_REFUSED_KEY]}"
        else:
            self.file.write(json.dumps(line) + "\n")
            self.file.flush()
            self.decided[name] += 1
            self.successes[name] += line["outcome"] == "success"
            kind = f" ({line['kind']})" if line["outcome"] == "failure" and line["kind"] else ""
            left = ""
            if self.to_make is not None:
                self.wall_s[name] += line["wall_s"]
                left = f" | ~{duration_text(self.seconds_left())} left"
            said = f"{line['outcome']}{kind}, {line['wall_s']:.1f} s{left}"
        tqdm.write(f"[{self.count}/{self.total}] {name} {line['state']}: {said}", file=sys.stdout)
        self.bar.update(1)
        self.bar.set_postfix_str(
            ", ".join(f"{n} {self.successes[n]}/{d}" for n, d in self.decided.items())
        )

    def seconds_left(self) -> float:
        """Estimated seconds until the decisions of `variants` are made (see the class)."""
        means = {v: self.wall_s[v] / self.decided[v] for v in self.wall_s if self.decided[v]}
        slowest = max(means.values(), default=0.0)
        work = sum(n * means.get(v, slowest) for v, n in self.to_make.items() if n > 0)
        return work / self.parallel

    def on_error(self, task: tuple[str, str], traceback: str) -> None:
        self.errors += 1
        if self.to_make is not None:
            self.to_make[task[0]] -= 1
        tqdm.write(f"{task[0]} on {task[1]} failed:\n{traceback}", file=sys.stderr)

    def close(self) -> None:
        self.bar.close()
        self.file.close()


# -- the tables ------------------------------------------------------------------------------------


def _cells(states: Sequence[DecisionState]) -> list[tuple[str, str]]:
    return list(dict.fromkeys((s.scene, s.materials) for s in states))


def summarize(lines: Sequence[dict], cells: Sequence[tuple[str, str]], chosen: str) -> list[dict]:
    """One row per (variant, cell) and per variant over all cells: states decided, success
    rate with its 95 % Wilson interval (one decision per state, the states independent),
    failures of each kind and "no grasp" decisions (fractions of the states), mean seconds of
    reconstruction (with its cloud; None where every fit was loaded from a fit cache), torch
    threads, mean depth RMSE (m), and the machines the decisions ran on."""
    variants = list(dict.fromkeys(line["variant"] for line in lines))
    rows = []
    for cell in [*cells, (ALL, ALL)]:
        for name in variants:
            mine = [x for x in lines if x["variant"] == name and in_cell(x, cell)]
            if not mine:
                continue
            n = len(mine)
            successes = sum(x["outcome"] == "success" for x in mine)
            row: dict[str, Any] = {
                "method": mine[0]["method"],
                "variant": name,
                "chosen": name == chosen,
                "scene": cell[0],
                "materials": cell[1],
                "states": n,
                "success_rate": round4(successes / n),
                "success_rate_ci95": round_interval(proportion_ci95(successes, n)),
            }
            for kind in KINDS:
                failed = sum(x["outcome"] == "failure" and x["kind"] == kind for x in mine)
                row[f"failed_{kind}"] = round4(failed / n)
            row["no_grasp"] = round4(sum(x["outcome"] == "no_grasp" for x in mine) / n)
            made = made_reconstruction_seconds([x["timing"] for x in mine])
            row["reconstruct_s"] = round(sum(made) / len(made), 3) if made else None
            threads = sorted({x["threads"] for x in mine if x["threads"] is not None})
            row["threads"] = threads[0] if len(threads) == 1 else (threads or None)
            rmses = [x["depth_rmse_m"] for x in mine if x["depth_rmse_m"] is not None]
            row["depth_rmse_m"] = round(sum(rmses) / len(rmses), 6) if rmses else None
            # reconstruct_s compares only within one machine (and one load on it)
            row["machine"] = "; ".join(sorted({x.get("machine", "unknown") for x in mine}))
            rows.append(row)
    return rows


def paired(
    lines: Sequence[dict],
    cells: Sequence[tuple[str, str]],
    chosen: str | None = None,
    same_fits: Mapping[str, str] | None = None,
) -> list[dict]:
    """Per cell and over all cells, each variant against each reference (`REFERENCES`, then
    the `chosen` variant, so every variant tried is set against the agent's default; a
    reference against the ones before it only) on the states both decided: the difference in
    success rate and its 95 % interval (`statistics.paired_proportion_difference`: the pairs'
    correlation counts). A variant in `same_fits` is also set against the variant whose fits
    it reuses (`fit_references`): the only comparison free of the fits' own scatter."""
    variants = list(dict.fromkeys(line["variant"] for line in lines))
    references = tuple(dict.fromkeys([*REFERENCES, *([chosen] if chosen else [])]))
    success = {(x["variant"], x["state"]): x["outcome"] == "success" for x in lines}
    rows = []
    for cell in [*cells, (ALL, ALL)]:
        ids = {
            name: [x["state"] for x in lines if x["variant"] == name and in_cell(x, cell)]
            for name in variants
        }
        pairs = [
            (name, reference)
            for reference in references
            for name in variants
            # not itself, nor the mirror of a row already there
            if name not in references[: references.index(reference) + 1]
        ]
        pairs += [
            (name, reference)
            for name, reference in (same_fits or {}).items()
            if reference not in references and (name, reference) not in pairs
        ]
        for name, reference in pairs:
            common = sorted(set(ids.get(name, [])) & set(ids.get(reference, [])))
            if not common:
                continue
            a = [success[(name, s)] for s in common]
            b = [success[(reference, s)] for s in common]
            diff, interval = paired_proportion_difference(a, b)
            ci = round_interval(interval)
            rows.append(
                {
                    "scene": cell[0],
                    "materials": cell[1],
                    "variant": name,
                    "reference": reference,
                    "states": len(common),
                    "success_rate": round4(sum(a) / len(a)),
                    "reference_success_rate": round4(sum(b) / len(b)),
                    "difference": round4(diff),
                    "difference_ci95": ci,
                    "significant": excludes_zero(ci),
                }
            )
    return rows


def paired_by_cell(rows: Sequence[dict]) -> list[dict]:
    """`paired`'s rows, one per (variant, reference): the states and both success rates over
    all cells, then each cell's difference with its 95 % interval as text, in bold where the
    interval excludes 0; grouped by reference, in `paired`'s order. For the Markdown table."""
    references = list(dict.fromkeys(r["reference"] for r in rows))
    lines: dict[tuple[str, str], dict] = {}
    for r in sorted(rows, key=lambda r: references.index(r["reference"])):  # stable
        lines.setdefault((r["variant"], r["reference"]), {})[(r["scene"], r["materials"])] = r
    out = []
    for (variant, reference), by_cell in lines.items():
        whole = by_cell.get((ALL, ALL), {})
        line = {
            "variant": variant,
            "reference": reference,
            "states": whole.get("states", ""),
            "success_rate": whole.get("success_rate", ""),
            "reference_success_rate": whole.get("reference_success_rate", ""),
        }
        for (scene, materials), r in by_cell.items():
            text = f"{r['difference']:+.2f}"
            if r["difference_ci95"] is not None:
                lo, hi = r["difference_ci95"]
                text += f" [{lo:.2f}, {hi:.2f}]"
            key = "all" if (scene, materials) == (ALL, ALL) else f"{scene} {materials}"
            line[key] = f"**{text}**" if r["significant"] else text
        out.append(line)
    return out


def read_variant_specs(run_dir: Path) -> dict[str, dict]:
    """`run_dir/variants.json`: {variant: its policy spec}; {} where there is none."""
    path = run_dir / "variants.json"
    return json.loads(path.read_text()) if path.exists() else {}


def fit_references(specs: Mapping[str, Mapping], lines: Sequence[dict]) -> dict[str, str]:
    """{variant: the variant whose fits it reuses}: of the variants that load the same fits
    (`decision_draws.shares_fits`: one fit cache, the same options that shape a fit), the one
    that decided first trained them."""
    order = [v for v in dict.fromkeys(x["variant"] for x in lines) if v in specs]
    references = {}
    for i, name in enumerate(order):
        trainer = next(
            (e for e in order[:i] if decision_draws.shares_fits(specs[e], specs[name])), None
        )
        if trainer is not None:
            references[name] = references.get(trainer, trainer)
    return references


def pool_composition(states: Sequence[DecisionState]) -> list[dict]:
    """Per cell: states, and first / later decisions of each source method."""
    rows = []
    for cell in _cells(states):
        mine = [s for s in states if (s.scene, s.materials) == cell]
        row: dict[str, Any] = {"scene": cell[0], "materials": cell[1], "states": len(mine)}
        for method in dict.fromkeys(s.source_method for s in mine):
            of = [s for s in mine if s.source_method == method]
            row[f"{method}_first"] = sum(s.first for s in of)
            row[f"{method}_later"] = sum(not s.first for s in of)
        rows.append(row)
    return rows


NOTES = (
    "One decision per (variant, frozen state) of `benchmarks/decision_states.jsonl`, its grasp "
    "executed from that state (`benchmarks/decision_benchmark.py`). `states`: states decided; "
    "`success_rate`: successful grasps over the states (a 'no grasp' decision is no success), "
    "with its 95 % Wilson interval (`success_rate_ci95`, the states independent); "
    "`failed_<kind>`: failed grasps of each kind against the true surfaces "
    "(`rgbgrasp_env/protocol/diagnosis.py`); `no_grasp`: decisions that found no grasp (the "
    "four fractions sum to 1); `reconstruct_s`: mean seconds of the reconstruction and its "
    "cloud; `threads`: torch threads; `depth_rmse_m`: mean depth RMSE of the estimate against "
    "the true depth of the views (m). `chosen` marks the agent's default configuration. Rows "
    "with scene and materials 'all' pool every cell."
)
PAIRED_NOTES = (
    f"Each variant against the references ({', '.join(REFERENCES)}: the ceiling and fused "
    "sensor depth as the detector is built now, then as first logged) and against the chosen "
    "variant (the agent's default), and a "
    "variant that loads another's NeRF fits (a shared `fit_cache` and the same options that "
    "shape a fit) against that one too, on the states both decided: "
    "`difference` = success_rate - reference_success_rate, with its 95 % interval (MOVER with "
    "the pairs' correlation, `statistics.paired_proportion_difference`); `significant` when "
    "the interval excludes 0."
)


PAIRED_TABLE_NOTES = (
    " Here one line per variant and reference: `states` and the two success rates over all "
    "cells, then per cell `difference [95 % interval]`, in bold when significant; the JSON "
    "holds one row per cell with every figure."
)


def observation_arguments(run_dir: Path) -> list[str]:
    """The command-line flags that observe the states as `run_dir` did (those of
    `OBSERVATION_FLAGS` off their defaults) and `--out` when it is not the default run
    directory: what a command needs to decide in that run directory again."""
    args = []
    path = Path(run_dir) / "config.json"
    if path.is_file():
        environment = json.loads(path.read_text())["environment"]
        defaults = environment_json(ProtocolConfig())
        for flag in OBSERVATION_FLAGS:
            value = environment.get(flag, defaults[flag])
            if value != defaults[flag]:
                values = value if isinstance(value, list) else [value]
                args += [f"--{flag.replace('_', '-')}", *map(str, values)]
        if VIEW_TRAJECTORY_KEY in environment:
            poses = Path(run_dir) / VIEW_POSES_FILE
            shown = _shown_path(poses) if poses.is_file() else environment[VIEW_TRAJECTORY_KEY]
            args += ["--view-trajectory", shown]
    if Path(run_dir).resolve() != RUN_DIR.resolve():
        args += ["--out", _shown_path(run_dir)]
    return args


def _pool_states(run_dir: Path) -> list[DecisionState] | None:
    """The states of the pool `run_dir` decided on (its config.json's states file), or None
    when that file is gone or changed."""
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        return None
    stored = json.loads(path.read_text())
    states_file = Path(stored["states_file"])
    states_file = states_file if states_file.is_absolute() else ROOT / states_file
    if not states_file.is_file():
        return None
    if hashlib.sha256(states_file.read_bytes()).hexdigest() != stored["states_sha256"]:
        return None
    return read_states(states_file)


def reproducing_command(run_dir: Path, lines: Sequence[dict]) -> str:
    """The command that decides as the run directory's variants did: their methods, in its
    observation (`observation_arguments`), with a pointer to the specs of variants that replace
    parts (`variants.json`)."""
    variants = list(dict.fromkeys(x["variant"] for x in lines))
    plain = [v for v in variants if v == next(x["method"] for x in lines if x["variant"] == v)]
    cells = []  # the cells decided, when not all of the pool's
    pool = _pool_states(run_dir)
    for flag, key in (("--scenes", "scene"), ("--materials", "materials")):
        decided = sorted({x[key] for x in lines})
        if pool is None or set(decided) != {getattr(s, key) for s in pool}:
            cells += [flag, *decided]
    command = " ".join(
        [
            "python -m benchmarks.decision_benchmark --methods",
            *plain,
            *cells,
            *observation_arguments(run_dir),
        ]
    )
    others = [v for v in variants if v not in plain]
    if others:
        command += f" (and {', '.join(others)}: see {_shown_path(run_dir)}/variants.json)"
    return command


def undecided_states(
    lines: Sequence[dict], states: Sequence[DecisionState]
) -> dict[str, tuple[int, int]]:
    """variant -> (states it holds no line on, states) over the cells it decided in, for the
    variants that miss some."""
    undecided = {}
    for variant in dict.fromkeys(x["variant"] for x in lines):
        mine = [x for x in lines if x["variant"] == variant]
        cells = {(x["scene"], x["materials"]) for x in mine}
        pool = {s.id for s in states if (s.scene, s.materials) in cells}
        missing = len(pool - {x["state"] for x in mine})
        if missing:
            undecided[variant] = (missing, len(pool))
    return undecided


def report(run_dir: Path, states: Sequence[DecisionState], results: Path, chosen: str) -> Path:
    """Write the tables of every variant in `run_dir` on `states` into `results`."""
    ids = {s.id for s in states}
    lines = [x for x in read_jsonl(run_dir / "decisions.jsonl") if x["state"] in ids]
    if not lines:
        raise SystemExit(f"{run_dir} holds no decision on these states yet")
    if not any(x["variant"] == chosen for x in lines):
        print(
            f"{run_dir} holds no variant {chosen!r} (--chosen): no row is marked as the agent's "
            "default; give --chosen VARIANT to mark one of its variants",
            file=sys.stderr,
            flush=True,
        )
    cells = _cells(states)
    machines = "; ".join(sorted({x["machine"] for x in lines}))
    composition = " ".join(
        f"{r['scene']}/{r['materials']}: "
        + ", ".join(f"{k} {v}" for k, v in r.items() if k not in ("scene", "materials"))
        + "."
        for r in pool_composition(states)
    )
    notes = f"{NOTES}\n\nThe pool: {composition}"
    undecided = undecided_states(lines, states)
    if undecided:
        notes += (
            "\n\nStates of a variant's cells it holds no decision on (views the environment "
            "refused to capture along the run's trajectory, or a run not finished): "
            + ", ".join(f"{v} {n} of {m}" for v, (n, m) in undecided.items())
            + "."
        )
    specs = read_variant_specs(run_dir)
    command = reproducing_command(run_dir, lines)
    path = write_results(
        RESULTS_NAME,
        summarize(lines, cells, chosen),
        "Decision-level benchmark: one decision per frozen state",
        results,
        notes,
        machine=machines,
        command=command,
    )
    differences = paired(lines, cells, chosen, fit_references(specs, lines))
    write_results(
        f"{RESULTS_NAME}_paired",
        differences,
        "Decision-level benchmark: paired differences in success on the same states",
        results,
        PAIRED_NOTES + PAIRED_TABLE_NOTES,
        machine=machines,
        command=command,
        markdown_rows=paired_by_cell(differences),
    )
    write_results(
        f"{RESULTS_NAME}_fits",
        decision_draws.pooled_rows(
            lines, specs, cells, REFERENCES, chosen, stored_policy_records(run_dir)
        ),
        "Decision-level benchmark: configurations pooled over their NeRF fits",
        results,
        decision_draws.NOTES,
        machine=machines,
        command=command,
    )
    return path


# -- the command line ------------------------------------------------------------------------------


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.decision_benchmark",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=(
            f"A bare run lets {', '.join(DEFAULT_METHODS)} decide once on every state of\n"
            "benchmarks/decision_states.jsonl (144 states: a few seconds per state for the\n"
            "depth methods, about 20 s for rgbgrasp on a CPU), appends to\n"
            "benchmarks/results/runs/decision_benchmark/decisions.jsonl and writes\n"
            "benchmarks/results/decision_benchmark{,_paired}.{json,md}. It refuses to decide\n"
            "again on pairs the run directory holds: add --resume to continue a run."
        ),
    )
    pool = parser.add_argument_group("the states (rgbgrasp_env.protocol.decision_states)")
    pool.add_argument(
        "--states", type=Path, default=STATES_FILE, help="the pool file (default: %(default)s)"
    )
    pool.add_argument(
        "--build-states",
        action="store_true",
        help="build the pool from logged rounds into --states (replaying them) and stop",
    )
    pool.add_argument(
        "--from-runs",
        nargs="+",
        default=list(SOURCE_RUNS),
        metavar="RUN_DIR",
        help="logged runs the pool is built from (default: %(default)s)",
    )
    pool.add_argument(
        "--sources",
        nargs="+",
        default=list(SOURCE_METHODS),
        metavar="METHOD",
        help="methods whose rounds give the pool's states, equally (default: %(default)s)",
    )
    pool.add_argument(
        "--scenes",
        nargs="+",
        default=None,
        help="cells: pile packed when building, all when running",
    )
    pool.add_argument(
        "--materials",
        nargs="+",
        default=None,
        help="cells: diffuse mixed when building, all when running",
    )
    pool.add_argument("--trajectory", default="approach", help="of the pool (%(default)s)")
    pool.add_argument(
        "--first", type=int, default=4, help="first decisions per source per cell (default 4)"
    )
    pool.add_argument(
        "--later", type=int, default=8, help="later decisions per source per cell (default 8)"
    )
    pool.add_argument("--pool-seed", type=int, default=0, help="seed of the pool's draws")
    add_policy_arguments(parser, DEFAULT_METHODS)
    seen = parser.add_argument_group("observation (rgbgrasp_env.protocol.ProtocolConfig)")
    docs, defaults = field_docs(ProtocolConfig), ProtocolConfig()
    for name in OBSERVATION_FLAGS:
        default = getattr(defaults, name)
        kwargs: dict[str, Any] = {"help": f"{docs[name]} (default: {default})"}
        if isinstance(default, tuple):
            kwargs.update(nargs=2, type=int)
        else:
            kwargs["type"] = type(default)
        seen.add_argument("--" + name.replace("_", "-"), **kwargs)
    seen.add_argument(
        "--view-trajectory",
        default=None,
        metavar="NAME_OR_NPY",
        help="capture every state's views along this trajectory instead of the pool's: a "
        "registered name (circular-360, approach-arc-180: the same states seen over another "
        "view range) or a .npy of (V, 4, 4) camera-to-world poses, which the run directory "
        "keeps a copy of; a run directory keeps one",
    )
    run = parser.add_argument_group("running")
    run.add_argument("--out", type=Path, default=RUN_DIR, help="run directory (%(default)s)")
    run.add_argument("--resume", action="store_true", help="skip the pairs --out holds")
    run.add_argument("--workers", type=int, default=1, help="parallel worker processes")
    run.add_argument(
        "--threads", type=int, default=None, help="torch threads per worker (recorded)"
    )
    run.add_argument("--max-decisions", type=int, default=None, help="stop after this many")
    run.add_argument(
        "--report-only", action="store_true", help="write the tables from --out, decide nothing"
    )
    run.add_argument("--results", type=Path, default=RESULTS_DIR, help="where the tables go")
    run.add_argument(
        "--verify",
        nargs="+",
        metavar="VARIANT",
        help="decide again some of the decisions --out holds of these variants and compare "
        "them with the logged ones; writes nothing",
    )
    run.add_argument(
        "--verify-count",
        type=int,
        default=8,
        help="decisions per variant that --verify makes again, spread over the pool (%(default)s)",
    )
    run.add_argument(
        "--chosen", default=CHOSEN, help="the variant that is the agent's default (%(default)s)"
    )
    return parser.parse_args(argv)


VERIFIED_FIELDS = (
    "grasp_pose", "width", "score", "num_grasps", "num_points", "outcome", "failure_reason",
    "grasped_object", "kind", "depth_rmse_m",
)  # fmt: skip
"""What of a logged decision `--verify` compares with the one made again (not the seconds,
threads or machine)."""


def verify(args: argparse.Namespace, states: Sequence[DecisionState]) -> None:
    """Decide again `args.verify_count` of the decisions `args.out` holds of each variant in
    `args.verify`, spread over the pool's order, from the variant's stored spec and the run's
    own environment settings, and compare `VERIFIED_FIELDS` with the logged lines; prints each
    difference, writes nothing to the run directory, exits 1 when one differs."""
    stored = json.loads((args.out / "config.json").read_text())
    if stored["states_sha256"] != hashlib.sha256(args.states.read_bytes()).hexdigest():
        raise SystemExit(f"{args.out} decided on other states than {args.states}")
    specs = read_variant_specs(args.out)
    unknown = [name for name in args.verify if name not in specs]
    if unknown:
        raise SystemExit(f"{args.out} holds no variant {unknown}; it holds {sorted(specs)}")
    order = {s.id: i for i, s in enumerate(states)}
    logged: dict[tuple[str, str], dict] = {}
    for line in read_jsonl(args.out / "decisions.jsonl"):
        if line["variant"] in args.verify and line["state"] in order:
            logged.setdefault((line["variant"], line["state"]), line)
    todo = []
    for name in args.verify:
        held = sorted((k for k in logged if k[0] == name), key=lambda k: order[k[1]])
        if not held:
            raise SystemExit(f"{args.out} holds no decision of {name!r} on these states")
        count = min(max(args.verify_count, 1), len(held))
        todo += [held[i * len(held) // count] for i in range(count)]
    config = dataclasses.replace(
        load_run_config(args.out),
        policies=tuple(PolicySpec(**specs[name]) for name in args.verify),
    )
    for name, differences in policy_record_changes(
        args.out, policy_records(config.policies, config.fingers)
    ).items():
        shown = "; ".join(differences[:8]) + (" ..." if len(differences) > 8 else "")
        print(
            f"{name} is built otherwise than when it was logged ({shown}): a decision that "
            "differs below may be that change",
            flush=True,
        )
    made: dict[tuple[str, str], dict] = {}
    collector = _Collector(made, len(todo))
    worker = DecisionWorker(config, states, args.threads, run_view_trajectory(args.out))
    run_tasks(worker, todo, collector, workers=args.workers)
    differing = 0
    for key in todo:
        if key not in made:
            differing += 1
            print(f"{key[0]} {key[1]}: not decided again (an error)")
            continue
        if CAPTURE_REFUSED_KEY in made[key]:
            differing += 1
            print(f"{key[0]} {key[1]}: not decided again: {made[key][CAPTURE_REFUSED_KEY]}")
            continue
        changes = [
            f"{field} {logged[key].get(field)!r} -> {made[key].get(field)!r}"
            for field in VERIFIED_FIELDS
            if logged[key].get(field) != made[key].get(field)
        ]
        differing += bool(changes)
        print(f"{key[0]} {key[1]}: " + ("; ".join(changes) if changes else "as logged"))
    print(f"{len(todo) - differing} of {len(todo)} decisions made again as logged")
    if differing:
        raise SystemExit(1)


class _Collector:
    """Keeps each decision line made again by `verify`, keyed by (variant, state)."""

    def __init__(self, made: dict[tuple[str, str], dict], total: int) -> None:
        self.made, self.total = made, total

    def on_event(self, kind: str, payload: Any) -> None:
        pass

    def on_done(self, task: tuple[str, str], line: dict) -> None:
        self.made[tuple(task)] = line
        print(f"[{len(self.made)}/{self.total}] {task[0]} {task[1]}: decided again", flush=True)

    def on_error(self, task: tuple[str, str], traceback: str) -> None:
        print(f"{task[0]} {task[1]} failed:\n{traceback}", file=sys.stderr, flush=True)


def build_states(args: argparse.Namespace) -> None:
    cells = [
        (s, m, args.trajectory)
        for s in (args.scenes or POOL_SCENES)
        for m in (args.materials or POOL_MATERIALS)
    ]
    start = time.perf_counter()
    taken = []

    def on_state(state: DecisionState) -> None:
        taken.append(state)
        print(f"[{len(taken)}] {state.id} ({time.perf_counter() - start:.0f} s)", flush=True)

    try:
        states = build_pool(
            args.from_runs,
            args.sources,
            cells,
            first=args.first,
            later=args.later,
            seed=args.pool_seed,
            on_state=on_state,
        )
    except ValueError as error:
        raise SystemExit(str(error)) from None
    write_states(args.states, states)
    print(f"{len(states)} states in {args.states}")
    for row in pool_composition(states):
        print("  " + ", ".join(f"{k} {v}" for k, v in row.items()))


def main(argv: Sequence[str] | None = None) -> None:
    args = parse_args(argv)
    if args.build_states:
        build_states(args)
        return
    states = [
        s
        for s in read_states(args.states)
        if (args.scenes is None or s.scene in args.scenes)
        and (args.materials is None or s.materials in args.materials)
    ]
    if not states:
        raise SystemExit(f"no state of {args.states} is in the cells asked for")
    if args.report_only:
        path = report(args.out, states, args.results, args.chosen)
        print(path.with_suffix(".md").read_text())
        return
    if args.verify:
        verify(args, states)
        return
    try:  # the observation and running options, before a policy is built or a state decided
        observed = run_config(states, args)
        observed.check()
        check_workers(args.workers)
        if args.max_decisions is not None:
            check_whole_number("max_decisions", args.max_decisions, 0)
        if args.threads is not None:
            check_whole_number("threads", args.threads, 1)
    except (OSError, ValueError) as error:
        raise SystemExit(f"python -m benchmarks.decision_benchmark: error: {error}") from None
    specs = build_policies(args, DEFAULT_METHODS)
    check_policies_build(specs)
    config = dataclasses.replace(observed, policies=tuple(specs))
    view_label = view_poses = None
    if args.view_trajectory is not None:
        config, view_label, view_poses = view_trajectory_config(config, args.view_trajectory)
    lines = open_run_dir(args.out, config, args.states, specs, view_label, view_poses)
    if view_poses is not None:  # decide along the run directory's own copy
        config = dataclasses.replace(
            config, trajectory_files={view_label: str((args.out / VIEW_POSES_FILE).resolve())}
        )
    names, ids = {spec.name for spec in specs}, {s.id for s in states}
    done = {(x["variant"], x["state"]) for x in lines}
    ours = {(v, s) for v, s in done if v in names and s in ids}
    held = sorted({v for v, _ in ours})
    if held and not args.resume:
        raise SystemExit(f"{args.out} already holds decisions of {held}: add --resume to continue")
    with open(args.out / "sessions.jsonl", "a") as f:  # what shaped this session's lines
        f.write(json.dumps(session_record()) + "\n")
    todo = [(spec.name, s.id) for s in states for spec in specs if (spec.name, s.id) not in done]
    if args.max_decisions is not None:
        todo = todo[: args.max_decisions]
    print(f"{args.out}: {len(ours)} decisions held, {len(todo)} to make", flush=True)
    log = DecisionLog(
        args.out / "decisions.jsonl",
        len(todo),
        len(ours),
        variants=[name for name, _ in todo],
        parallel=args.workers,
    )
    try:
        worker = DecisionWorker(config, states, args.threads, view_label)
        run_tasks(worker, todo, log, workers=args.workers)
    finally:
        log.close()
    if log.refused:
        refused = sorted(set(log.refused))
        print(
            f"{len(log.refused)} decisions not made: the views of {len(refused)} states cannot "
            f"be captured along {view_label or 'their trajectory'} (see their lines above; a "
            f"resume meets the same refusal): {', '.join(refused)}",
            file=sys.stderr,
            flush=True,
        )
    path = report(args.out, states, args.results, args.chosen)
    print(path.with_suffix(".md").read_text())
    if log.errors:
        raise SystemExit(f"{log.errors} decisions failed; rerun with --resume to retry them")


if __name__ == "__main__":
    main()
