"""Reconstruction quality on the environment's views: the NeRF against the true depth
(`nerf_reconstruction`) and every reconstructor side by side (`reconstruction_compare`).
"""
