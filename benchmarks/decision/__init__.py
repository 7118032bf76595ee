"""The decision benchmark's parts, by concept: the run directory (`run_dir`), deciding and
verifying (`worker`), the tables (`tables`), pooling draws of one configuration over their NeRF
fits (`draws`), and replaying logged decisions on their frozen states (`replays`), which the
studies of `benchmarks.studies` build on. The command line is `benchmarks.decision_benchmark`.
"""
