"""Records of built parts (`rgbgrasp_task.config_record`): the defaults an agent was built with
are in them, an option shows as exactly the field it changed, what a part measured or where it
keeps fits is not, and weights count by their values."""

from __future__ import annotations

import json

import torch

from rgbgrasp_agent.policy import method_policy
from rgbgrasp_task.config_record import config_record, record_differences, record_sha256
from rgbgrasp_task.workspace import Workspace


def test_an_agents_record_holds_its_defaults_and_an_option_is_the_field_it_changed(tmp_path):
    default = config_record(method_policy(Workspace(), method="rgbgrasp"))
    assert default == json.loads(json.dumps(default))  # plain JSON
    assert default["reconstructor"]["nerf_config"]["trainer"]["steps"] == 300
    assert default == config_record(method_policy(Workspace(), method="rgbgrasp"))
    fewer = method_policy(
        Workspace(), method="rgbgrasp", reconstructor_options={"trainer.steps": 200}
    )
    assert record_differences(default, config_record(fewer)) == [
        "reconstructor.nerf_config.trainer.steps: 300 -> 200"
    ]
    margin = method_policy(Workspace(), method="rgbgrasp", detector_options={"palm_margin": 0.006})
    assert record_differences(default, config_record(margin)) == [
        "detector.config.palm_margin: 0.004 -> 0.006"
    ]
    cached = method_policy(
        Workspace(), method="rgbgrasp", reconstructor_options={"fit_cache": str(tmp_path)}
    )
    cached.detector.last_counts = {"rays": 12}  # what a detection counted
    assert record_sha256(config_record(cached)) == record_sha256(default)


def test_weights_count_by_their_values_and_cycles_end():
    torch.manual_seed(0)
    net = torch.nn.Linear(3, 2)
    same = torch.nn.Linear(3, 2)
    same.load_state_dict(net.state_dict())
    assert config_record(net) == config_record(same)
    with torch.no_grad():
        same.weight[0, 0] += 1e-6
    assert config_record(net)["sha256"] != config_record(same)["sha256"]

    class Node:
        def __init__(self) -> None:
            self.size = 2
            self.me = self

    record = config_record(Node())
    assert record["size"] == 2 and record["me"] == {"class": record["class"]}


def test_differences_name_absent_keys():
    assert record_differences({"a": 1}, {"a": 1, "b": {"c": 2}}) == ['b: (absent) -> {"c": 2}']
    assert record_differences({"a": [1, 2]}, {"a": [1, 3]}) == ["a: [1, 2] -> [1, 3]"]


def test_a_setting_whose_default_changed_what_the_code_did_is_a_difference():
    """A record made before `NerfConfig.mlp_backend` existed (PyTorch's MLPs then) against the
    default now (the fused kernel): a difference, not an added setting; the setting at what the
    code did before is merely added."""
    new = config_record(method_policy(Workspace(), method="rgbgrasp"))
    old = json.loads(json.dumps(new))
    del old["reconstructor"]["nerf_config"]["mlp_backend"]
    added: list[str] = []
    assert record_differences(old, new, added=added) == [
        'reconstructor.nerf_config.mlp_backend: (absent: "torch" before the setting existed) '
        '-> "auto"'
    ]
    as_before = config_record(
        method_policy(
            Workspace(), method="rgbgrasp", reconstructor_options={"mlp_backend": "torch"}
        )
    )
    assert record_differences(old, as_before, added=added) == []
    assert added == ['reconstructor.nerf_config.mlp_backend: "torch"']


def test_a_setting_removed_at_what_the_code_now_does_is_no_difference():
    """A record made while `finger_margin` and `warm_start_steps` existed: at the values the code
    now always behaves as (`settings_removed`) they are no difference; at another value each
    is one, named with both; a removed key of a class that lists no such setting is one too."""
    new = config_record(method_policy(Workspace(), method="rgbgrasp"))
    old = json.loads(json.dumps(new))
    old["detector"]["config"]["finger_margin"] = 0.0
    old["reconstructor"]["warm_start_steps"] = None
    old["reconstructor"]["consensus_seeds"] = []
    old["reconstructor"]["nerf_config"]["trainer"]["change_focus_fraction"] = 0.0
    assert record_differences(old, new) == []
    old["detector"]["config"]["finger_margin"] = 0.005
    old["reconstructor"]["warm_start_steps"] = 100
    old["reconstructor"]["nerf_config"]["trainer"]["change_focus_fraction"] = 0.5
    old["hand"]["knuckle_width"] = 0.01
    assert record_differences(old, new) == [
        "detector.config.finger_margin: 0.005 -> (removed: the code now always does 0.0)",
        "hand.knuckle_width: 0.01 -> (absent)",
        "reconstructor.nerf_config.trainer.change_focus_fraction: 0.5 -> (removed: the code "
        "now always does 0.0)",
        "reconstructor.warm_start_steps: 100 -> (removed: the code now always does null)",
    ]
