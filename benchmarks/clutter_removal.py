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

This is a thin command line over the evaluation protocol, `rgbgrasp_env.protocol` (its package
docstring is the manual: the run directory, its records, resume, the executors). It builds the
config: `--methods` are methods of the built-in agent (`rgbgrasp_agent.policy.METHODS`, with
`--detector` / `--reconstructor` replacing a part of each by a registered name or a
"module:attr", and `--detector-option` / `--reconstructor-option KEY=VALUE` adding keyword
arguments, VALUE read as JSON or else kept as text, dotted keys such as `trainer.steps=300`
passed through for the agent to resolve); `--policy [NAME=]MODULE:ATTR` is any callable that
takes the workspace and returns a policy (`reset()`, `act(obs, info)`; named after ATTR in the
records unless NAME is given); `--policy-config FILE.json` holds keyword arguments for every
policy's factory (the command line's options win). `--trajectory PATH.npy` adds a (V, 4, 4)
array of camera-to-world poses (OpenCV), recorded as "user-<hash>".

The run directory gets its tables and plots (`summary*`, `benchmarks.report.write_summary`) at
the end, and when Ctrl-C or SIGTERM stops the run part-way.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import signal
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rgbgrasp_env.protocol import (
    BACKENDS,
    PolicySpec,
    ProtocolConfig,
    load_config,
    method_spec,
    trajectory_file_entry,
    user_policy_spec,
)
from rgbgrasp_env.protocol import run_benchmark as run_protocol
from rgbgrasp_env.protocol.config import field_docs
from rgbgrasp_task.options import parse_options
from rgbgrasp_task.registry import is_entry_point, resolve_entry_point, short_name

RUNS_DIR = Path(__file__).resolve().parent.parent / "runs" / "clutter_removal"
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
    "object_set",
    "rmse_stride",
)
"""The `ProtocolConfig` fields that are options of their own (docstrings as help)."""
POLICY_FLAGS = (
    "methods",
    "policy",
    "detector",
    "reconstructor",
    "detector_option",
    "reconstructor_option",
    "policy_config",
    "nerf_steps",
    "nerf_warm_start_steps",
    "trajectory",
)
"""The options that build the config's policies and trajectory files."""


def is_nerf_method(method: str) -> bool:
    """Whether a built-in method reconstructs with the NeRF (what `--nerf-steps` applies to)."""
    from rgbgrasp_agent.policy import METHODS

    return method in METHODS and METHODS.get(method).reconstructor == "nerf"


def builtin_method_specs(
    methods: Sequence[str],
    *,
    options: Mapping[str, Any] | None = None,
    detector: str | None = None,
    detector_options: Mapping[str, Any] | None = None,
    reconstructor: str | None = None,
    reconstructor_options: Mapping[str, Any] | None = None,
    nerf_steps: int | None = None,
    nerf_warm_start_steps: int | None = None,
) -> list[PolicySpec]:
    """The specs of built-in methods: `options` (a policy config file's) first, then the parts
    and options given; `nerf_steps` / `nerf_warm_start_steps` go into the NeRF methods'
    reconstructor options as `steps` / `warm_start_steps`."""
    specs = []
    for method in methods:
        base = dict(options or {})
        recon = {**base.pop("reconstructor_options", {}), **(reconstructor_options or {})}
        if is_nerf_method(method):
            if nerf_steps is not None:
                recon["steps"] = nerf_steps
            if nerf_warm_start_steps is not None:
                recon["warm_start_steps"] = nerf_warm_start_steps
        part_detector = detector or base.pop("detector", None)
        part_reconstructor = reconstructor or base.pop("reconstructor", None)
        spec = method_spec(
            method,
            name=variant_name(method, part_detector, part_reconstructor),
            detector=part_detector,
            detector_options={**base.pop("detector_options", {}), **(detector_options or {})},
            reconstructor=part_reconstructor,
            reconstructor_options=recon,
        )
        base.pop("method", None)
        specs.append(dataclasses.replace(spec, options={**base, **spec.options}))
    return specs


def variant_name(method: str, detector: str | None, reconstructor: str | None) -> str:
    """A method's name in the records when parts replace its own: "gt-depth+vgn",
    "rgbd-fused+MyDetector" (an entry point by its attribute), so that run directories of
    several variants go into one report without their rounds colliding."""
    parts = [short_name(p) for p in (reconstructor, detector) if p]
    return "+".join([method, *parts])


