"""The exact reference collision check."""

from __future__ import annotations

import numpy as np

from rgbgrasp_task.grasp import Grasp
from rgbgrasp_task.hand_collision import hand_below_table, in_collision, points_in_hand


def _down(position, width=0.05) -> Grasp:
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])  # approach -z, closing -y
    pose[:3, 3] = position
    return Grasp(pose, width, 1.0)


def test_points_between_the_fingers_are_free_and_under_them_are_not():
    g = _down([0.0, 0.0, 0.05])
    between = np.array([[0.0, 0.0, 0.05], [0.0, 0.02, 0.06]])
    under_finger = np.array([[0.0, 0.03, 0.05]])  # 2.5 cm out: inside the 1.8 cm finger
    under_palm = np.array([[0.02, 0.09, 0.095]])  # 4.5 cm above the TCP, inside the casing
    assert not points_in_hand(between, g).any()
    assert points_in_hand(under_finger, g).all()
    assert points_in_hand(under_palm, g).all()
    above = np.array([[0.0, 0.03, 0.2]])  # far behind the finger: only hit on the way in
    assert not in_collision(above, g)
    assert in_collision(above, g, sweep=0.2)


def test_table_is_a_plane_below_the_fingertips():
    assert not hand_below_table(_down([0.0, 0.0, 0.02]), 0.0)
    assert hand_below_table(_down([0.0, 0.0, 0.005]), 0.0)  # tips 8.8 mm beyond the TCP
    assert in_collision(np.zeros((0, 3)), _down([0.0, 0.0, 0.005]), table_z=0.0)
