#!/usr/bin/env bash
# A paper-scale training launch on a GPU machine, small files brought back:
#   bash scripts/gpu_paper_run.sh OUTDIR [train --set overrides ...]
# e.g. bash scripts/gpu_paper_run.sh $OUT --set learning.epsilon_deg=1.0
# Needs the cp312 wheels in .whl/ (installed by scripts/gpu_env.sh).
set -euo pipefail
out=${1:-/tmp/paper_run}; shift || true
mkdir -p "$out"
source scripts/gpu_env.sh  # the carried wheels, PYTHONPATH
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$out/gpu.txt"
run=/tmp/paper_run_dir
rm -rf "$run"
python3 -m mjx_imitation.cli train configs/paper.yaml --out "$run" "$@" 2>&1 | tee "$out/train.log" | tail -40 || true
cp "$run"/metrics.json "$run"/config.yaml "$run"/report.md "$run"/*.png "$out"/ 2>/dev/null || true
