"""The hand record: one definition for the environment and the detectors."""

from __future__ import annotations

import pytest

from rgbgrasp_task.hand import PANDA_HAND, SIMULATED_PANDA_HAND, HandGeometry


def test_the_environment_builds_its_gripper_from_the_simulated_hand():
    from rgbgrasp_env.robot import HAND

    assert HAND is SIMULATED_PANDA_HAND
    assert HAND.finger_length == pytest.approx(0.087)  # 1.75x the real finger


def test_real_panda_numbers_and_validation():
    assert PANDA_HAND.max_width == 0.08
    assert PANDA_HAND.finger_length == pytest.approx(0.0462)
    with pytest.raises(ValueError):
        HandGeometry(tip_z=-0.01)
    with pytest.raises(ValueError):
        HandGeometry(palm_width=0.1)
