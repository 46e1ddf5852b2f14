#!/usr/bin/env bash
# The full-scale launches on a GPU machine, in as few calls as its time allows:
#   bash scripts/gpu_sweeps.sh OUT BUDGET_S STAGE...
# STAGE is one of
#   pilot      short launches of configs/improved.yaml at w_S = 1 (kohl_stone and significant
#              rules, 10 updates, 5 runs): does the similarity rise?
#   detprobe   scripts/gpu_probe.py on configs/paper.yaml at chunks = 1, with XLA's deterministic
#              GPU ops (the default) and without: seconds per update, and whether identical trials
#              (every run's update 0) and a repeated update give identical results. If the
#              deterministic ops cost more than 30% per update, the later stages of this and every
#              later call run without them (runs/gpu/xla_flags holds the choice; say so in perf.md)
#   detoff     the detprobe without deterministic ops only (compare with a sweep's update times)
#   chunkprobe the same at chunks = 8 (the config default), deterministic ops as chosen
#   paper      configs/paper.yaml (the paper's settings), resumed if runs/gpu/paper exists
#   paper_randomized  the same with domain randomisation while learning (randomize.enabled)
#   improved   configs/improved.yaml, resumed likewise
#   improved_c configs/improved.yaml on the MuJoCo C engine (engine: mujoco, JAX on the CPU), on the
#              machine's CPU cores, in the background beside the stages after it (the GPU ones):
#              its results are bitwise those of any thread count, a 2-core machine's included
#   randomize_c scripts/compare_randomize.py (configs/improved.yaml at w_S = 0.6, with and without
#              domain randomisation) on the MuJoCo C engine, on the CPU cores, in the background
#              like improved_c; resumed from runs/gpu/randomize
# Each sweep runs until it is done or the call's BUDGET_S (seconds since the script started) is
# spent; then it gets SIGINT, which checkpoints it, and the next call resumes it (carry runs/gpu).
# Every run directory comes back as OUT/<name>.tgz (checkpoints and its log <name>.log included).
# SWEEP_SET adds overrides to every launch, e.g. SWEEP_SET="--set chunks=1" (one batch per update:
# the one-GPU program; the default of 8 chunks is for up to 8 devices and costs a one-GPU run time).
# Compiled programs are kept in JAX's persistent cache (gpu_env.sh), so a resumed call and a sweep
# after the probe do not compile again.
set -uo pipefail
out=$1; budget=$2; shift 2
mkdir -p "$out" runs/gpu
source scripts/gpu_env.sh
[ -f runs/gpu/xla_flags ] && export XLA_FLAGS="$(cat runs/gpu/xla_flags)"
read -r -a extra <<< "${SWEEP_SET:-}"
start=$(date +%s)
left() { echo $(( budget - ($(date +%s) - start) )); }
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader > "$out/gpu.txt"
launch() {  # name, seconds, config, overrides...
  local name=$1 secs=$2 config=$3; shift 3
  local dir=runs/gpu/$name resume=()
  if [ -f "runs/gpu/$name.done" ]; then echo "$name: done in an earlier call"; return; fi
  [ -f "$dir/config.yaml" ] && resume=(--resume)
  if [ "$secs" -lt 60 ]; then echo "skip $name: ${secs}s left"; return; fi
  echo "=== $name (${secs}s) $(date -u +%H:%M:%S)"
  local ex=("${extra[@]}")
  [ "$name" = improved_c ] && ex=()  # SWEEP_SET is for the GPU sweeps; the C engine ignores chunks
  timeout -s INT -k 60 "$secs" python3 -m mjx_imitation train "$config" --out "$dir" --no-report \
      "${resume[@]}" "${ex[@]}" "$@" >> "runs/gpu/$name.log" 2>&1
  local rc=$?
  [ $rc = 0 ] && date -u +%FT%TZ > "runs/gpu/$name.done"
  echo "rc $rc ; $(tail -2 "runs/gpu/$name.log" | cut -c1-300)"
  tar czf "$out/$name.tgz" -C runs/gpu "$name" "$name.log"
}
for stage in "$@"; do
  case $stage in
    pilot)
      common=(--set sweep.w_s=[1.0] --set sweep.controls=[] --set sweep.baseline=false
              --set learning.num_updates=10 --set checkpoint_every=5)
      launch pilot_ks $(( $(left) - 30 )) configs/improved.yaml "${common[@]}"
      launch pilot_sig $(( $(left) - 30 )) configs/improved.yaml "${common[@]}" \
          --set learning.step_rule=significant --set learning.eta_deg=1.0 ;;
    detprobe)
      if [ -f runs/gpu/detprobe.done ]; then echo "detprobe: done in an earlier call"; continue; fi
      timeout "$(( $(left) - 30 ))" python3 scripts/gpu_probe.py configs/paper.yaml 1 --updates 2 \
          --out "$out/probe.jsonl"
      XLA_FLAGS=--xla_gpu_deterministic_ops=false timeout "$(( $(left) - 30 ))" \
          python3 scripts/gpu_probe.py configs/paper.yaml 1 --updates 2 --out "$out/probe.jsonl"
      python3 - "$out/probe.jsonl" <<'PY' && echo --xla_gpu_deterministic_ops=false > runs/gpu/xla_flags
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
times = [r["median_update_s"] for r in rows if "median_update_s" in r]
print("deterministic / not:", times)
sys.exit(0 if len(times) >= 2 and times[0] > 1.3 * times[1] else 1)
PY
      [ -f runs/gpu/xla_flags ] && export XLA_FLAGS="$(cat runs/gpu/xla_flags)"
      cp runs/gpu/xla_flags "$out/" 2>/dev/null; cp "$out/probe.jsonl" runs/gpu/ 2>/dev/null
      touch runs/gpu/detprobe.done ;;
    detoff)  # the probe without deterministic ops only: the sweeps' own update times are the "on"
      XLA_FLAGS=--xla_gpu_deterministic_ops=false timeout "$(( $(left) - 20 ))" \
          python3 scripts/gpu_probe.py configs/paper.yaml 1 --updates 2 --out "$out/probe.jsonl" ;;
    chunkprobe)
      timeout "$(( $(left) - 30 ))" python3 scripts/gpu_probe.py configs/paper.yaml 8 --updates 2 \
          --out "$out/probe.jsonl" ;;
    paper) launch paper $(( $(left) - 30 )) configs/paper.yaml ;;
    paper_randomized) launch paper_randomized $(( $(left) - 30 )) configs/paper.yaml \
                        --set randomize.enabled=true ;;
    improved) launch improved $(( $(left) - 30 )) configs/improved.yaml ;;
    improved_c) JAX_PLATFORMS=cpu launch improved_c $(( $(left) - 30 )) configs/improved.yaml \
                  --set engine=mujoco & ;;
    randomize_c)
      ( JAX_PLATFORMS=cpu timeout -s INT -k 60 "$(( $(left) - 30 ))" python3 scripts/compare_randomize.py \
          runs/gpu/randomize --set engine=mujoco >> runs/gpu/randomize.log 2>&1
        echo "randomize: rc $? ; $(tail -1 runs/gpu/randomize.log | cut -c1-300)"
        tar czf "$out/randomize.tgz" -C runs/gpu randomize randomize.log ) & ;;
  esac
done
wait
echo "done in $(( $(date +%s) - start ))s"
