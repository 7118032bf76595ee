"""The policy options the benchmark command lines share, and the policy specs they build.

`--methods` are methods of the built-in agent (`rgbgrasp_agent.policy.METHODS`: rgbgrasp,
rgbgrasp-no-rank, instant-ngp, rgbd-single, rgbd-fused, gt-depth and any registered; the
command's default methods unless `--policy` is given), with `--detector` / `--reconstructor`
replacing a part of each by a registered name or a "module:attr" (a reconstructor that takes
`inner` wraps the method's own) and `--detector-option` / `--reconstructor-option KEY=VALUE`
adding keyword arguments (VALUE read as JSON or else kept as text; dotted keys such as
`trainer.steps=300` passed through for the agent to resolve); a method with replaced parts is
recorded as the variant `<method>+<part>` (`variant_name`: a registered part by its name, a
user's by its whole entry point). `--nerf-steps N` is the NeRF
methods' `--reconstructor-option steps=N`. `--variant NAME` names the one method given when it
runs with other options (e.g. rgbgrasp-150-steps with `--nerf-steps 150`). `--policy
[NAME=]MODULE:ATTR` is any callable that takes the workspace and returns a policy, named ATTR
in the records unless NAME= is given; `--policy-config FILE.json` holds a JSON object of keyword
arguments for every policy's factory (for `--methods`: detector, detector_options,
reconstructor, reconstructor_options, select; the command line's options win).
`benchmarks.clutter_removal` and `benchmarks.decision_benchmark run` both take them.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rgbgrasp_env.protocol import PolicySpec, method_spec, user_policy_spec
from rgbgrasp_task.options import parse_options
from rgbgrasp_task.registry import is_entry_point, resolve_entry_point

POLICY_FLAGS = (
    "methods",
    "policy",
    "detector",
    "reconstructor",
    "detector_option",
    "reconstructor_option",
    "policy_config",
    "nerf_steps",
    "variant",
)
"""The options that `add_policy_arguments` adds (their `argparse` destinations)."""


def add_policy_arguments(
    parser: argparse.ArgumentParser, default_methods: Sequence[str]
) -> argparse._ArgumentGroup:
    """Add the "policies" options (`POLICY_FLAGS`) to `parser`; `build_policies` reads them.
    Their help is one line each: the module docstring explains them."""
    pols = parser.add_argument_group("policies")
    pols.add_argument(
        "--methods",
        nargs="+",
        metavar="NAME",
        help=f"built-in methods (rgbgrasp_agent.policy.METHODS; {len(default_methods)} by default)",
    )
    pols.add_argument(
        "--policy",
        action="append",
        default=[],
        metavar="[NAME=]MODULE:ATTR",
        help="your callable (workspace, **options) -> policy; repeatable",
    )
    pols.add_argument(
        "--detector", metavar="NAME_OR_MOD:ATTR", help="replaces each method's detector"
    )
    pols.add_argument(
        "--reconstructor",
        metavar="NAME_OR_MOD:ATTR",
        help="replaces each method's reconstructor",
    )
    for part in ("detector", "reconstructor"):
        pols.add_argument(
            f"--{part}-option",
            action="append",
            default=[],
            metavar="KEY=VALUE",
            help=f"keyword argument of the {part}; repeatable",
        )
    pols.add_argument(
        "--policy-config",
        type=Path,
        metavar="FILE.json",
        help="keyword arguments of every policy's factory, as a JSON object",
    )
    pols.add_argument(
        "--nerf-steps",
        type=int,
        metavar="N",
        help="training steps per NeRF reconstruction",
    )
    pols.add_argument(
        "--variant",
        metavar="NAME",
        help="the records' name of the one method given",
    )
    return pols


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
) -> list[PolicySpec]:
    """The specs of built-in methods: `options` (a policy config file's) first, then the parts
    and options given; `nerf_steps` goes into the NeRF methods' reconstructor options as
    `steps`."""
    specs = []
    for method in methods:
        base = dict(options or {})
        recon = {**base.pop("reconstructor_options", {}), **(reconstructor_options or {})}
        if is_nerf_method(method):
            if nerf_steps is not None:
                recon["steps"] = nerf_steps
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
    """A method's name in the records when parts replace its own: a registered part by its
    name ("gt-depth+vgn"), a user's "module:attr" by all of it ("gt-depth+my_vgn:make"), so
    that two plug-ins exporting the same attribute name stay apart, and run directories of
    several variants go into one report without their rounds colliding."""
    parts = [p for p in (reconstructor, detector) if p]
    return "+".join([method, *parts])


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


def build_policies(args: argparse.Namespace, default_methods: Sequence[str]) -> list[PolicySpec]:
    """The policy specs the options of `add_policy_arguments` ask for, checked up front
    (unavailable methods, entry points that do not import); `default_methods` when neither
    `--methods` nor `--policy` is given."""
    file_options = _policy_config(args.policy_config)
    if args.methods is not None:
        methods = list(args.methods)
    else:  # the default methods, unless the user brings a policy
        methods = [] if args.policy else list(default_methods)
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
        )
    variant = getattr(args, "variant", None)
    if variant is not None:
        if len(specs) != 1 or args.policy:
            raise SystemExit("--variant names one method: give exactly one of --methods")
        specs = [dataclasses.replace(specs[0], name=variant)]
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


def check_policies_build(policies: Sequence[PolicySpec]) -> None:
    """Build every policy once, here, so that a bad part (a detector without its checkpoint, an
    option no factory takes) stops the run with its error before any round, not in every
    worker's every round."""
    from rgbgrasp_task.workspace import Workspace

    for spec in policies:
        try:
            spec.build(Workspace())
        except Exception as error:  # whatever a user's factory raises, named with its policy
            raise SystemExit(f"policy {spec.name!r} cannot be built: {error}") from None
