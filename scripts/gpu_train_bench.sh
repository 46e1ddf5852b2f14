#!/usr/bin/env bash
# Trainer benchmark on a GPU machine (docs/perf.md): bash scripts/gpu_train_bench.sh OUTDIR [bench_train args]
set -euo pipefail
out=${1:-/tmp/bench}; shift || true
mkdir -p "$out"
source scripts/gpu_env.sh  # the carried wheels, PYTHONPATH
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
python3 scripts/bench_train.py --json "$out/bench_train.json" "$@"
# With --only-full --run-dir DIR: bring back the run's small files.
for a in "$@"; do
  if [ "${prev:-}" = "--run-dir" ]; then cp "$a"/metrics.json "$a"/config.yaml "$out"/ 2>/dev/null || true; fi
  prev=$a
done
