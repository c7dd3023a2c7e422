#!/usr/bin/env bash
# Installs Intel MKL for brainsad's optional `mkl` cargo feature (candle's matmuls through MKL's
# sgemm instead of the gemm crate): PyPI's mkl-static (pinned; it brings intel-openmp's
# libiomp5.a) into the per-user cache, then prints the directory to give the build as MKLROOT.
# Not needed by the default build, the tests or CI. Safe to run again. Usage:
#   MKLROOT="$(bash scripts/mkl-setup.sh)" cargo build --release --features mkl
# (intel-mkl-src's build script searches $MKLROOT for libmkl_core.a and libiomp5.a; without it
# the script tries to download MKL from ghcr.io, which this project's machines cannot reach).
set -euo pipefail
version=2026.2.0
cache="${BRAINSAD_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/brainsad}"
venv="$cache/mkl-$version"
if [ ! -e "$venv/lib/libmkl_core.a" ] || [ ! -e "$venv/lib/libiomp5.a" ]; then
    python3 -m venv "$venv" >&2
    "$venv/bin/pip" install -q --disable-pip-version-check "mkl-static==$version" >&2
fi
echo "$venv"
