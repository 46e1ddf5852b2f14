#!/usr/bin/env bash
# The issue-10 GPU launches, in as few device calls as the session's GPU time allows:
#   bash scripts/gpu_sweeps.sh OUT BUDGET_S STAGE...
# STAGE is one of
#   pilot      short launches of configs/improved.yaml at w_S = 1 (kohl_stone and significant
#              rules, 10 updates, 5 runs): does the similarity rise?
#   detprobe   scripts/gpu_probe.py on configs/paper.yaml, with XLA's deterministic GPU ops (the
#              default) and without: seconds per update for 8 chunks and 1, and whether identical
#              trials (every run's update 0) and a repeated update give identical results
#   paper      configs/paper.yaml (the paper's settings), resumed if runs/gpu/paper exists
#   improved   configs/improved.yaml, resumed likewise
# Each sweep runs until it is done or the call's BUDGET_S (seconds since the script started) is
# spent; then it gets SIGINT, which checkpoints it, and the next call resumes it (carry runs/gpu).
# Every run directory comes back as OUT/<name>.tgz (checkpoints and its log <name>.log included).
set -uo pipefail
out=$1; budget=$2; shift 2
mkdir -p "$out" runs/gpu
source scripts/gpu_env.sh
start=$(date +%s)
left() { echo $(( budget - ($(date +%s) - start) )); }
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader > "$out/gpu.txt"
launch() {  # name, seconds, config, overrides...
  local name=$1 secs=$2 config=$3; shift 3
  local dir=runs/gpu/$name resume=()
  [ -f "$dir/config.yaml" ] && resume=(--resume)
  if [ "$secs" -lt 60 ]; then echo "skip $name: ${secs}s left"; return; fi
  echo "=== $name (${secs}s) $(date -u +%H:%M:%S)"
  timeout -s INT -k 60 "$secs" python3 -m mjx_imitation train "$config" --out "$dir" --no-report \
      "${resume[@]}" "$@" >> "runs/gpu/$name.log" 2>&1
  echo "rc $? ; $(tail -2 "runs/gpu/$name.log" | cut -c1-300)"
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
      timeout "$(( $(left) - 30 ))" python3 scripts/gpu_probe.py configs/paper.yaml 8,1 --out "$out/probe.jsonl"
      XLA_FLAGS=--xla_gpu_deterministic_ops=false timeout "$(( $(left) - 30 ))" \
          python3 scripts/gpu_probe.py configs/paper.yaml 8 --out "$out/probe.jsonl" ;;
    paper) launch paper $(( $(left) - 30 )) configs/paper.yaml ;;
    improved) launch improved $(( $(left) - 30 )) configs/improved.yaml ;;
  esac
done
echo "done in $(( $(date +%s) - start ))s"
