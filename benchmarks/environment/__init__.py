"""Checks of the environment itself: ground-truth grasps on isolated objects
(`oracle_grasps`), which validate the grasp physics apart from any policy.
"""
