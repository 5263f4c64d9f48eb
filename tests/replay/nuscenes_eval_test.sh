#!/bin/bash
# nuscenes_eval end to end with the binaries a user runs: the tiny dataset's lidar-grade
# detections and tracks scored on its val split; the output directory's files and keys; a
# file with samples beyond the split refused (and scored with --only_split_samples); an --out
# that holds a foreign file refused and left as it was.
set -euo pipefail
make_synthetic="$1" synthetic_tracks="$2" nuscenes_eval="$3"
tmp="${TEST_TMPDIR}"
fail() { echo "FAIL: $*" >&2; exit 1; }
v=v1.0-synthetic-tiny

"$make_synthetic" --preset=tiny --seed=7 --out="$tmp/data"
"$synthetic_tracks" --dataroot="$tmp/data" --version=$v --grade=lidar --detections --out="$tmp/det.json"
"$synthetic_tracks" --dataroot="$tmp/data" --version=$v --grade=lidar --out="$tmp/trk.json"
split=$(grep -o "name: \"[a-z]*\"" "$tmp/data/$v/splits.textproto" | tail -1 | cut -d'"' -f2)

# The files cover every scene: the devkit refuses them for one split, and so does the eval.
if "$nuscenes_eval" --results="$tmp/det.json" --dataroot="$tmp/data" --version=$v --split="$split" \
    --out="$tmp/eval" 2> "$tmp/err.txt"; then
  fail "a file with samples outside the split was scored"
fi
grep -q "not in the split\|missing\|is not" "$tmp/err.txt" || { cat "$tmp/err.txt"; fail "no reason given"; }
[ ! -e "$tmp/eval" ] || fail "a refused run left $tmp/eval"

"$nuscenes_eval" --results="$tmp/det.json" --dataroot="$tmp/data" --version=$v --split="$split" \
  --only_split_samples --out="$tmp/eval" | tee "$tmp/det.txt"
for f in metrics_summary.json metrics_table.md config.txt car_curves.png; do
  [ -f "$tmp/eval/$f" ] || fail "no $f"
done
for key in label_aps mean_dist_aps mean_ap label_tp_errors tp_errors tp_scores nd_score eval_time cfg meta; do
  grep -q "\"$key\"" "$tmp/eval/metrics_summary.json" || fail "metrics_summary.json has no $key"
done
grep -q '^| car |' "$tmp/det.txt" || fail "no car row"
# The lidar grade finds cars: its car AP at 2 m is well above 0.
ap2=$(grep '^| car |' "$tmp/det.txt" | awk -F'|' '{ print $7 }' | tr -d ' ')
awk -v a="$ap2" 'BEGIN { exit !(a > 0.3) }' || fail "car AP at 2 m $ap2"

# A tracking file: AAE 1, and said so.
"$nuscenes_eval" --results="$tmp/trk.json" --dataroot="$tmp/data" --version=$v --split="$split" \
  --only_split_samples --out="$tmp/eval_trk" > "$tmp/trk.txt"
grep -q "tracking file" "$tmp/trk.txt" || fail "the tracking file is not named as one"
aae=$(grep '^| car |' "$tmp/trk.txt" | awk -F'|' '{ print $14 }' | tr -d ' ')
[ "$aae" = "1.000" ] || fail "tracking AAE $aae, not 1"

# An --out holding something else is refused, untouched.
mkdir -p "$tmp/mine" && echo keep > "$tmp/mine/notes.txt"
if "$nuscenes_eval" --results="$tmp/det.json" --dataroot="$tmp/data" --version=$v --split="$split" \
    --only_split_samples --out="$tmp/mine" 2> "$tmp/err2.txt"; then
  fail "a directory with a foreign file was replaced"
fi
grep -q "notes.txt" "$tmp/err2.txt" || fail "the foreign file is not named"
[ "$(cat "$tmp/mine/notes.txt")" = keep ] && [ "$(ls "$tmp/mine")" = notes.txt ] || fail "--out was touched"
# An earlier eval directory is replaced whole.
"$nuscenes_eval" --results="$tmp/trk.json" --dataroot="$tmp/data" --version=$v --split="$split" \
  --only_split_samples --out="$tmp/eval" > /dev/null
grep -q "trk.json" "$tmp/eval/config.txt" || fail "the rerun did not replace the directory"
echo PASS
