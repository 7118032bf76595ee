"""The clutter-removal benchmark: N rounds per (policy x scene x materials x trajectory), with the
same seeded scenes for every policy, logged to a run directory that survives crashes.

    python -m benchmarks.clutter_removal --methods rgbgrasp rgbd-single rgbd-fused gt-depth \\
        --scenes pile packed --materials diffuse mixed --rounds 20 --workers 2
    python -m benchmarks.clutter_removal --policy mine=mypolicies:make --rounds 5  # your policy
    python -m benchmarks.clutter_removal --methods rgbd-fused --detector mydetectors:Top \\
        --detector-option top_k=8 --reconstructor-option voxel_size=0.004
    python -m benchmarks.clutter_removal --methods gt-depth --trajectory my_views.npy
    python -m benchmarks.clutter_removal --resume runs/clutter_removal/<run>   # after a crash
    python -m benchmarks.clutter_removal_report runs/clutter_removal/<run>     # tables only
    RAY_ADDRESS=<head>:6379 python -m benchmarks.clutter_removal --backend ray --workers 0 ...

Installed, the same command is `rgbgrasp-benchmark ...`, from any directory; a run without
`--out` goes to `./runs/clutter_removal/<policies>_<robot>_<time>`. `--help` gives one line per
option; the config fields' docstrings (`rgbgrasp_env.protocol.config.ProtocolConfig`) are the
manual of the cell options.

This is a thin command line over the evaluation protocol, `rgbgrasp_env.protocol` (its package
docstring is the manual: the run directory, its records, resume, the executors). It builds the
config from the policy options that `benchmarks.policy_args` defines for every benchmark (its
docstring says what `--methods`, `--policy`, `--detector`, `--reconstructor`, their options and
`--policy-config` do) and the cell options here. `--trajectory PATH.npy` adds a (V, 4, 4)
array of camera-to-world poses (OpenCV), recorded as "user-<hash>".

The run directory gets its tables and plots (`summary*`, `benchmarks.report.write_summary`) at
the end, and when Ctrl-C or SIGTERM stops the run part-way.
"""

from __future__ import annotations

import argparse
import re
import signal
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from benchmarks import policy_args
from benchmarks.help_format import add_config_option, compact_parser
from benchmarks.policy_args import (
    add_policy_arguments,
    build_policies,
    builtin_method_specs,
    check_policies_build,
)
from rgbgrasp_env.protocol import (
    BACKENDS,
    ProtocolConfig,
    check_run,
    load_config,
    trajectory_file_entry,
)
from rgbgrasp_env.protocol import run_benchmark as run_protocol

RUNS_DIR = Path("runs") / "clutter_removal"
"""Where a run without --out goes: relative to the current directory."""
DEFAULT_METHODS = ("rgbgrasp", "rgbd-single", "rgbd-fused", "gt-depth")
CONFIG_FLAGS = (
    "scenes",
    "materials",
    "trajectories",
    "rounds",
    "seed",
    "num_objects",
    "num_views",
    "image_size",
    "robot",
    "fingers",
    "object_set",
    "rmse_stride",
)
"""The `ProtocolConfig` fields that are options of their own (their docstrings are the manual,
`help_format.add_config_option` gives each its one-line help)."""
POLICY_FLAGS = (*policy_args.POLICY_FLAGS, "trajectory")
"""The options that build the config's policies and trajectory files."""


def benchmark_config(
    methods: Sequence[str] = DEFAULT_METHODS,
    *,
    nerf_steps: int | None = None,
    **fields: Any,
) -> ProtocolConfig:
    """The config of built-in `methods` with `ProtocolConfig` `fields` (what `--methods` builds)."""
    specs = builtin_method_specs(methods, nerf_steps=nerf_steps)
    return ProtocolConfig(policies=tuple(specs), **fields)


def run_benchmark(
    config: ProtocolConfig,
    run_dir: Path,
    workers: int = 1,
    max_rounds: int | None = None,
    backend: str = "local",
) -> int:
    """`rgbgrasp_env.protocol.run_benchmark` with the run directory's tables, as the command
    line runs it; the number of rounds that failed."""
    from benchmarks.report import write_summary

    return run_protocol(config, run_dir, workers, max_rounds, backend, report=write_summary)