def benchmark_config(
    methods: Sequence[str] = DEFAULT_METHODS,
    *,
    nerf_steps: int | None = None,
    nerf_warm_start_steps: int | None = None,
    **fields: Any,
) -> ProtocolConfig:
    """The config of built-in `methods` with `ProtocolConfig` `fields` (what `--methods` builds)."""
    specs = builtin_method_specs(
        methods, nerf_steps=nerf_steps, nerf_warm_start_steps=nerf_warm_start_steps
    )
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


def parse_policy(text: str) -> tuple[str | None, str]:
    """`--policy` text: "NAME=MODULE:ATTR" -> (NAME, "MODULE:ATTR"), "MODULE:ATTR" -> (None,
    "MODULE:ATTR")."""
    name, sep, entry = text.partition("=")
    if sep and ":" not in name:
        return name, entry
    return None, text


def _check_entry_point(what: str, text: str | None) -> None:
    """Import a "module:attr" option now, so a typo fails before any round runs."""
    if text is not None and is_entry_point(text):
        try:
            resolve_entry_point(text)
        except ValueError as error:
            raise SystemExit(f"{what}: {error}") from None


def _policy_config(path: Path | None) -> dict[str, Any]:
    if path is None:
        return {}
    try:
        options = json.loads(Path(path).read_text())
    except (OSError, ValueError) as error:
        raise SystemExit(f"--policy-config {path}: {error}") from None
    if not isinstance(options, dict):
        raise SystemExit(f"--policy-config {path}: must hold a JSON object of keyword arguments")
    return options


def _options(texts: Sequence[str], flag: str) -> dict[str, Any]:
    try:
        return parse_options(texts)
    except ValueError as error:
        raise SystemExit(f"{flag}: {error}") from None


def build_policies(args: argparse.Namespace) -> list[PolicySpec]:
    """The policy specs the options ask for, checked up front (unavailable methods, entry
    points that do not import)."""
    file_options = _policy_config(args.policy_config)
    if args.methods is not None:
        methods = list(args.methods)
    else:  # the default methods, unless the user brings a policy
        methods = [] if args.policy else list(DEFAULT_METHODS)
    parts = (args.detector, args.reconstructor, args.detector_option, args.reconstructor_option)
    if any(parts) and not methods:
        raise SystemExit("--detector / --reconstructor and their options apply to --methods")
    _check_entry_point("--detector", args.detector)
    _check_entry_point("--reconstructor", args.reconstructor)
    specs: list[PolicySpec] = []
    if methods:
        from rgbgrasp_agent.policy import METHODS, method_unavailable_reason

        for method in methods:
            reason = method_unavailable_reason(method)
            # A method whose own reconstructor cannot be built here may run with another one.
            if reason and (method not in METHODS or args.reconstructor is None):
                raise SystemExit(reason)
        specs += builtin_method_specs(
            methods,
            options=file_options,
            detector=args.detector,
            detector_options=_options(args.detector_option, "--detector-option"),
            reconstructor=args.reconstructor,
            reconstructor_options=_options(args.reconstructor_option, "--reconstructor-option"),
            nerf_steps=args.nerf_steps,
            nerf_warm_start_steps=args.nerf_warm_start_steps,
        )
    for text in args.policy:
        name, entry = parse_policy(text)
        try:
            factory = resolve_entry_point(entry)
        except ValueError as error:
            raise SystemExit(f"--policy {text}: {error}") from None
        if not callable(factory):
            raise SystemExit(f"--policy {text}: {entry} is not callable")
        specs.append(user_policy_spec(entry, name=name, options=file_options))
    return specs


