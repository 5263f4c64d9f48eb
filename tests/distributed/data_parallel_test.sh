#!/bin/bash
# Data-parallel training end to end, with the binaries a user runs (docs/distributed.md):
#  1. equivalence: 1 process with batch 16 and 2 processes (tools/launch.sh) with batch 8 each,
#     the same windows in the same order, give weights equal to 1e-5 after 5 optimizer steps
#     (the last global batch is uneven: 14 windows, 8 + 6). BatchNorm statistics are per rank,
#     so the test freezes the two encoders that have BatchNorm (their statistics then stay
#     fixed), and sets dropout to 0 (each process draws its own masks).
#  2. resume: the 2-process run killed after its first committed epoch and resumed gives the
#     uninterrupted run's weights.
#  3. a killed rank: the other exits non-zero within the collective timeout, naming it; a
#     stopped (hung) rank: the other exits within the timeout.
#  4. the launcher: one rank failing stops the others and the launcher names it.
#  5. the benchmark's training on 2 ranks (a 4-scene dataset with a test split, two seeds, a
#     grade model and an ablation; the tracker-output scoring, the noise table and the
#     unfiltered paper-protocol windows):
#     it completes, rank 1 trained both seeds, rank 0 then trained a grade model (DETECTOR prior)
#     per seed and replayed the first, and a rerun keeps the finished seeds and grade models.
set -uo pipefail
make_synthetic="$1" train="$2" compare="$3" launch="$4" benchmark="$5" bench_config="$6"
tmp="${TEST_TMPDIR}"
fail() { echo "FAIL: $*" >&2; exit 1; }
"$make_synthetic" --preset=tiny --seed=7 --out="$tmp/data" > /dev/null 2>&1 || fail "generation"

config() {  # config NAME BATCH EPOCHS
  cat > "$tmp/$1.textproto" <<CONFIG
name: "data_parallel_test"
data { dataroot: "$tmp/data" version: "v1.0-synthetic-tiny" synthetic_preset: "tiny" }
windows { split_file: "splits.textproto" }
input { bev { extent_m: 100 cell_size_m: 4 } crop { size_cells: 16 cell_size_m: 1 } }
model {
  bev_stem_channels: 8 bev_stage_channels: [8, 16] bev_blocks_per_stage: 1
  bev_pool_cells: 2 bev_embed_dim: 16 crop_channels: [8, 16] crop_pool_cells: 2
  crop_embed_dim: 16 box_embed_dim: 16 transformer_ffn_dim: 32 head_hidden_dim: 32
  transformer_dropout: 0 head_dropout: 0
}
train { epochs: $3 batch_size: $2 accumulation_steps: 1 freeze: ["bev_encoder", "crop_encoder"] }
CONFIG
}
port=$((20000 + ($$ % 20000)))
export BEVEL_COLLECTIVE_TIMEOUT_S=20

echo "== 1. equivalence"
config one 16 5
config two 8 5
"$train" --config="$tmp/one.textproto" --out="$tmp/one" > "$tmp/one.log" 2>&1 || { cat "$tmp/one.log"; fail "1 process"; }
MASTER_PORT=$port "$launch" 2 -- "$train" --config="$tmp/two.textproto" --out="$tmp/two" > "$tmp/two.log" 2>&1 ||
  { cat "$tmp/two.log" "$tmp/two.rank1.log"; fail "2 processes"; }
grep -q "rank 1 of 2 (global batch 16)" "$tmp/two.rank1.log" || fail "rank 1 did not train"
"$compare" "$tmp/one/checkpoint.pt" "$tmp/two/checkpoint.pt" 1e-5 || fail "weights differ by more than 1e-5"
grep -q "steps 5 and 5" <("$compare" "$tmp/one/checkpoint.pt" "$tmp/two/checkpoint.pt" 1e-5) || fail "not 5 steps each"

echo "== 2. resume"
config long 8 60
MASTER_PORT=$((port + 1)) "$launch" 2 -- "$train" --config="$tmp/long.textproto" --out="$tmp/resumed" > "$tmp/resumed.log" 2>&1 &
launcher=$!
for _ in $(seq 600); do
  [ -f "$tmp/resumed/checkpoint.pt" ] && break
  sleep 0.1
