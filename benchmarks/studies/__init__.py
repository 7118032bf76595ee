"""One-off studies behind figures in `benchmarks/results/`: each asks one question of the
clutter-removal task and answers it with the protocol's one round loop
(`rgbgrasp_env.protocol.play_round`), a policy and an observer, never a loop of its own.

- `grasp_ceiling`: the built-in detector on ground-truth clouds, whole rounds;
- `nerf_warm_start`: warm-started against from-scratch NeRFs over the observations of a round;
- `nerf_cloud_stride`: the NeRF cloud's pixel stride, on the states logged rounds decided in.
"""