def parse_args(
    argv: Sequence[str] | None = None,
) -> tuple[ProtocolConfig | None, argparse.Namespace]:
    """(the config the options build, or None with --resume; the parsed options).

    argparse, not tyro: the config's `policies` are built from several options at once
    (`--methods`, `--policy`, `--detector`, their options, `--policy-config`), not one flag per
    field, and `--resume` must refuse every config option that was given, which needs to know
    what was given rather than the values a dataclass parser fills in. The help of the config's
    own options is still its field docstrings."""
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.clutter_removal",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=(
            "A bare run plays the default methods (rgbgrasp rgbd-single rgbd-fused gt-depth)\n"
            "on pile and packed, diffuse and mixed, the approach trajectory, 20 rounds per\n"
            "cell: 320 rounds, many hours on a CPU. Try --materials mixed --rounds 2 first."
        ),
    )
    pols = parser.add_argument_group("policies")
    pols.add_argument(
        "--methods",
        nargs="+",
        metavar="NAME",
        help="methods of the built-in agent (rgbgrasp_agent.policy.METHODS: rgbgrasp, "
        "rgbgrasp-no-rank, instant-ngp, rgbd-single, rgbd-fused, gt-depth and any registered); "
        f"default {' '.join(DEFAULT_METHODS)} unless --policy is given",
    )
    pols.add_argument(
        "--policy",
        action="append",
        default=[],
        metavar="[NAME=]MODULE:ATTR",
        help="a callable (workspace, **options) -> policy; repeatable; named ATTR in the "
        "records unless NAME= is given",
    )
    pols.add_argument(
        "--detector", metavar="NAME_OR_MODULE:ATTR", help="replaces each method's detector"
    )
    pols.add_argument(
        "--reconstructor",
        metavar="NAME_OR_MODULE:ATTR",
        help="replaces each method's reconstructor (one taking `inner` wraps it)",
    )
    for part in ("detector", "reconstructor"):
        pols.add_argument(
            f"--{part}-option",
            action="append",
            default=[],
            metavar="KEY=VALUE",
            help=f"keyword argument of the methods' {part}; repeatable; VALUE is JSON or text; "
            "dotted keys (trainer.steps=300) go through as they are",
        )
    pols.add_argument(
        "--policy-config",
        type=Path,
        metavar="FILE.json",
        help="a JSON object of keyword arguments for every policy's factory (for --methods: "
        "detector, detector_options, reconstructor, reconstructor_options, select)",
    )
    pols.add_argument(
        "--nerf-steps",
        type=int,
        help="training steps per NeRF reconstruction (the NeRF methods' "
        "--reconstructor-option steps=N)",
    )
    pols.add_argument(
        "--nerf-warm-start-steps",
        type=int,
        help="attempts after a round's first warm-start from its previous NeRF and train this "
        "many steps (benchmarks/studies/nerf_warm_start.py); default: from scratch, as the paper",
    )
    cells = parser.add_argument_group("cells and rounds (rgbgrasp_env.protocol.ProtocolConfig)")
    docs = field_docs(ProtocolConfig)
    defaults = ProtocolConfig()
    for name in CONFIG_FLAGS:
        flag = "--" + name.replace("_", "-")
        default = getattr(defaults, name)
        help_text = f"{docs[name]} (default: {_shown(default)})"
        if isinstance(default, tuple):
            kind = int if name == "image_size" else str
            nargs = 2 if name == "image_size" else "+"
            cells.add_argument(flag, nargs=nargs, type=kind, help=help_text)
        else:
            cells.add_argument(flag, type=type(default), help=help_text)
    cells.add_argument(
        "--trajectory",
        action="append",
        default=[],
        type=Path,
        metavar="PATH.npy",
        help="a (V, 4, 4) .npy of camera-to-world poses (OpenCV, metres); repeatable; recorded "
        "as user-<hash>",
    )
    run = parser.add_argument_group("running")
    run.add_argument(
        "--workers",
        type=int,
        default=1,
        help="parallel worker processes (local) or actors (ray; 0 = one per cluster CPU)",
    )
    run.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="local processes, or Ray tasks on the cluster ray.init() finds (RAY_ADDRESS)",
    )
    run.add_argument(
        "--out",
        type=Path,
        default=None,
        help="run directory (default: a new runs/clutter_removal/<policies>_<robot>_<time>)",
    )
    run.add_argument("--resume", type=Path, default=None, help="continue this run directory")
    run.add_argument("--max-rounds", type=int, default=None, help="stop after this many")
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
        config = ProtocolConfig(policies=tuple(build_policies(args)), **fields)
    except ValueError as error:
        parser.error(str(error))
    return config, args


def _shown(value: Any) -> str:
    return " ".join(map(str, value)) if isinstance(value, tuple) else str(value)


def run_name(config: ProtocolConfig) -> str:
    """'<policies>_<robot>_<time>', safe as a folder name."""
    names = re.sub(r"[^A-Za-z0-9_.+-]", "-", "+".join(config.policy_names))
    return f"{names}_{config.robot}_{time.strftime('%Y%m%d-%H%M%S')}"


def check_policies_build(config: ProtocolConfig) -> None:
    """Build every policy once, here, so that a bad part (a detector without its checkpoint, an
    option no factory takes) stops the run with its error before any round, not in every
    worker's every round."""
    from rgbgrasp_task.workspace import Workspace

    for spec in config.policies:
        try:
            spec.build(Workspace())
        except Exception as error:  # whatever a user's factory raises, named with its policy
            raise SystemExit(f"policy {spec.name!r} cannot be built: {error}") from None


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
    check_policies_build(config)  # on a resume too: it may be another machine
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