def parse_args(
    argv: Sequence[str] | None = None,
) -> tuple[ProtocolConfig | None, argparse.Namespace]:
    """(the config the options build, or None with --resume; the parsed options).

    argparse, not tyro: the config's `policies` are built from several options at once
    (`--methods`, `--policy`, `--detector`, their options, `--policy-config`), not one flag per
    field, and `--resume` must refuse every config option that was given, which needs to know
    what was given rather than the values a dataclass parser fills in. The help of the config's
    own options is still its field docstrings."""
    parser = compact_parser(
        "rgbgrasp-benchmark",
        __doc__.split("\n\n")[0],
        epilog=(
            f"A bare run plays {' '.join(DEFAULT_METHODS)} on every default cell, 20 rounds\n"
            "each: 320 rounds, many hours on a CPU. Try --materials mixed --rounds 2 first."
        ),
    )
    add_policy_arguments(parser, DEFAULT_METHODS)
    cells = parser.add_argument_group("cells and rounds (rgbgrasp_env.protocol.ProtocolConfig)")
    defaults = ProtocolConfig()
    for name in CONFIG_FLAGS:
        add_config_option(cells, name, getattr(defaults, name))
    cells.add_argument(
        "--trajectory",
        action="append",
        default=[],
        type=Path,
        metavar="PATH.npy",
        help="(V, 4, 4) camera-to-world poses (OpenCV, m); repeatable",
    )
    run = parser.add_argument_group("running")
    run.add_argument(
        "--workers",
        type=int,
        default=1,
        metavar="N",
        help="worker processes (local) or actors (ray; 0: one per CPU)",
    )
    run.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="local processes, or Ray tasks (RAY_ADDRESS)",
    )
    run.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="run directory (a new one in ./runs/clutter_removal/)",
    )
    run.add_argument(
        "--resume", type=Path, default=None, metavar="DIR", help="continue this run directory"
    )
    run.add_argument("--max-rounds", type=int, default=None, metavar="N", help="stop after N")
    args = parser.parse_args(argv)
    given = [
        name for name in (*CONFIG_FLAGS, *POLICY_FLAGS) if getattr(args, name) not in (None, [])
    ]
    if args.resume is not None:
        if args.out is not None:
            given.append("out")
        if given:
            parser.error(f"--resume takes the run's own config; drop {sorted(given)}")
        return None, args
    fields = {name: getattr(args, name) for name in CONFIG_FLAGS if name in given}
    fields = {k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()}
    if args.trajectory:
        try:
            files = dict(trajectory_file_entry(p) for p in args.trajectory)
        except (OSError, ValueError) as error:
            parser.error(f"--trajectory: {error}")
        named = fields.get("trajectories", ())
        fields["trajectories"] = (*named, *files)
        fields["trajectory_files"] = files
    try:
        config = ProtocolConfig(policies=tuple(build_policies(args, DEFAULT_METHODS)), **fields)
    except ValueError as error:
        raise SystemExit(f"{parser.prog}: error: {error}") from None
    return config, args


def run_name(config: ProtocolConfig) -> str:
    """'<policies>_<robot>_<time>', safe as a folder name."""
    names = re.sub(r"[^A-Za-z0-9_.+-]", "-", "+".join(config.policy_names))
    return f"{names}_{config.robot}_{time.strftime('%Y%m%d-%H%M%S')}"


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def main(argv: Sequence[str] | None = None) -> None:
    # A job scheduler's stop (SIGTERM) takes the same path as Ctrl-C: the logs are closed on a
    # committed round and the summary of the rounds so far is written.
    signal.signal(signal.SIGTERM, _interrupt)
    config, args = parse_args(argv)
    if config is None:
        run_dir = args.resume
        try:
            config = load_config(run_dir)
        except (OSError, ValueError) as error:
            raise SystemExit(f"--resume {run_dir}: {error}") from None
    else:
        run_dir = args.out or RUNS_DIR / run_name(config)
        if (run_dir / "rounds.jsonl").exists():
            raise SystemExit(f"{run_dir} already holds a run: continue it with --resume {run_dir}")
    try:  # the whole config, before any round: not a traceback per round
        check_run(config, args.workers, args.max_rounds, args.backend)
    except (OSError, ValueError) as error:
        raise SystemExit(f"rgbgrasp-benchmark: error: {error}") from None
    check_policies_build(config.policies)  # on a resume too: it may be another machine
    try:
        errors = run_benchmark(config, run_dir, args.workers, args.max_rounds, args.backend)
    except KeyboardInterrupt:
        raise SystemExit(130) from None
    except ValueError as error:  # another config in the run directory
        raise SystemExit(str(error)) from None
    summary = run_dir / "summary.md"
    if summary.exists():
        print(summary.read_text())
    if errors:
        raise SystemExit(f"{errors} rounds failed; rerun with --resume {run_dir} to retry them")


if __name__ == "__main__":
    main()
