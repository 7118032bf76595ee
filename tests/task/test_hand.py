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
