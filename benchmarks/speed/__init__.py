"""Timing benchmarks: environment steps and renders (`env_timing`), the grasp detector
(`grasp_detector_speed`), NeRF training and rendering (`nerf_speed`) and each reconstructor
(`reconstruction_speed`), each writing its table into `benchmarks/results/`.
"""
