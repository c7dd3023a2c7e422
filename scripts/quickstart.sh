#!/usr/bin/env bash
# The quickstart, from a fresh machine: builds brainsad, installs SUMO when missing, and drives
# the cautious scripted policy through scene A for three episodes, writing one CSV row per step.
# (When the sweep lands, this runs experiments/quickstart.yaml instead.)
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/brainsad/target}"
cargo build --release --locked
mkdir -p results
"$CARGO_TARGET_DIR/release/brainsad" scene rollout A --policy cautious --seed 1 --episodes 3 \
  --out results/quickstart-rollout.csv
