"""Tables and figures from clutter-removal run directories (the statistics themselves are the
protocol's: `rgbgrasp_env.protocol.statistics`).

- `tables`: the paper's form (`paper_form_tables`);
- `plots`: SR / DR with CI95, depth RMSE against view range, paired differences;
- `machines`: which machine logged which rounds, and the stage times of each;
- `write`: `write_report` (every table and plot under one folder) and `write_summary` (a run
  directory's own `summary*`, what `python -m benchmarks.clutter_removal` writes).

The command line is `benchmarks.clutter_removal_report`.
"""

from benchmarks.report.write import method_order, write_report, write_summary

__all__ = ["method_order", "write_report", "write_summary"]
