"""The committed run directories' records (`benchmarks/results/runs/*/policies.json`) against
the policies today's code builds from the same specs: the variants of the current defaults are
built as they were logged (their records still hold the settings removed since, at the values
the code now always behaves as) once the detector is set back to before it planned on the pads
(`plan_on_pads=False`, the one default changed since), and a variant of a removed option fails
to build, naming it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rgbgrasp_env.protocol.config import PolicySpec, load_config
from rgbgrasp_env.protocol.run_dir import policy_record_changes, policy_records

RUNS = Path(__file__).resolve().parents[2] / "benchmarks" / "results" / "runs"
DECISIONS = RUNS / "decision_benchmark"
DEFAULT_VARIANTS = (
    "gt-depth-retry",
    "rgbd-fused-walls-14mm-retry",
    "rgbgrasp-fused-walls-14mm-retry",
)


@pytest.fixture(autouse=True)
def _elsewhere(tmp_path, monkeypatch):
    """The variants' relative `fit_cache` directories are made where the test runs."""
    monkeypatch.chdir(tmp_path)


PLAN_ON_PADS_CHANGE = (
    "detector.config.plan_on_pads: (absent: false before the setting existed) -> true"
)
"""The one difference of a logged default variant's record from today's: the detector plans
on the pads since 2026-12-25."""


def _with_former_detector(spec: PolicySpec) -> PolicySpec:
    """`spec` with the detector as it was before it planned on the pads."""
    options = dict(spec.options)
    options["detector_options"] = {**options.get("detector_options", {}), "plan_on_pads": False}
    return PolicySpec(spec.name, spec.factory, options, spec.labels)


def _decision_specs(names) -> tuple[list[PolicySpec], str]:
    variants = json.loads((DECISIONS / "variants.json").read_text())
    fingers = json.loads((DECISIONS / "config.json").read_text())["environment"]["fingers"]
    return [PolicySpec(**variants[name]) for name in names], fingers


def test_the_decision_benchmarks_default_variants_are_built_as_logged():
    specs, fingers = _decision_specs(DEFAULT_VARIANTS)
    stored = json.loads((DECISIONS / "policies.json").read_text())
    nerf = stored["rgbgrasp-fused-walls-14mm-retry"]["record"]
    # recorded while the removed settings existed: the check below is of them
    assert nerf["detector"]["config"]["finger_margin"] == 0.0
    assert nerf["reconstructor"]["obstacle_gap_m"] is None
    assert "change_focus_fraction" in nerf["reconstructor"]["nerf_config"]["trainer"]
    former = [_with_former_detector(spec) for spec in specs]
    assert policy_record_changes(DECISIONS, policy_records(former, fingers)) == {}
    changes = policy_record_changes(DECISIONS, policy_records(specs, fingers))
    assert changes == {name: [PLAN_ON_PADS_CHANGE] for name in DEFAULT_VARIANTS}


def test_the_retry_round_checks_policies_are_built_as_logged():
    run_dir = RUNS / "round_check_retry"
    config = load_config(run_dir)
    assert {s.name for s in config.policies} == {"rgbgrasp", "gt-depth"}
    former = [_with_former_detector(spec) for spec in config.policies]
    assert policy_record_changes(run_dir, policy_records(former, config.fingers)) == {}


@pytest.mark.parametrize(
    ("variant", "message"),
    [
        ("rgbgrasp-rerun-obstacles", "unknown option obstacle_gap_m .*96f0e41"),
        ("rgbgrasp-rerun-consensus-2-fits", "unknown option consensus_seeds .*96f0e41"),
        ("rgbgrasp-rerun-agreeing", "unknown option agreement_readouts .*96f0e41"),
        ("rgbgrasp-fused-field-0.3", "no grasp detector named 'field-checked'"),
        ("rgbgrasp-rerun-finger-margin-5mm", "unknown option finger_margin .*96f0e41"),
        ("rgbgrasp-rerun-median-or-front", "depth_estimate must be one of"),
    ],
)
def test_a_variant_of_a_removed_option_fails_to_build_naming_it(variant, message):
    specs, fingers = _decision_specs([variant])
    with pytest.raises((TypeError, ValueError, KeyError), match=message):
        policy_records(specs, fingers)
