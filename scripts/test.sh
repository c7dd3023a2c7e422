#!/usr/bin/env bash
# The whole test suite, from a fresh machine: builds brainsad (release profile, the project's
# only profile), installs SUMO into the per-user cache when none is found, then runs every
# test (unit tests, and the integration tests against real SUMO processes).
set -euo pipefail
cd "$(dirname "$0")/.."
# A target directory outside the clone, so repeated runs on one machine are incremental.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/brainsad/target}"
cargo build --release --locked --workspace --all-targets
# Finds SUMO or installs the pinned eclipse-sumo once, before the tests run in parallel.
"$CARGO_TARGET_DIR/release/brainsad" doctor
cargo test --release --locked --workspace "$@"
