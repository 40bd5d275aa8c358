#!/usr/bin/env bash
# The GPU run, one command (a few minutes on one H100): throughput of 1e4 ... 1e6 models,
# float64 and float32, with the JAX, Diffrax, Equinox and Optax of the machine's image (nothing
# to install; jaxtruck from this checkout):
#   1. the paper's IC window (adaptive Tsit5, closed loop), bench_ensemble.py;
#   2. the suite's open-loop ramp steer with fixed-step RK4 (dt 0.05 s), run.py --cases
#      throughput (its CasADi rows are skipped where CasADi is not installed);
#   3. the learning environment's batched steps, with and without the gradient,
#      bench_env.py (1 024 ... 262 144 trucks);
#   4. (float64) the vector field's array form against its scalar form, bench_form.py.
# Prints seven JSON objects.
set -euo pipefail
cd "$(dirname "$0")/.."
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader || true
for dtype in "" --float32; do
  python3 benchmarks/bench_ensemble.py --devices 1 --skip-window --skip-study \
    --sizes 1e4,1e5,1e6 --chunk-size 262144 $dtype
  python3 benchmarks/run.py --devices 1 --cases throughput --sizes 1e4,1e5,1e6 \
    --chunk-size 262144 --repeats 2 $dtype
  python3 benchmarks/bench_env.py --devices 1 --sizes 1024,16384,262144 --grad-chunk 16384 \
    --repeats 2 $dtype
done
python3 benchmarks/bench_form.py --devices 1 --sizes 1e4,1e5 --chunk-size 262144 --repeats 2
