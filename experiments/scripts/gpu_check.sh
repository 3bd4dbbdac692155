#!/usr/bin/env bash
# The GPU check (wgpu build, fixture logits, model bench, a timed quick ablation, the
# CUDA backend), for a machine with a GPU (run from the repository root):
#   1. build `vlia` and the model bench with `--features wgpu` (timed);
#   2. the transformers fixture's logits on wgpu (`vlia hf-logits --expect`, 1e-4);
#   3. the model bench on wgpu: `small` training and inference, then `paligemma-3b-224`
#      inference (random weights), and `small` on flex on the same machine;
#   4. the quick preset's ablation on wgpu for QUICK_SECONDS, then the samples/s of the
#      training steps it did (each run's metrics.jsonl);
#   5. `cuda`: build with `--features cuda` (Burn's CUDA backend), the model bench's
#      `small` on CUDA, the one-GPU test of experiments/tests/cuda.rs (CUDA against the
#      CPU), and, where nvidia-smi lists two GPUs or more, the two-GPU test
#      (`engine = "burn"`, NCCL, against two threads on one GPU).
# Everything goes to OUT (default gpu-check/): one log per step and summary.txt.
# Steps are named by STEPS (default "build logits bench quick cuda"); each one that fails
# is reported and the next still runs. Also works on a software Vulkan (Mesa's lavapipe),
# slowly: STEPS="build logits bench" BENCH_PRESETS=tiny64 for a dry run.
#
# Burn's CUDA backend compiles kernels through a prebuilt LLVM (cubecl-llvm) that its
# build downloads from GitHub (tracel-llvm 23.1.0-4) into
# ~/.local/share/tracel/tracel-llvm-23.1.0-4; a machine without GitHub access needs that
# folder copied in from one that has built it (and ~/.cache/tracel, the archive).
set -uo pipefail

# An absolute path, since some steps run in a crate's folder.
OUT=$(mkdir -p "${OUT:-gpu-check}" && cd "${OUT:-gpu-check}" && pwd)
STEPS=${STEPS:-build logits bench quick cuda}
BENCH_PRESETS=${BENCH_PRESETS:-small paligemma-3b-224}
QUICK_SECONDS=${QUICK_SECONDS:-180}
TARGET=${CARGO_TARGET_DIR:-target}
SUMMARY="$OUT/summary.txt"
: > "$SUMMARY"

note() { echo "$*" | tee -a "$SUMMARY"; }
# step NAME COMMAND...: runs COMMAND with its output in OUT/NAME.log, timed.
step() {
  local name=$1; shift
  local started=$SECONDS
  if "$@" > "$OUT/$name.log" 2>&1; then
    note "$name: ok in $((SECONDS - started)) s"
  else
    note "$name: FAILED (exit $?) after $((SECONDS - started)) s, see $OUT/$name.log"
    tail -n 20 "$OUT/$name.log" | tee -a "$SUMMARY"
  fi
}
wants() { [[ " $STEPS " == *" $1 "* ]]; }

note "gpu check, $(date -u '+%Y-%m-%d %H:%M UTC'), $(nproc) cores, commit $(git rev-parse --short HEAD 2>/dev/null || echo '?')"
command -v nvidia-smi > /dev/null && nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee -a "$SUMMARY"

VLIA="$TARGET/release/vlia"
if wants build; then
  step build-vlia cargo build --release -p experiments --features wgpu
  step build-bench cargo bench -p vlia-heads --features wgpu --bench model --no-run
fi
# The bench binary cargo built last (its name carries a hash).
BENCH=$(ls -t "$TARGET"/release/deps/model-* 2>/dev/null | grep -v '\.d$' | head -n 1)

