"""Variants of the decision benchmark that are draws of one configuration, pooled.

A NeRF agent's decision on a state depends on its fit, and the fit on the trainer's seed (and on
the machine that trained it): on the benchmark's 144 states the default agent succeeded 0.81
with trainer seed 0 and 0.69 with seed 1 on one machine, as far apart as any lever. So a
variant that trains its own fits is judged over several fits, not on one.

Two variants are draws of one configuration when their policies as built (the records of the
run's `policies.json`, defaults included) differ only in `DRAW_RECORD_PATHS`: the trainer's seed
and the MLP backend of a NeRF reconstructor (the backend computes the same function in another
summation order, so its fits differ as another machine's do), the seed with which a depth
reconstructor keeps a capped cloud's points (ground truth's draws). Records, not the options a
spec names: an option named at what was the default when another variant ran is the same
configuration. A run without records compares the specs (`variants.json`) instead, by their
options but `DRAW_OPTIONS` (where a fit is stored changes nothing it decides). Variants on the
same fits are one draw (`same_fits`: they load them from one fit cache, or each trained them
with the same options on the same machine, or their depth RMSE agrees to the bit). A
configuration with two draws or more gets rows pooled over them: per state, the successes over
its draws (y) of the draws made (x); the rate sum y / sum x with the states as the independent
units (`statistics.ratio_ci95`); and paired differences against the references (pooled over
their own draws where they have several) and the chosen variant's configuration on the states
all their draws decided
(`statistics.paired_ratio_difference`: the state's difficulty, shared by both, drops out).
Where the reference has a draw on the same fits as each of the configuration's (a variant that
only reads the default's fits otherwise), it is compared with those draws alone.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

from rgbgrasp_env.protocol.decision_states import ALL, in_cell
from rgbgrasp_env.protocol.statistics import (
    excludes_zero,
    paired_ratio_difference,
    ratio_ci95,
    round4,
    round_interval,
)
from rgbgrasp_task.config_record import record_differences

DRAW_OPTIONS = ("trainer.seed", "fit_cache", "mlp_backend", "seed")
"""Reconstructor options that make another draw of a configuration, not another one."""

DRAW_RECORD_PATHS = (
    "reconstructor.nerf_config.trainer.seed",
    "reconstructor.nerf_config.mlp_backend",
    "reconstructor.config.seed",
)
"""Where a built policy's record holds what `DRAW_OPTIONS` set (a fit cache is no part of it)."""


NO_FLOOR_AGENT_DRAWS = (
    "rgbgrasp",
    "rgbgrasp-rerun",
    "rgbgrasp-seed-1",
    "rgbgrasp-seed-2",
    "rgbgrasp-fused-mlp",
)
"""The decision benchmark's draws of the default agent before the thin-wall floor became its
default (`benchmarks/results/decision_benchmark_fits.md`)."""
NOT_FIT_OPTIONS = ("detector", "detector_options", "select")
"""Policy options (`method_policy`'s) that act after the reconstruction."""


def _options_key(
    spec: Mapping[str, Any], drop: Sequence[str], drop_reconstructor: Sequence[str]
) -> str:
    """A variant's factory and options as JSON, without the options `drop` and without the
    reconstructor options `drop_reconstructor`."""
    options = {k: v for k, v in (spec.get("options") or {}).items() if k not in drop}
    reconstructor = {
        k: v
        for k, v in (options.pop("reconstructor_options", None) or {}).items()
        if k not in drop_reconstructor
    }
    if reconstructor:
        options["reconstructor_options"] = reconstructor
    return json.dumps({"factory": spec.get("factory"), "options": options}, sort_keys=True)


def configuration_key(spec: Mapping[str, Any]) -> str:
    """What a variant's spec (`variants.json` entry) configures, without `DRAW_OPTIONS`."""
    return _options_key(spec, (), DRAW_OPTIONS)


