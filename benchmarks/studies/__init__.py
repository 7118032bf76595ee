"""One-off studies behind figures in `benchmarks/results/`: each asks one question of the
clutter-removal task and answers it with the protocol's one round loop
(`rgbgrasp_env.protocol.play_round`), a policy and an observer, never a loop of its own.

- `grasp_ceiling`: the built-in detector on ground-truth clouds, whole rounds;
- `nerf_warm_start`: warm-started against from-scratch NeRFs over the observations of a round;
- `nerf_cloud_stride`: the NeRF cloud's pixel stride, on the states logged rounds decided in.

Plug-ins on the library's extension points, for the studies above and for rerunning variants
the library no longer ships (`README.md` lists where each removed option went):

- `warm_start`: a reconstructor that continues the round's previous NeRF (wraps the built-in
  one via `inner`).

On the decision benchmark's frozen states (`benchmarks.decision_benchmark`):

- `approach_contacts`: what the hand touches first when a grasp's approach fails;
- `grasp_disturbance`: how far each attempt moves the other objects, and how hard the states
  each method's rounds lead to are for ground-truth depth;
- `nerf_depth_by_material`: each NeRF depth readout against the true surfaces, by material;
- `wall_pinches`: grasps that close on a thin wall, and the thin-wall floor on those states;
- `decision_observations`: run directories of other capture settings (views, image size) side
  by side, paired by state.
"""