if wants logits; then
  F=vlia-backbones/fixtures/tiny_paligemma
  step logits-wgpu "$VLIA" hf-logits --checkpoint "$F" --inputs "$F/inputs.safetensors" \
    --out "$OUT/logits_wgpu.safetensors" --device wgpu --expect "$F/logits.safetensors" --tolerance 1e-4
  grep -h "max |difference|" "$OUT/logits-wgpu.log" | tee -a "$SUMMARY"
fi

if wants bench; then
  for preset in $BENCH_PRESETS; do
    step "bench-$preset-wgpu" bash -c "cd vlia-heads && '$BENCH' $preset --device wgpu --json '$OUT/bench_${preset}_wgpu.json'"
    grep -hE "train step|inference" "$OUT/bench-$preset-wgpu.log" | tee -a "$SUMMARY"
  done
  step bench-small-flex bash -c "cd vlia-heads && '$BENCH' small --json '$OUT/bench_small_flex.json'"
  grep -hE "train step|inference" "$OUT/bench-small-flex.log" | tee -a "$SUMMARY"
fi

if wants quick; then
  # `timeout` ends the ablation mid-way (exit 124, counted as done); checkpoints are
  # atomic, so nothing is left half written.
  for_seconds() { timeout "$@"; local rc=$?; [[ $rc == 124 ]] || return $rc; }
  step quick-wgpu for_seconds "$QUICK_SECONDS" "$VLIA" ablate --config experiments/configs/ablation.toml \
    --device wgpu --jobs 1 --output-dir "$OUT/quick-wgpu"
  for metrics in "$OUT"/quick-wgpu/*/train/*/metrics.jsonl; do
    [[ -f $metrics ]] || continue
    # Median samples/s of the steps after the first 5 (start-up), without python.
    grep -o '"samples_per_s":[0-9.e+-]*' "$metrics" | cut -d: -f2 | tail -n +6 | sort -g |
      awk -v f="$metrics" '{v[NR] = $1} END {if (NR) printf "%s: %d timed steps, median %.1f samples/s\n", f, NR, v[int((NR + 1) / 2)]}' |
      tee -a "$SUMMARY"
  done
fi
if wants cuda; then
  LLVM_BUNDLE="${XDG_DATA_HOME:-$HOME/.local/share}/tracel/tracel-llvm-23.1.0-4"
  if [[ ! -e $LLVM_BUNDLE/.tracel-llvm-installed ]] && ! timeout 10 bash -c 'exec 3<>/dev/tcp/github.com/443' 2> /dev/null; then
    note "cuda: FAILED, not built: Burn's CUDA backend needs the LLVM bundle at $LLVM_BUNDLE (downloaded from github.com, which this machine cannot reach); copy the folder in from a machine that has built --features cuda"
  else
    step build-cuda cargo build --release -p experiments --features cuda
    step build-bench-cuda cargo bench -p vlia-heads --features cuda --bench model --no-run
    BENCH=$(ls -t "$TARGET"/release/deps/model-* 2> /dev/null | grep -v '\.d$' | head -n 1)
    step bench-small-cuda bash -c "cd vlia-heads && '$BENCH' small --device cuda --json '$OUT/bench_small_cuda.json'"
    grep -hE "train step|inference" "$OUT/bench-small-cuda.log" | tee -a "$SUMMARY"
    step test-cuda-one-gpu cargo test --release -p experiments --features cuda --test cuda -- --nocapture
    grep -h "cpu vs cuda" "$OUT/test-cuda-one-gpu.log" | tee -a "$SUMMARY"
    GPUS=$(nvidia-smi -L 2> /dev/null | grep -c '^GPU')
    if (( GPUS >= 2 )); then
      step test-cuda-two-gpus cargo test --release -p experiments --features cuda --test cuda -- --ignored --nocapture
      grep -h "vs 2 GPUs" "$OUT/test-cuda-two-gpus.log" | tee -a "$SUMMARY"
    else
      note "test-cuda-two-gpus: not run: nvidia-smi lists $GPUS GPU(s), the test needs two"
    fi
  fi
fi
note "done: $SUMMARY"
