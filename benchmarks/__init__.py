"""The benchmarks: thin command lines over the evaluation protocol (`rgbgrasp_env.protocol`),
installed as console scripts that work from any directory.

User commands (`python -m benchmarks.<module>` from the repository root alike):
`rgbgrasp-benchmark` (`clutter_removal`), `rgbgrasp-report` (`clutter_removal_report`),
`rgbgrasp-compare` (`compare_runs`), `rgbgrasp-demo` (`demo_round`), `rgbgrasp-diagnose`
(`clutter_removal_failures`) and `rgbgrasp-decisions` (`decision_benchmark`, with the
subcommands run, report, verify and build-states). Shared by them: `policy_args` (the policy
options), `results_file` (the results shape), `help_format` (the `--help` layout) and `report/`
(tables and plots of clutter-removal runs). Grouped by what they measure: `decision/` (the
decision benchmark's parts), `speed/`, `reconstruction/`, `depth_prior/`, `environment/`, and
`studies/` (plug-ins and studies of variants); `scripts/` holds the pinned shell scripts.
Package data: `decision_states.jsonl`, the decision benchmark's frozen pool of states.
"""
