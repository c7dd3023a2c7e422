#!/usr/bin/env bash
# The quickstart, from a fresh machine: builds brainsad, installs SUMO when missing, runs
# experiments/quickstart.yaml (scene A, Brain-SAD FULL and the short-term-only ablation, small
# budgets) and writes the report. Run again, it skips the completed runs.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/brainsad/target}"
cargo build --release --locked
bin="$CARGO_TARGET_DIR/release/brainsad"
"$bin" sweep experiments/quickstart.yaml
"$bin" report experiments/quickstart.yaml
echo "quickstart report: results/quickstart/report/report.md"
