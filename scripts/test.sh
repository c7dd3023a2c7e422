#!/usr/bin/env bash
# The whole test suite, from a fresh machine: checks the formatting (rustfmt.toml), builds
# brainsad (release profile, the project's only profile), lints it with clippy (clippy.toml,
# warnings are errors), installs SUMO into the per-user cache when none is found, then runs
# every test (unit tests, and the integration tests against real SUMO processes).
set -euo pipefail
cd "$(dirname "$0")/.."
# A target directory outside the clone, so repeated runs on one machine are incremental.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/brainsad/target}"
# rustfmt and clippy: installed with the toolchain where rustup manages it (a no-op when present).
if command -v rustup >/dev/null; then
    rustup component add rustfmt clippy
fi
cargo fmt --all --check
cargo build --release --locked --workspace --all-targets
# The same profile and target directory as the build: after the first run only the workspace's
# crates are checked again (the first run checks every dependency once, docs/performance.md).
cargo clippy --release --locked --workspace --all-targets -- -D warnings
# Finds SUMO or installs the pinned eclipse-sumo once, before the tests run in parallel.
"$CARGO_TARGET_DIR/release/brainsad" doctor
cargo test --release --locked --workspace "$@"