done
[ -f "$tmp/resumed/checkpoint.pt" ] || fail "no checkpoint committed"
kill -TERM "$launcher"; wait "$launcher"
MASTER_PORT=$((port + 2)) "$launch" 2 -- "$train" --config="$tmp/long.textproto" --out="$tmp/resumed" --resume > "$tmp/resumed2.log" 2>&1 ||
  { cat "$tmp/resumed2.log"; fail "resume"; }
MASTER_PORT=$((port + 3)) "$launch" 2 -- "$train" --config="$tmp/long.textproto" --out="$tmp/straight" > "$tmp/straight.log" 2>&1 ||
  fail "uninterrupted run"
"$compare" "$tmp/straight/checkpoint.pt" "$tmp/resumed/checkpoint.pt" 1e-5 || fail "the resumed run differs"

echo "== 3. a killed rank, a hung rank"
config forever 4 100000
for signal in KILL STOP; do
  rm -rf "$tmp/f_$signal"*
  p=$((port + 10 + ${#signal}))
  RANK=0 WORLD_SIZE=2 MASTER_ADDR=127.0.0.1 MASTER_PORT=$p "$train" --config="$tmp/forever.textproto" --out="$tmp/f_$signal" > "$tmp/f_$signal.log" 2>&1 &
  r0=$!
  RANK=1 WORLD_SIZE=2 MASTER_ADDR=127.0.0.1 MASTER_PORT=$p "$train" --config="$tmp/forever.textproto" --out="$tmp/f_$signal" > /dev/null 2>&1 &
  r1=$!
  for _ in $(seq 600); do grep -q "epoch 2/" "$tmp/f_$signal.log" && break; sleep 0.1; done
  grep -q "epoch 2/" "$tmp/f_$signal.log" || { cat "$tmp/f_$signal.log"; fail "training did not start"; }
  kill -"$signal" "$r1"
  start=$(date +%s)
  wait "$r0"; rc=$?
  took=$(( $(date +%s) - start ))
  kill -KILL "$r1" 2>/dev/null; wait "$r1" 2>/dev/null
  echo "SIG$signal rank 1: rank 0 exited with status $rc after $took s: $(grep 'error' "$tmp/f_$signal.log" | tail -1)"
  [ "$rc" -ne 0 ] || fail "rank 0 exited 0"
  [ "$took" -le 30 ] || fail "rank 0 took $took s (timeout 20 s)"
  if [ "$signal" = KILL ]; then
    grep -q "rank 1 (pid $r1) has exited" "$tmp/f_$signal.log" || fail "the error does not name rank 1"
  else
    grep -q "failed (timeout 20 s)" "$tmp/f_$signal.log" || fail "no timeout error"
  fi
done

echo "== 4. the launcher"
start=$(date +%s)
MASTER_PORT=$((port + 20)) "$launch" 3 -- bash -c 'if [ "$RANK" = 1 ]; then sleep 1; exit 7; fi; sleep 120' 2> "$tmp/launch.err"
rc=$?
took=$(( $(date +%s) - start ))
cat "$tmp/launch.err"
[ "$rc" -eq 7 ] || fail "launcher exited $rc, not rank 1's 7"
[ "$took" -le 15 ] || fail "the other ranks were not stopped ($took s)"
grep -q "rank 1 (pid [0-9]*) exited with status 7" "$tmp/launch.err" || fail "the launcher does not name rank 1"

echo "== 5. the benchmark's training"
printf 'num_scenes: 4\nnum_val_scenes: 1\nnum_test_scenes: 1\n' > "$tmp/four.textproto"
"$make_synthetic" --preset=tiny --seed=7 --config="$tmp/four.textproto" --out="$tmp/four" > /dev/null 2>&1 ||
  fail "generation with a test split"
cp "$bench_config" "$tmp/bench.textproto"
cat > "$tmp/bench_small.textproto" <<CONFIG
base: "bench.textproto"
name: "data_parallel_test_benchmark"
data { dataroot: "$tmp/four" version: "v1.0-synthetic-tiny" synthetic_preset: "" }
train_seeds: [1, 2]
input { bev { extent_m: 100 cell_size_m: 4 } crop { size_cells: 16 cell_size_m: 1 } }
model {
  bev_stem_channels: 8 bev_stage_channels: [8, 16] bev_blocks_per_stage: 1
  bev_pool_cells: 2 bev_embed_dim: 16 crop_channels: [8, 16] crop_pool_cells: 2
  crop_embed_dim: 16 box_embed_dim: 16 transformer_ffn_dim: 32 head_hidden_dim: 32
}
train { epochs: 2 batch_size: 4 }
grade_models { grade: "camera" train_draws: 1 epochs: 1 }
ablations { name: "no_yaw" model { use_yaw: false } }
CONFIG
MASTER_PORT=$((port + 30)) "$launch" 2 -- "$benchmark" --config="$tmp/bench_small.textproto" --out="$tmp/bench" > "$tmp/bench.log" 2>&1 ||
  { tail -20 "$tmp/bench.log"; cat "$tmp/bench.rank1.log"; fail "the benchmark on 2 ranks"; }
for seed in 1 2; do [ -f "$tmp/bench/seed_$seed/checkpoint.pt" ] || fail "no checkpoint for seed $seed"; done
[ "$(grep -c 'rank 1 of 2 (global batch 8)' "$tmp/bench.rank1.log")" -eq 2 ] || fail "rank 1 did not train both seeds"
grep -q "residual_model_seed2" "$tmp/bench/report.md" || fail "seed 2 is not in the report"
# The grade model of every seed: trained on rank 0 alone after the seeds, the first seed's
# replayed beside the FD-prior model.
for seed in 1 2; do
  [ -f "$tmp/bench/grade_camera_seed$seed/checkpoint.pt" ] || fail "no camera grade model for seed $seed"
done
grep -q "camera grade, DETECTOR prior (trained on its tracker)" "$tmp/bench/report.md" ||
  fail "the camera grade's DETECTOR-prior replay is not in the report"
grep -q "camera grade, FD prior" "$tmp/bench/report.md" || fail "the FD-prior replay is not labelled"
# The ablation, paired with the full model; every method on the tracker's output, and the
# 2 x 2 noise table.
[ -f "$tmp/bench/ablation_no_yaw/checkpoint.pt" ] || fail "no checkpoint for the no_yaw ablation"
grep -q "^| no_yaw | .use_yaw: false. |" "$tmp/bench/report.md" || fail "the ablation is not in the report"
[ -f "$tmp/bench/tracker_camera/all/report.md" ] || fail "no report on the camera tracker's output"
grep -q "lidar_fused" "$tmp/bench/tracker_camera/all/report.md" || fail "lidar_fused is not scored on tracker output"
for seed in 1 2; do
  grep -q "^| camera tracker output (DETECTOR prior, residual_model_tracker_camera_seed$seed) | [0-9]" "$tmp/bench/report.md" ||
    fail "the noise table has no row for seed $seed's tracker-trained model"
done
# The paper-protocol test windows built again without the filter, scored both ways.
[ -f "$tmp/bench/paper_unfiltered/all/report.md" ] || fail "no report on the unfiltered windows"
grep -q "lidar_fused" "$tmp/bench/paper_unfiltered/all/report.md" || fail "lidar_fused is not scored unfiltered"
grep -q "^| box noise (FD prior, residual_model_seed2) | [0-9]" "$tmp/bench/report.md" ||
  fail "the unfiltered table has no row for seed 2"
MASTER_PORT=$((port + 31)) "$launch" 2 -- "$benchmark" --config="$tmp/bench_small.textproto" --out="$tmp/bench" > "$tmp/bench2.log" 2>&1 ||
  fail "the benchmark's rerun"
[ "$(grep -c 'not training again' "$tmp/bench2.log")" -eq 5 ] || fail "the rerun trained again"
echo PASS
