#!/bin/bash
# A covariance model's refined tracking file through the fused tracker, end to end with the
# binaries a user runs, on a dataroot whose ground truth was deleted: refine_tracks writes a
# velocity_covariance with every refined car box (and none from a model without the head),
# fuse_tracks fuses them, and both files pass results_check with every box of the input.
set -euo pipefail
make_synthetic="$1" synthetic_tracks="$2" make_checkpoint="$3" refine_tracks="$4" results_check="$5"
fuse_tracks="$6"
tmp="${TEST_TMPDIR}"
fail() { echo "FAIL: $*" >&2; exit 1; }
D=(--dataroot="$tmp/data" --version=v1.0-synthetic-tiny)

"$make_synthetic" --preset=tiny --seed=7 --out="$tmp/data"
"$synthetic_tracks" "${D[@]}" --out="$tmp/tracks.json"
rm "$tmp/data/v1.0-synthetic-tiny/sample_annotation.json" "$tmp/data/v1.0-synthetic-tiny/instance.json"
"$make_checkpoint" "$tmp/covariance.pt" --uncertainty
"$make_checkpoint" "$tmp/plain.pt"
"$refine_tracks" "${D[@]}" --tracking="$tmp/tracks.json" --checkpoint="$tmp/covariance.pt" \
  --out="$tmp/refined.json" > /dev/null
"$refine_tracks" "${D[@]}" --tracking="$tmp/tracks.json" --checkpoint="$tmp/plain.pt" \
  --out="$tmp/refined_plain.json" > /dev/null
refined=$(grep -o '"refined": [0-9]*' "$tmp/refined.summary.json" | head -1 | grep -o '[0-9]*$')
with_cov=$(grep -o '"velocity_covariance":\[' "$tmp/refined.json" | wc -l)
[ "$refined" -gt 0 ] || fail "nothing refined"
[ "$with_cov" -eq "$refined" ] || fail "$refined boxes refined, $with_cov with a covariance"
if grep -q velocity_covariance "$tmp/refined_plain.json"; then
  fail "a model without a covariance head wrote covariances"
fi

"$fuse_tracks" "${D[@]}" --tracking="$tmp/refined.json" --out="$tmp/fused.json" | tee "$tmp/fuse.txt"
"$fuse_tracks" "${D[@]}" --tracking="$tmp/refined.json" --centres_only --out="$tmp/centres.json" \
  > "$tmp/centres.txt"
"$fuse_tracks" "${D[@]}" --tracking="$tmp/refined_plain.json" --out="$tmp/fused_plain.json" \
  > /dev/null 2> "$tmp/fuse_plain.err"
grep -q "no box carried a velocity_covariance" "$tmp/fuse_plain.err" \
  || fail "no warning for a file without covariances: $(cat "$tmp/fuse_plain.err")"
# Every box fused, the refined ones with their velocity; centres only, none.
boxes=$(grep -o '"tracking_id"' "$tmp/tracks.json" | wc -l)
grep -q "^fuse_tracks: $boxes boxes fused ($refined with a velocity measurement)" "$tmp/fuse.txt" \
  || fail "expected $boxes boxes, $refined with a velocity: $(cat "$tmp/fuse.txt")"
grep -q "^fuse_tracks: $boxes boxes fused (0 with a velocity measurement)" "$tmp/centres.txt" \
  || fail "centres only used velocities: $(cat "$tmp/centres.txt")"
[ "$(grep -o '"velocity_covariance":\[' "$tmp/fused.json" | wc -l)" -eq "$boxes" ] \
  || fail "not every fused box has the filter's covariance"
for f in refined fused centres; do
  "$results_check" --results="$tmp/$f.json" "${D[@]}" > "$tmp/check_$f.txt"
  grep -q '^0 errors' "$tmp/check_$f.txt" || fail "results_check found errors in $f.json"
done
# The refined velocities changed the fused track: the two fused files differ.
if cmp -s "$tmp/fused.json" "$tmp/centres.json"; then fail "the velocities changed nothing"; fi
# A larger centre noise trusts the centres less: the fused velocities change. A scale that is
# not a positive number is refused.
"$fuse_tracks" "${D[@]}" --tracking="$tmp/refined.json" --centre_noise_scale=16 \
  --out="$tmp/fused_16.json" > /dev/null
if cmp -s "$tmp/fused.json" "$tmp/fused_16.json"; then fail "--centre_noise_scale changed nothing"; fi
"$fuse_tracks" "${D[@]}" --tracking="$tmp/refined.json" --centre_noise_scale=0 \
  --out="$tmp/fused_0.json" 2> "$tmp/scale.err" && fail "--centre_noise_scale=0 was accepted"
grep -q "centre_noise_scale" "$tmp/scale.err" || fail "the error names no flag: $(cat "$tmp/scale.err")"
[ ! -e "$tmp/fused_0.json" ] || fail "a refused scale wrote an output"
# Offline: Kalman + RTS over whole tracks, centres only; with the velocities it is refused.
"$fuse_tracks" "${D[@]}" --tracking="$tmp/tracks.json" --centres_only --offline \
  --out="$tmp/smoothed.json" | grep -q "smoothed (offline)" || fail "no offline fusion"
"$results_check" --results="$tmp/smoothed.json" "${D[@]}" > "$tmp/check_smoothed.txt"
grep -q '^0 errors' "$tmp/check_smoothed.txt" || fail "results_check found errors in smoothed.json"
if cmp -s "$tmp/smoothed.json" "$tmp/centres.json"; then fail "smoothing changed nothing"; fi
"$fuse_tracks" "${D[@]}" --tracking="$tmp/refined.json" --offline --out="$tmp/smoothed_v.json" \
  2> "$tmp/smoothed_v.err" && fail "--offline with velocities was accepted"
grep -q "centres_only" "$tmp/smoothed_v.err" || fail "no --centres_only in: $(cat "$tmp/smoothed_v.err")"
# The same input gives the same bytes.
"$fuse_tracks" "${D[@]}" --tracking="$tmp/refined.json" --out="$tmp/fused_again.json" > /dev/null
cmp "$tmp/fused.json" "$tmp/fused_again.json" || fail "not deterministic"
# A refused input leaves no output.
"$fuse_tracks" "${D[@]}" --tracking="$tmp/tracks.json" --out="$tmp/tracks.json" 2> "$tmp/same.err" \
  && fail "--out equal to --tracking was accepted"
grep -q "tracks.json" "$tmp/same.err" || fail "the error names no file: $(cat "$tmp/same.err")"
echo PASS
