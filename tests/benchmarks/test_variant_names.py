"""Names of variants in the records (`benchmarks.policy_args.variant_name`): a registered part
by its name, as every committed run directory holds them, and a user's part by its whole entry
point, so that two plug-ins exporting the same attribute stay apart in every table."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks.policy_args import builtin_method_specs, variant_name
from rgbgrasp_env.protocol.config import METHOD_POLICY_FACTORY

RUNS = Path(__file__).resolve().parents[2] / "benchmarks" / "results" / "runs"


def test_a_user_part_is_named_by_its_entry_point():
    assert variant_name("gt-depth", "my_vgn:make", None) == "gt-depth+my_vgn:make"
    assert variant_name("gt-depth", "their_vgn:make", None) != variant_name(
        "gt-depth", "my_vgn:make", None
    )
    assert variant_name("rgbd-fused", "pkg.nets:Top", "pkg.filters:Clean") == (
        "rgbd-fused+pkg.filters:Clean+pkg.nets:Top"
    )
    (spec,) = builtin_method_specs(["gt-depth"], detector="my_vgn:make")
    assert spec.name == "gt-depth+my_vgn:make"
    assert spec.labels["detector"] == "my_vgn:make"


def test_registered_parts_keep_their_names():
    assert variant_name("gt-depth", "vgn", None) == "gt-depth+vgn"
    assert variant_name("rgbd-fused", "vgn", None) == "rgbd-fused+vgn"
    assert variant_name("rgbgrasp", None, None) == "rgbgrasp"


def _method_specs(run_dir: Path) -> list[dict]:
    specs = []
    config = run_dir / "config.json"
    if config.is_file():
        specs += json.loads(config.read_text()).get("policies", [])
    variants = run_dir / "variants.json"
    if variants.is_file():
        specs += list(json.loads(variants.read_text()).values())
    return [s for s in specs if isinstance(s, dict) and s.get("factory") == METHOD_POLICY_FACTORY]


@pytest.mark.parametrize("run_dir", sorted(p for p in RUNS.iterdir() if p.is_dir()), ids=str)
def test_committed_runs_hold_the_names_variant_name_gives(run_dir: Path):
    """No committed method spec names a part by an entry point, and every `<method>+<part>`
    name there (the others are `--variant` names) is the one `variant_name` gives now: the runs
    resume under the same names."""
    for spec in _method_specs(run_dir):
        options = spec["options"]
        detector, reconstructor = options.get("detector"), options.get("reconstructor")
        assert ":" not in str(detector) and ":" not in str(reconstructor)
        if "+" in spec["name"]:
            assert spec["name"] == variant_name(options["method"], detector, reconstructor)
