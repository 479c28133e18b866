#!/usr/bin/env bash
# One device check (issue 13): the smoke ablations on the device, every method at profile=paper for a
# few hundred iterations, and `bench perf device=...` (MVT++ bf16 throughput, model-FLOPs utilisation,
# prediction fps). No network, random init. Meant to finish in under 8 minutes on one GPU.
#
#   scripts/device-check.sh [OUT_DIR]        # OUT_DIR: else $OUT, else results/device-check
#
# Environment:
#   DEVICE=cuda|cpu   default cuda when nvidia-smi sees a GPU, else cpu. DEVICE=cpu is the same path at the
#                     smoke sizes (one ablation, 4 iterations per method, the tiny perf size): ~30 s, tested.
#   ITERATIONS=200    iterations per method of the profile=paper pass (cuda; cpu uses the smoke profile)
#   ABLATIONS="..."   the smoke ablations to run (default: every registered one on cuda, "mvt" on cpu)
#   METHODS=a,b       the methods of the paper-profile pass (default: every registered one on cuda)
#
# Writes OUT_DIR/logs/<step>.log, OUT_DIR/results/ (tracking store, tables, perf.csv), OUT_DIR/perf.csv and
# OUT_DIR/summary.tsv (step, status, seconds). Exits non-zero when a step failed, after running the rest.
set -uo pipefail

OUT_DIR=${1:-${OUT:-results/device-check}}
if [[ -z "${DEVICE:-}" ]]; then
  if command -v nvidia-smi >/dev/null 2>&1 && nvidia-smi -L >/dev/null 2>&1; then DEVICE=cuda; else DEVICE=cpu; fi
fi
mkdir -p "$OUT_DIR/logs" "$OUT_DIR/results"
OUT_DIR=$(cd "$OUT_DIR" && pwd)
RESULTS="$OUT_DIR/results"
SUMMARY="$OUT_DIR/summary.tsv"
printf 'step\tstatus\tseconds\n' >"$SUMMARY"
export MLFLOW_DISABLE_TELEMETRY=true HF_HUB_OFFLINE=1 PYTHONWARNINGS=ignore
BENCH=(python -m benchmark.commands.cli)
failed=0

step() {  # step <name> <command...>: run it, log it, record status and time
  local name=$1
  shift
  local start=$SECONDS status=ok
  echo "[device-check] $name: $*"
  if ! "$@" >"$OUT_DIR/logs/$name.log" 2>&1; then
    status=FAILED
    failed=1
    tail -n 20 "$OUT_DIR/logs/$name.log"
  fi
  printf '%s\t%s\t%s\n' "$name" "$status" "$((SECONDS - start))" | tee -a "$SUMMARY"
}

all_methods=$(ls benchmark/conf/method/ | sed 's/\.yaml$//' | paste -sd, -)
if [[ "$DEVICE" == cuda ]]; then
  ablations=${ABLATIONS:-$(ls benchmark/conf/ablation/ | sed 's/\.yaml$//' | paste -sd' ' -)}
  smoke=()
  methods=${METHODS:-$all_methods}
  # every method at the paper profile (ViT-S/16 at the dataset's size, random init), a few hundred iterations
  paper=(profile=paper "train.iterations=${ITERATIONS:-200}" n_train=16 seeds=[0] dataset=synth-mouse backbone.pretrained=false)
else
  # the same steps at the smoke sizes: one ablation of two methods (a 2D and a 3D one) on the 2-view rig;
  # the methods pass then finds those runs finished and reuses them
  ablations=${ABLATIONS:-mvt}
  methods=${METHODS:-svt,mvt_pp}
  smoke=("ablation.methods=[$methods]" dataset=synth-mouse)
  paper=(profile=smoke seeds=[0] dataset=synth-mouse)
fi
common=("results_dir=$RESULTS" "data_root=$OUT_DIR/data" train.accelerator="$DEVICE")

echo "[device-check] device=$DEVICE out=$OUT_DIR"
[[ "$DEVICE" == cuda ]] && nvidia-smi >"$OUT_DIR/logs/nvidia-smi.log" 2>&1
for ablation in $ablations; do
  step "smoke-$ablation" "${BENCH[@]}" run "ablation=$ablation" profile=smoke "${smoke[@]}" "${common[@]}"
done
step "methods-${paper[0]#profile=}" "${BENCH[@]}" run ablation=mvt "ablation.methods=[$methods]" "${paper[@]}" "${common[@]}"
step "perf-$DEVICE" "${BENCH[@]}" perf benchmarks=[device_throughput] "device=$DEVICE" "results_dir=$RESULTS"
cp "$RESULTS/perf/perf.csv" "$OUT_DIR/perf.csv" 2>/dev/null || true
column -t -s $'\t' "$SUMMARY" 2>/dev/null || cat "$SUMMARY"
exit "$failed"
