#!/usr/bin/env bash
# The GPU run of the ensemble benchmark, one command (a few minutes on one H100): throughput
# of 1e4 ... 1e6 models of the paper's IC window in float64 and in float32, with the JAX,
# Diffrax, Equinox and Optax of the machine's image (nothing to install; jaxtruck from this
# checkout). Prints two JSON objects.
set -euo pipefail
cd "$(dirname "$0")/.."
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader || true
for dtype in "" --float32; do
  python3 benchmarks/bench_ensemble.py --devices 1 --skip-window --skip-study \
    --sizes 1e4,1e5,1e6 --chunk-size 262144 $dtype
done
