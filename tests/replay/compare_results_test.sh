#!/bin/bash
# compare_results end to end with the binaries a user runs: on the tiny dataset's val split,
# the lidar grade's tracks against the same tracks refined by a test checkpoint's car and
# pedestrian models. Each row's AVE before and after is the one nuscenes_eval gives each file alone; a
# file against itself differs by exactly 0; files of other boxes, a class the devkit does not
# know or a missing file are refused, naming why, and leave no --out.
set -euo pipefail
make_synthetic="$1" synthetic_tracks="$2" nuscenes_eval="$3" compare="$4" make_checkpoint="$5"
refine_tracks="$6"
tmp="${TEST_TMPDIR}"
fail() { echo "FAIL: $*" >&2; exit 1; }
v=v1.0-synthetic-tiny
d=(--dataroot="$tmp/data" --version=$v)

"$make_synthetic" --preset=tiny --seed=7 --out="$tmp/data"
"$synthetic_tracks" "${d[@]}" --grade=lidar --out="$tmp/lidar.json"
"$synthetic_tracks" "${d[@]}" --grade=camera --out="$tmp/camera.json"
"$make_checkpoint" "$tmp/car.pt"
"$make_checkpoint" "$tmp/pedestrian.pt" pedestrian
"$refine_tracks" "${d[@]}" --tracking="$tmp/lidar.json" --checkpoint="$tmp/car.pt,$tmp/pedestrian.pt" \
  --out="$tmp/refined.json" > /dev/null
split=$(grep -o "name: \"[a-z]*\"" "$tmp/data/$v/splits.textproto" | tail -1 | cut -d'"' -f2)

"$compare" "${d[@]}" --split="$split" --before="$tmp/lidar.json" --after="$tmp/refined.json" \
  --classes=car,pedestrian --bootstrap_resamples=200 --out="$tmp/cmp" > "$tmp/cmp.txt"
for f in report.md report.json config.txt; do [ -f "$tmp/cmp/$f" ] || fail "no $f"; done
# The class's row of the first table (the per-attribute table below it has rows of the class too).
column() { grep -m1 "^| $1 |" "$2" | awk -F'|' -v c="$3" '{ print $c }' | tr -d ' '; }
for file in lidar refined; do
  "$nuscenes_eval" --results="$tmp/$file.json" "${d[@]}" --split="$split" --only_split_samples \
    --out="$tmp/eval_$file" > "$tmp/eval_$file.txt"
done
for cls in car pedestrian; do
  want_before=$(column $cls "$tmp/eval_lidar.txt" 13)
  want_after=$(column $cls "$tmp/eval_refined.txt" 13)
  got_before=$(column $cls "$tmp/cmp/report.md" 4)
  got_after=$(column $cls "$tmp/cmp/report.md" 5)
  [ "$got_before" = "$want_before" ] || fail "$cls AVE before $got_before, nuscenes_eval $want_before"
  [ "$got_after" = "$want_after" ] || fail "$cls AVE after $got_after, nuscenes_eval $want_after"
done
[ "$(column car "$tmp/cmp/report.md" 4)" != "$(column car "$tmp/cmp/report.md" 5)" ] ||
  fail "the refiner left the car AVE as it was"
# By true attribute: the online refiner writes no attribute, so every pair has none.
grep -q "^## By true attribute" "$tmp/cmp/report.md" || fail "no per-attribute table"
awk -F'|' '/^\| car \| (vehicle|\(none)/ { if ($9 !~ /100.0 %/) bad = 1; n++ } END { exit (n == 0 || bad) }' \
  "$tmp/cmp/report.md" || fail "car rows by attribute: $(grep '^| car | vehicle' "$tmp/cmp/report.md")"

# A file against itself: every pair differs by 0, and so does its interval.
"$compare" "${d[@]}" --split="$split" --before="$tmp/lidar.json" --after="$tmp/lidar.json" \
  --classes=car --bootstrap_resamples=200 --out="$tmp/self" > /dev/null
grep -m1 "^| car |" "$tmp/self/report.md" | grep -q "0.000 \[0.000, 0.000\]" ||
  fail "a file against itself: $(grep '^| car |' "$tmp/self/report.md")"

# Refused, naming why, with no --out left behind.
if "$compare" "${d[@]}" --split="$split" --before="$tmp/lidar.json" --after="$tmp/camera.json" \
    --out="$tmp/bad" 2> "$tmp/err0.txt"; then
  fail "files of other boxes were compared"
fi
grep -q "same boxes" "$tmp/err0.txt" || fail "other boxes: $(cat "$tmp/err0.txt")"
if "$compare" "${d[@]}" --before="$tmp/lidar.json" --after="$tmp/camera.json" --classes=car,tram \
    --out="$tmp/bad" 2> "$tmp/err.txt"; then
  fail "an unknown class was scored"
fi
grep -q "tram" "$tmp/err.txt" || fail "the unknown class is not named"
if "$compare" "${d[@]}" --before="$tmp/lidar.json" --after="$tmp/none.json" --out="$tmp/bad" \
    2> "$tmp/err2.txt"; then
  fail "a missing file was scored"
fi
grep -q "none.json" "$tmp/err2.txt" || fail "the missing file is not named"
[ ! -e "$tmp/bad" ] || fail "a refused run left $tmp/bad"
echo PASS