def same_configuration(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
    """Whether two built policies' records (`policies.json`'s) differ at no path but
    `DRAW_RECORD_PATHS`. A setting only one of them holds was added to the code after the
    other was recorded: no difference, unless its class names another value for the time before
    it existed (`record_differences`)."""
    differences = record_differences(a, b, added=[]) + [
        d  # its "-> (absent)" lines are b's added settings, judged by the first call
        for d in record_differences(b, a, added=[])
        if not d.endswith("-> (absent)")
    ]
    return all(d.split(":", 1)[0] in DRAW_RECORD_PATHS for d in differences)


def fit_options(spec: Mapping[str, Any]) -> str:
    """What shapes a variant's fits: its policy and options without those that act after the
    reconstruction (`NOT_FIT_OPTIONS`) and the reconstructor options that only read a fit
    (`READOUT_OPTIONS`)."""
    from rgbgrasp_agent.reconstruction.nerf import READOUT_OPTIONS

    return _options_key(spec, NOT_FIT_OPTIONS, READOUT_OPTIONS)


def fit_cache_of(spec: Mapping[str, Any]) -> str | None:
    """The `fit_cache` a variant's reconstructor keeps its fits in, or None."""
    cache = ((spec.get("options") or {}).get("reconstructor_options") or {}).get("fit_cache")
    return None if cache is None else str(cache)


def shares_fits(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
    """Whether two variants' specs load the same fits: one fit cache, the same `fit_options`."""
    cache = fit_cache_of(a)
    return cache is not None and cache == fit_cache_of(b) and fit_options(a) == fit_options(b)


def trained_on(lines: Sequence[Mapping]) -> str | None:
    """The machine a variant trained all its fits on, or None: some were loaded from a fit
    cache (`timing["reconstruction_reused"]`), or they were trained on several machines."""
    machines = {x.get("machine") for x in lines}
    reused = any((x.get("timing") or {}).get("reconstruction_reused") for x in lines)
    return None if reused or len(machines) != 1 else machines.pop()


def same_rmse(a: Sequence[Mapping], b: Sequence[Mapping]) -> bool:
    """Whether two variants' decision lines have a depth RMSE on some common state and the
    same one to the bit on every such state: the same fits, read the same way. Not where every
    one is 0 (ground truth's, whatever subset of its cloud a draw keeps)."""
    rmse_a = {x["state"]: x.get("depth_rmse_m") for x in a}
    common = [
        (rmse_a[x["state"]], x.get("depth_rmse_m"))
        for x in b
        if x["state"] in rmse_a and x.get("depth_rmse_m") is not None
    ]
    return bool(common) and all(p == q for p, q in common) and any(p for p, _ in common)


def same_fits(
    spec_a: Mapping[str, Any],
    lines_a: Sequence[Mapping],
    spec_b: Mapping[str, Any],
    lines_b: Sequence[Mapping],
) -> bool:
    """Whether two variants decided on the same fits: they load them from one fit cache
    (`shares_fits`); or both trained them with the same `fit_options` on one machine
    (`trained_on`: training is deterministic on a machine, the benchmark's reruns there agreed
    to the bit); or their depth RMSE agrees on every state (`same_rmse`)."""
    if shares_fits(spec_a, spec_b) or same_rmse(lines_a, lines_b):
        return True
    machine = trained_on(lines_a)
    return (
        machine is not None
        and machine == trained_on(lines_b)
        and fit_options(spec_a) == fit_options(spec_b)
    )


def _by_variant(lines: Sequence[Mapping]) -> dict[str, list[Mapping]]:
    """{variant: its decision lines}, in the order the variants first decided."""
    out: dict[str, list[Mapping]] = {}
    for x in lines:
        out.setdefault(x["variant"], []).append(x)
    return out


def _one_configuration(
    a: str, b: str, specs: Mapping[str, Mapping], records: Mapping[str, Mapping]
) -> bool:
    """Whether variants `a` and `b` are draws of one configuration: by their built records
    where both have one (`same_configuration`), else by their specs (`configuration_key`)."""
    if a in records and b in records:
        return same_configuration(records[a]["record"], records[b]["record"])
    return configuration_key(specs[a]) == configuration_key(specs[b])


def draw_groups(
    specs: Mapping[str, Mapping],
    lines: Sequence[Mapping],
    records: Mapping[str, Mapping] | None = None,
) -> dict[str, list[str]]:
    """{name of a configuration's first variant: its variants that are distinct draws (no two
    on the same fits)}, for the configurations with at least two, in the order the variants
    first decided. `records`: the run's `policies.json` ({variant: {"record", ...}})."""
    records = records or {}
    by_variant = {v: x for v, x in _by_variant(lines).items() if v in specs}
    configurations: list[list[str]] = []  # all variants of each, the first decided first
    for name in by_variant:
        home = next(
            (c for c in configurations if _one_configuration(c[0], name, specs, records)), None
        )
        if home is None:
            configurations.append([name])
        else:
            home.append(name)
    groups = {}
    for variants in configurations:
        draws: list[str] = []
        for name in variants:
            if not any(
                same_fits(specs[d], by_variant[d], specs[name], by_variant[name]) for d in draws
            ):
                draws.append(name)
        if len(draws) >= 2:
            groups[draws[0]] = draws
    return groups


def matching_draws(
    draws: Sequence[str],
    reference: Sequence[str],
    specs: Mapping[str, Mapping],
    by_variant: Mapping[str, Sequence[Mapping]],
) -> list[str] | None:
    """The draw of `reference` on the same fits as each of `draws`, in their order; None
    unless every one has such a partner. `by_variant`: {variant: its decision lines}."""
    partners = []
    for d in draws:
        partner = next(
            (
                r
                for r in reference
                if r in specs and same_fits(specs[d], by_variant[d], specs[r], by_variant[r])
            ),
            None,
        )
        if partner is None:
            return None
        partners.append(partner)
    return partners


def successes_per_state(won: set, draws: Sequence[str], states: Sequence[str]) -> list:
    """[(successes over `draws`, len(draws))] per state; `won` holds the successful
    (variant, state) pairs."""
    return [(sum((d, s) in won for d in draws), len(draws)) for s in states]


def pooled_rows(
    lines: Sequence[Mapping],
    specs: Mapping[str, Mapping],
    cells: Sequence[tuple[str, str]],
    references: Sequence[str],
    chosen: str | None,
    records: Mapping[str, Mapping] | None = None,
) -> list[dict]:
    """Per configuration with several draws, per cell and over all cells (scene and materials
    "all"): its pooled success rate with the 95 % interval over states, the rate of each draw,
    and its paired difference from each reference variant (pooled over its configuration's
    draws where it has several, as ground truth's capped clouds are) and from the chosen
    variant's configuration (pooled too, when it is not this one). `records`: as for
    `draw_groups`."""
    groups = draw_groups(specs, lines, records)
    chosen_group = next((g for g, draws in groups.items() if chosen in draws), None)
    against: dict[str, list[str]] = {
        r: next((draws for draws in groups.values() if r in draws), [r]) for r in references
    }
    if chosen_group is not None:
        against[chosen_group] = groups[chosen_group]
    by_variant = _by_variant(lines)
    decided = {v: {x["state"] for x in mine} for v, mine in by_variant.items()}
    won = {(x["variant"], x["state"]) for x in lines if x["outcome"] == "success"}
    # Against the reference's draws on the same fits where it has one for each (a difference
    # free of the fits' scatter), else against all of them: {(group, reference): (draws, same)}.
    compared: dict[tuple[str, str], tuple[list[str], bool]] = {}
    for group, draws in groups.items():
        for reference, all_draws in against.items():
            if set(all_draws) == set(draws) or not all(r in decided for r in all_draws):
                continue
            matched = matching_draws(draws, all_draws, specs, by_variant)
            compared[(group, reference)] = (
                (all_draws, False) if matched is None else (matched, True)
            )
    rows = []
    for cell in [*cells, (ALL, ALL)]:
        here = {x["state"] for x in lines if in_cell(x, cell)}
        for group, draws in groups.items():
            states = sorted(here.intersection(*(decided[d] for d in draws)))
            if not states:
                continue
            mine = successes_per_state(won, draws, states)
            rate = sum(y for y, _ in mine) / sum(x for _, x in mine)
            per_draw = [
                round4(sum(y for y, _ in successes_per_state(won, [d], states)) / len(states))
                for d in draws
            ]
            base = {
                "configuration": group,
                "draws": ", ".join(draws),
                "fits": len(draws),
                "scene": cell[0],
                "materials": cell[1],
                "states": len(states),
                "success_rate": round4(rate),
                "success_rate_ci95": round_interval(
                    ratio_ci95([y for y, _ in mine], [x for _, x in mine])
                ),
                "success_rate_per_fit": per_draw,
            }
            for reference in against:
                if (group, reference) not in compared:
                    continue
                ref_draws, same = compared[(group, reference)]
                common = [s for s in states if all(s in decided[r] for r in ref_draws)]
                if not common:
                    continue
                a = successes_per_state(won, draws, common)
                b = successes_per_state(won, ref_draws, common)
                diff, interval = paired_ratio_difference(a, b)
                ci = round_interval(interval)
                rows.append(
                    {
                        **base,
                        "reference": reference,
                        "reference_draws": ", ".join(ref_draws),
                        "same_fits": same,
                        "paired_states": len(common),
                        "difference": round4(diff),
                        "difference_ci95": ci,
                        "significant": excludes_zero(ci),
                    }
                )
    return rows


NOTES = (
    "Variants that are draws of one configuration (built alike, `policies.json`, but for the "
    "reconstructor's trainer seed and MLP backend, or a capped cloud's seed; variants on the "
    "same fits count once), pooled (`benchmarks/decision/draws.py`): `fits` draws, "
    "`success_rate` = successes over all their decisions on the `states` every draw decided, "
    "its 95 % interval with the states as the units; `success_rate_per_fit` per draw, in the "
    "order of `draws`. `difference` = success_rate - the reference's on the `paired_states` "
    "both decided, the reference pooled over its `reference_draws`: its draws on the same fits "
    "as this configuration's where it has one for each (`same_fits`: a difference free of the "
    "fits' scatter), else all of them; with its 95 % interval "
    "(`statistics.paired_ratio_difference`); `significant` when it excludes 0."
)
