"""The hand record: one definition for the environment and the detectors."""

from __future__ import annotations

import pytest

from rgbgrasp_task.hand import PANDA_HAND, SIMULATED_PANDA_HAND, HandGeometry


def test_the_environment_builds_each_finger_model_s_hand():
    from rgbgrasp_env.robot import DEFAULT_FINGERS, FINGER_HANDS, FINGER_MODELS, finger_hand

    assert set(FINGER_HANDS) == set(FINGER_MODELS)
    assert finger_hand(DEFAULT_FINGERS) is PANDA_HAND  # the real Franka Hand by default
    assert finger_hand("gymnasium-robotics") is SIMULATED_PANDA_HAND
    assert SIMULATED_PANDA_HAND.finger_length == pytest.approx(0.087)  # 1.75x fingers
    with pytest.raises(ValueError, match="franka"):
        finger_hand("robotiq")


def test_real_panda_numbers_and_validation():
    assert PANDA_HAND.max_width == 0.08
    assert PANDA_HAND.finger_length == pytest.approx(0.0462)
    # The TCP 103.4 mm in front of the flange (link7 z = 0.107), the fingertips 8.8 mm beyond it:
    # finger bodies 58.4 mm in front of the flange and 53.85 mm long.
    assert PANDA_HAND.tcp_z_in_flange == pytest.approx(0.107 + 0.1034)
    assert PANDA_HAND.tip_z == pytest.approx(0.107 + 0.0584 + 0.05385 - 0.2104, abs=1e-4)
    with pytest.raises(ValueError):
        HandGeometry(tip_z=-0.01)
    with pytest.raises(ValueError):
        HandGeometry(palm_width=0.1)
    with pytest.raises(ValueError, match="pad_length"):
        HandGeometry(pad_length=0.05)  # longer than the 46.2 mm fingers
    with pytest.raises(ValueError, match="pad_length"):
        HandGeometry(pad_length=0.0)


def test_the_pads_are_where_the_finger_mesh_has_them():
    """The pad: the part of the real finger's inner face on its innermost plane, from the tip
    back; behind it the face recedes, and a real finger would not touch there."""
    from rgbgrasp_env.robot import finger_pad_length

    assert finger_pad_length() == pytest.approx(PANDA_HAND.pad_length, abs=5e-4)
    assert PANDA_HAND.pad_z == pytest.approx(PANDA_HAND.tip_z - 0.0185)
    assert PANDA_HAND.palm_z < PANDA_HAND.pad_z < 0.0  # the pads end behind the TCP
    assert SIMULATED_PANDA_HAND.pad_length == pytest.approx(1.75 * 0.0185, abs=5e-4)


def _fields(hand: HandGeometry) -> dict[str, float]:
    import dataclasses

    return dataclasses.asdict(hand)


def test_a_hand_loads_from_a_name_a_json_or_toml_file_or_an_entry_point(tmp_path):
    import json

    from rgbgrasp_task.hand import load_hand

    assert load_hand("panda") is PANDA_HAND and load_hand("simulated") is SIMULATED_PANDA_HAND
    wide = {**_fields(PANDA_HAND), "max_width": 0.1, "palm_width": 0.14}
    (tmp_path / "wide.json").write_text(json.dumps(wide))
    (tmp_path / "wide.toml").write_text("".join(f"{k} = {v}\n" for k, v in wide.items()))
    assert load_hand(str(tmp_path / "wide.json")) == HandGeometry(**wide)
    assert load_hand(str(tmp_path / "wide.toml")) == HandGeometry(**wide)
    assert load_hand("rgbgrasp_task.hand:SIMULATED_PANDA_HAND") is SIMULATED_PANDA_HAND
    assert load_hand("rgbgrasp_task.hand:HandGeometry") == HandGeometry()  # a factory is called
    assert load_hand(PANDA_HAND) is PANDA_HAND


def test_a_hand_file_must_give_every_field_and_no_other(tmp_path):
    import json

    from rgbgrasp_task.hand import load_hand

    partial = tmp_path / "partial.json"
    partial.write_text(json.dumps({"max_width": 0.085}))
    with pytest.raises(ValueError, match="missing: finger_width, .*tcp_z_in_flange"):
        load_hand(str(partial))
    typo = tmp_path / "typo.json"
    typo.write_text(json.dumps({**_fields(PANDA_HAND), "max_widht": 0.085}))
    with pytest.raises(ValueError, match="unknown: max_widht"):
        load_hand(str(typo))
    text = tmp_path / "text.json"
    text.write_text(json.dumps({**_fields(PANDA_HAND), "max_width": "85 mm"}))
    with pytest.raises(ValueError, match="max_width must be a number"):
        load_hand(str(text))
    narrow = tmp_path / "narrow.toml"
    narrow.write_text(
        "".join(f"{k} = {v}\n" for k, v in {**_fields(PANDA_HAND), "palm_width": 0.05}.items())
    )
    with pytest.raises(ValueError, match="narrow.toml: the palm must span"):
        load_hand(str(narrow))
    broken = tmp_path / "broken.toml"
    broken.write_text("max_width = = 1")
    with pytest.raises(ValueError, match="broken.toml"):
        load_hand(str(broken))
    with pytest.raises(ValueError, match="does not exist"):
        load_hand(str(tmp_path / "absent.json"))
    with pytest.raises(ValueError, match="not a HandGeometry"):
        load_hand("rgbgrasp_task.hand:HANDS")
    with pytest.raises(ValueError, match="none of"):
        load_hand("robotiq")
