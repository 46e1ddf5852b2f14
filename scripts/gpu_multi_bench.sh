#!/usr/bin/env bash
# Multi-GPU trainer benchmark (docs/perf.md, "Multi-device"), on a machine with several GPUs:
#   bash scripts/gpu_multi_bench.sh OUTDIR [bench_multigpu args]
# e.g. the paper sweep on 1, 2 and 4 GPUs, one count per call (each call has 10 minutes):
#   bash scripts/gpu_multi_bench.sh $OUT --counts 1 --sweep
#   bash scripts/gpu_multi_bench.sh $OUT --counts 2,4 --sweep --merge docs/bench/multigpu_1.json
# Needs the cp312 wheels in .whl/ (installed by scripts/gpu_env.sh).
set -euo pipefail
out=${1:-/tmp/bench}; shift || true
mkdir -p "$out"
source scripts/gpu_env.sh  # the carried wheels, PYTHONPATH
nvidia-smi --query-gpu=index,name,memory.total --format=csv,noheader | tee "$out/gpus.txt"
python3 -c "import jax; print('jax', jax.__version__, jax.devices())"
python3 scripts/bench_multigpu.py --json "$out/bench_multigpu.json" "$@"
