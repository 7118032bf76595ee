# Sourced by the pinned run scripts (paper_tables.sh, vgn_detector.sh): `run <dir> <benchmark
# arguments...>` starts the clutter-removal run in $RUNS/<dir>, or resumes it if it exists, with
# $WORKERS worker processes. A run longer than one sitting is continued with the same command.
RUNS="${RUNS:-benchmarks/results/runs}"
WORKERS="${WORKERS:-2}"

run() {
  local dir="$RUNS/$1"; shift
  if [ -f "$dir/config.json" ]; then
    python -m benchmarks.clutter_removal --resume "$dir" --workers "$WORKERS"
  else
    python -m benchmarks.clutter_removal "$@" --out "$dir" --workers "$WORKERS"
  fi
}
