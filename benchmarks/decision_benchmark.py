"""The decision-level benchmark: every policy decides once on each of a frozen pool of states
taken from logged clutter-removal rounds, and its grasp is executed from that very state.

    rgbgrasp-decisions build-states                  # the pool (committed)
    rgbgrasp-decisions run --methods gt-depth rgbd-fused
    rgbgrasp-decisions run --methods rgbgrasp --resume --threads 2
    rgbgrasp-decisions run --methods rgbd-fused --detector vgn  # a variant
    rgbgrasp-decisions report                        # tables from the run dir
    rgbgrasp-decisions verify rgbgrasp gt-depth      # logged = made again?

(`python -m benchmarks.decision_benchmark <subcommand> ...` from the repository root alike.)

A full clutter-removal table costs many hours on a CPU; this one costs one decision per state
(seconds for the depth methods, about 20 s for a NeRF one). The pool
(`benchmarks/decision_states.jsonl`, `rgbgrasp_env.protocol.decision_states`) holds, per cell
(pile / packed x diffuse / mixed, the approach trajectory, 5 objects), the same number of first
and of later decisions from the logged rounds of each source method (gt-depth, rgbd-fused and
rgbgrasp alike: a common pool, so no method is judged only on the states its own mistakes
made), as seeds and object poses: a state is restored by building its seeded scene and moving
the objects (`env.reset(options=...)`), so it stays valid when the robot or its hand changes.

`run`: each (variant, state) decision is one line of `<--out>/decisions.jsonl`, written as it
finishes (`benchmarks.decision.worker`). `--resume` skips the pairs already there (a line torn by
a crash is dropped and redone); a run that would decide again on a pair it holds is refused
without it. The policy options are the clutter benchmark's (`benchmarks.policy_args`:
`--methods`, `--policy`, `--detector`, `--reconstructor`, their options, `--policy-config`; a
method with replaced parts is the variant `<method>+<part>`). `policies.json` records what each
variant's policy was built of, defaults included (`rgbgrasp_task.config_record`); a resume with a
variant built otherwise (a changed default, retrained weights) is refused, naming what changed
(`benchmarks.decision.run_dir`). `--view-trajectory` captures every state's views along another
trajectory: a registered name (circular-360, approach-arc-180: the same states seen over another
view range) or a .npy of (V, 4, 4) camera-to-world poses, of which the run directory keeps a copy.

`report` (and the end of `run`): the tables of every variant in the run directory go to
`<--results>/decision_benchmark.{json,md}` (one row per variant and cell, and over all cells),
`decision_benchmark_paired.{json,md}` (each variant against the references and the chosen
variant on the states both decided) and `decision_benchmark_fits.{json,md}`: the variants that
are draws of one configuration pooled over their fits (`benchmarks.decision.draws`), since one
fit's luck moves a NeRF agent's success as much as any lever does (`benchmarks.decision.tables`).

`verify VARIANT...` decides again, from each variant's spec in `variants.json`, a spread of the
decisions the run holds of it (`--count`) and compares them with the logged lines (grasp,
outcome, failure kind, depth RMSE): a refactor that must not change results, or regenerated fit
caches, are checked this way; it writes nothing to the run directory and exits 1 when a decision
differs.

`build-states` builds the pool from logged rounds (replaying them) into `--states`.

The defaults of `--out` and `--results` are the committed run directory
(`benchmarks/results/runs/decision_benchmark`) and results folder (`benchmarks/results`) of the
repository the package is installed from: a run appends there unless told otherwise.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from benchmarks.decision.run_dir import (
    OBSERVATION_FLAGS,
    ROOT,
    RUN_DIR,
    STATES_FILE,
    VIEW_POSES_FILE,
    open_run_dir,
    run_config,
    view_trajectory_config,
)
from benchmarks.decision.tables import CHOSEN, pool_composition, report
from benchmarks.decision.worker import DecisionLog, DecisionWorker, verify
from benchmarks.help_format import CompactHelpFormatter, add_config_option, compact_parser
from benchmarks.policy_args import add_policy_arguments, build_policies, check_policies_build
from benchmarks.results_file import RESULTS_DIR
from rgbgrasp_env.protocol import ProtocolConfig
from rgbgrasp_env.protocol.config import check_whole_number
from rgbgrasp_env.protocol.decision_states import (
    DecisionState,
    build_pool,
    read_states,
    write_states,
)
from rgbgrasp_env.protocol.executors import check_workers, run_tasks
from rgbgrasp_env.protocol.run_dir import session_record

SOURCE_RUNS = ("benchmarks/results/runs/approach_rgbd", "benchmarks/results/runs/approach_nerf")
"""The committed logged rounds the pool is built from (relative to the repository root)."""
SOURCE_METHODS = ("gt-depth", "rgbd-fused", "rgbgrasp")
DEFAULT_METHODS = ("gt-depth", "rgbd-fused", "rgbgrasp")
POOL_SCENES, POOL_MATERIALS = ("pile", "packed"), ("diffuse", "mixed")
"""The cells a pool is built of unless `--scenes` / `--materials` say otherwise."""
SUBCOMMANDS = ("run", "report", "verify", "build-states")
OLD_MODE_FLAGS = {"--report-only": "report", "--verify": "verify", "--build-states": "build-states"}
"""The flags that chose a mode before the subcommands, and the subcommand that replaces each."""
PROG = "rgbgrasp-decisions"


def _shown(path: Path) -> str:
    resolved = path.resolve()
    return str(resolved.relative_to(ROOT)) if resolved.is_relative_to(ROOT) else str(resolved)


def _add_pool(parser: argparse.ArgumentParser, building: bool) -> None:
    cells = "pile packed" if building else "all"
    pool = parser.add_argument_group("the states")
    pool.add_argument(
        "--states",
        type=Path,
        default=STATES_FILE,
        metavar="FILE",
        help=f"the pool file ({_shown(STATES_FILE)})",
    )
    materials = "diffuse mixed" if building else "all"
    pool.add_argument("--scenes", nargs="+", default=None, metavar="NAME", help=f"({cells})")
    pool.add_argument("--materials", nargs="+", default=None, metavar="NAME", help=f"({materials})")


def _add_run_dir(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out",
        type=Path,
        default=RUN_DIR,
        metavar="DIR",
        help=f"run directory ({_shown(RUN_DIR)})",
    )


def _add_results(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--results",
        type=Path,
        default=RESULTS_DIR,
        metavar="DIR",
        help=f"where the tables go ({_shown(RESULTS_DIR)})",
    )
    parser.add_argument(
        "--chosen", default=CHOSEN, metavar="VARIANT", help="the agent's default (%(default)s)"
    )


def build_parser() -> argparse.ArgumentParser:
    parser = compact_parser(
        PROG,
        __doc__.split("\n\n")[0],
        usage="%(prog)s {run,report,verify,build-states} [options]",
        epilog="Each subcommand's --help lists its options; the module docstring\n"
        "(benchmarks/decision_benchmark.py) explains them.",
    )
    sub = parser.add_subparsers(
        dest="command", required=True, metavar="{" + ",".join(SUBCOMMANDS) + "}"
    )

    run = sub.add_parser(
        "run",
        formatter_class=CompactHelpFormatter,
        usage=f"{PROG} run [options]",
        help="decide on every state of the pool and write the tables",
        description="Let the policies decide once on every state; append to --out, then report.",
    )
    _add_pool(run, building=False)
    add_policy_arguments(run, DEFAULT_METHODS)
    seen = run.add_argument_group("observation (rgbgrasp_env.protocol.ProtocolConfig)")
    defaults = ProtocolConfig()
    for name in OBSERVATION_FLAGS:
        add_config_option(seen, name, getattr(defaults, name))
    seen.add_argument(
        "--view-trajectory",
        default=None,
        metavar="NAME_OR_NPY",
        help="capture along this (a name or .npy), not the pool's",
    )
    running = run.add_argument_group("running (--out and --results: the committed ones by default)")
    _add_run_dir(running)
    running.add_argument("--resume", action="store_true", help="skip the pairs --out holds")
    running.add_argument(
        "--workers", type=int, default=1, metavar="N", help="parallel worker processes"
    )
    running.add_argument(
        "--threads", type=int, default=None, metavar="N", help="torch threads per worker"
    )
    running.add_argument(
        "--max-decisions", type=int, default=None, metavar="N", help="stop after this many"
    )
    _add_results(running)

    rep = sub.add_parser(
        "report",
        formatter_class=CompactHelpFormatter,
        usage=f"{PROG} report [options]",
        help="write the tables of a run directory, decide nothing",
        description="Write the tables of every variant in --out on the pool's states.",
    )
    _add_pool(rep, building=False)
    _add_run_dir(rep)
    _add_results(rep)

    ver = sub.add_parser(
        "verify",
        formatter_class=CompactHelpFormatter,
        usage=f"{PROG} verify VARIANT [VARIANT ...] [options]",
        help="decide logged decisions again and compare; writes nothing",
        description="Decide again some of the decisions --out holds of each VARIANT and\n"
        "compare them with the logged ones; exits 1 when one differs.",
    )
    ver.add_argument("variants", nargs="+", metavar="VARIANT")
    _add_pool(ver, building=False)
    _add_run_dir(ver)
    ver.add_argument(
        "--count",
        type=int,
        default=8,
        metavar="N",
        help="decisions per variant, spread over the pool (8)",
    )
    ver.add_argument(
        "--workers", type=int, default=1, metavar="N", help="parallel worker processes"
    )
    ver.add_argument(
        "--threads", type=int, default=None, metavar="N", help="torch threads per worker"
    )

    build = sub.add_parser(
        "build-states",
        formatter_class=CompactHelpFormatter,
        usage=f"{PROG} build-states [options]",
        help="build the pool from logged rounds into --states",
        description="Build the pool of frozen states from logged rounds (replaying them).",
    )
    _add_pool(build, building=True)
    build.add_argument(
        "--from-runs",
        nargs="+",
        type=Path,
        default=None,
        metavar="RUN_DIR",
        help="logged runs (the committed approach_rgbd and approach_nerf)",
    )
    build.add_argument(
        "--sources",
        nargs="+",
        default=list(SOURCE_METHODS),
        metavar="METHOD",
        help=f"methods whose rounds give the states ({' '.join(SOURCE_METHODS)})",
    )
    build.add_argument(
        "--trajectory", default="approach", metavar="NAME", help="of the pool (%(default)s)"
    )
    build.add_argument(
        "--first", type=int, default=4, metavar="N", help="first decisions per source/cell (4)"
    )
    build.add_argument(
        "--later", type=int, default=8, metavar="N", help="later decisions per source/cell (8)"
    )
    build.add_argument(
        "--pool-seed", type=int, default=0, metavar="N", help="seed of the pool's draws (0)"
    )
    return parser


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """The subcommand and its options; SystemExit with one line for a mode chosen by a flag
    (`OLD_MODE_FLAGS`), naming the subcommand that replaces it."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in (*SUBCOMMANDS, "-h", "--help"):
        old = next((OLD_MODE_FLAGS[a] for a in argv if a in OLD_MODE_FLAGS), None)
        if old is not None:
            flag = next(a for a in argv if a in OLD_MODE_FLAGS)
            raise SystemExit(f"{PROG}: {flag} is now a subcommand: use `{PROG} {old} ...`")
        raise SystemExit(
            f"{PROG}: name a subcommand first ({', '.join(SUBCOMMANDS)}); to decide: "
            f"`{PROG} run {' '.join(argv)}`".rstrip()
        )
    return build_parser().parse_args(argv)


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
            args.from_runs or [ROOT / run for run in SOURCE_RUNS],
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


def decide(args: argparse.Namespace, states: Sequence[DecisionState]) -> None:
    """The `run` subcommand: decide the pairs --out lacks, append them, then write the tables."""
    try:  # the observation and running options, before a policy is built or a state decided
        observed = run_config(states, args)
        observed.check()
        check_workers(args.workers)
        if args.max_decisions is not None:
            check_whole_number("max_decisions", args.max_decisions, 0)
        if args.threads is not None:
            check_whole_number("threads", args.threads, 1)
    except (OSError, ValueError) as error:
        raise SystemExit(f"{PROG} run: error: {error}") from None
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


def main(argv: Sequence[str] | None = None) -> None:
    args = parse_args(argv)
    if args.command == "build-states":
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
    if args.command == "report":
        path = report(args.out, states, args.results, args.chosen)
        print(path.with_suffix(".md").read_text())
    elif args.command == "verify":
        verify(args.out, args.states, states, args.variants, args.count, args.threads, args.workers)
    else:
        decide(args, states)


if __name__ == "__main__":
    main()
