"""The committed run directories' records (`benchmarks/results/runs/*/policies.json`) against
the policies today's code builds from the same specs: the variants of the current defaults are
built as they were logged (their records still hold the settings removed since, at the values
the code now always behaves as), and a variant of a removed option fails to build, naming it."""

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
    assert policy_record_changes(DECISIONS, policy_records(specs, fingers)) == {}


def test_the_retry_round_checks_policies_are_built_as_logged():
    run_dir = RUNS / "round_check_retry"
    config = load_config(run_dir)
    assert {s.name for s in config.policies} == {"rgbgrasp", "gt-depth"}
    records = policy_records(config.policies, config.fingers)
    assert policy_record_changes(run_dir, records) == {}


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
