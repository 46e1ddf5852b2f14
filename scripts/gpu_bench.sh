#!/usr/bin/env bash
# Foundation benchmarks on a GPU machine, all in one call (see docs/perf.md for the figures):
#   bash scripts/gpu_bench.sh OUTDIR [BATCH ...]
# Needs the cp312 wheels in .whl/ (installed by scripts/gpu_env.sh).
set -euo pipefail
out=${1:-/tmp/bench}; shift || true
batches=${*:-1000 6000 16000}
mkdir -p "$out"
source scripts/gpu_env.sh  # the carried wheels, PYTHONPATH
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$out/gpu.txt"
python3 -c "import jax, mujoco; print('jax', jax.__version__, jax.devices(), 'mujoco', mujoco.__version__)"
# The stock walk in MJX on the GPU (float32) next to MuJoCo C.
python3 -m mjx_imitation.cli play walk --json "$out/play_walk_mjx_gpu.json" | tail -n 12
python3 -m mjx_imitation.cli play walk --engine mujoco --json "$out/play_walk_c.json" > /dev/null
first=1
for b in $batches; do
  extra=""
  [ $first = 1 ] || extra="--no-mujoco-c"
  python3 -m mjx_imitation.cli bench --batch "$b" --seconds 1 $extra --json "$out/bench_$b.json" > /dev/null
  first=0
done
python3 - "$out" <<'PY'
import json, sys, glob
for f in sorted(glob.glob(sys.argv[1] + "/bench_*.json"), key=lambda s: int(s.split("_")[-1][:-5])):
    r = json.load(open(f))
    c = r["mujoco_c_sps"]
    print(f"batch {r['batch']:>6}: mjx.step {r['mjx_step_sps']:>12,.0f}  playback {r['playback_sps']:>12,.0f} "
          f"({100*r['playback_fraction_of_mjx_step']:.0f}%)  mujoco C {'-' if c is None else f'{c:,.0f}'}")
PY
