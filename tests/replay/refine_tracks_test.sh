#!/bin/bash
# refine_tracks end to end on a dataroot whose ground truth was deleted: the synthetic
# tracker's file of the tiny dataset, a checkpoint, sample_annotation.json and instance.json
# removed, then the replay; the output is byte for byte the replay's with the annotations in
# place, passes results_check, has every box of the input, and the summary counts every car
# box as refined or as a fallback with its reason.
set -euo pipefail
make_synthetic="$1" synthetic_tracks="$2" make_checkpoint="$3" refine_tracks="$4" results_check="$5"
tmp="${TEST_TMPDIR}"
fail() { echo "FAIL: $*" >&2; exit 1; }

"$make_synthetic" --preset=tiny --seed=7 --out="$tmp/data"
"$synthetic_tracks" --dataroot="$tmp/data" --version=v1.0-synthetic-tiny --out="$tmp/tracks.json"
"$make_checkpoint" "$tmp/checkpoint.pt"
# With the ground truth still there first: the replay below, without it, must give the same bytes
# (a leak of an annotation into the refiner would show as a difference).
"$refine_tracks" --dataroot="$tmp/data" --version=v1.0-synthetic-tiny --tracking="$tmp/tracks.json" \
  --checkpoint="$tmp/checkpoint.pt" --out="$tmp/refined_with_annotations.json" > /dev/null
"$make_checkpoint" "$tmp/offline.pt" --offline car
"$refine_tracks" --offline --dataroot="$tmp/data" --version=v1.0-synthetic-tiny \
  --tracking="$tmp/tracks.json" --checkpoint="$tmp/offline.pt" \
  --out="$tmp/offline_with_annotations.json" > /dev/null
rm "$tmp/data/v1.0-synthetic-tiny/sample_annotation.json" "$tmp/data/v1.0-synthetic-tiny/instance.json"

"$refine_tracks" --dataroot="$tmp/data" --version=v1.0-synthetic-tiny --tracking="$tmp/tracks.json" \
  --checkpoint="$tmp/checkpoint.pt" --out="$tmp/refined.json" | tee "$tmp/replay.txt"
[ -f "$tmp/refined.summary.json" ] || fail "no summary"
cat "$tmp/refined.summary.json"

"$results_check" --results="$tmp/refined.json" --dataroot="$tmp/data" --version=v1.0-synthetic-tiny \
  | tee "$tmp/check.txt"
"$results_check" --results="$tmp/tracks.json" > "$tmp/check_input.txt"
# The same samples and boxes per class as the input.
diff <(grep -E '^(tracking results|  )' "$tmp/check.txt") \
     <(grep -E '^(tracking results|  )' "$tmp/check_input.txt") || fail "boxes differ from the input's"
grep -q '^0 errors' "$tmp/check.txt" || fail "results_check found errors"

# Every car box has an outcome, and some were refined, some fell back for short history.
boxes=$(grep -o '"boxes": [0-9]*' "$tmp/refined.summary.json" | grep -o '[0-9]*$')
other=$(grep -o '"other_class": [0-9]*' "$tmp/refined.summary.json" | grep -o '[0-9]*$')
refined=$(grep -o '"refined": [0-9]*' "$tmp/refined.summary.json" | head -1 | grep -o '[0-9]*$')
short=$(grep -o '"short_history": [0-9]*' "$tmp/refined.summary.json" | grep -o '[0-9]*$')
cars=$(grep -E '^  car ' "$tmp/check_input.txt" | awk '{ print $2 }')
[ "$((boxes - other))" -eq "$cars" ] || fail "$((boxes - other)) boxes replayed, the file has $cars cars"
[ "$refined" -gt 0 ] || fail "nothing refined"
[ "$short" -gt 0 ] || fail "no short-history fallback (new tracks and id switches have one)"
cmp "$tmp/refined.json" "$tmp/refined_with_annotations.json" \
  || fail "the replay differs with the annotations deleted"
# Velocities changed where refined: the files differ.
if cmp -s "$tmp/tracks.json" "$tmp/refined.json"; then fail "nothing changed"; fi

# A tracker that gives no velocity (NaN, as the devkit writes it) on boxes the refiner does not
# refine (its trucks): they pass through as NaN, and the file is still written.
sed -E 's/"velocity":\[[^]]*\],("tracking_id":"[^"]*","tracking_name":"truck")/"velocity":[NaN,NaN],\1/g' \
  "$tmp/tracks.json" > "$tmp/tracks_nan.json"
nan_in=$(grep -o '"velocity":\[NaN,NaN\]' "$tmp/tracks_nan.json" | wc -l)
[ "$nan_in" -gt 0 ] || fail "the tiny dataset's tracks have no truck to blank"
"$refine_tracks" --dataroot="$tmp/data" --version=v1.0-synthetic-tiny --tracking="$tmp/tracks_nan.json" \
  --checkpoint="$tmp/checkpoint.pt" --out="$tmp/refined_nan.json" > /dev/null ||
  fail "refine_tracks refused a file with NaN velocities on boxes it does not refine"
nan_out=$(grep -o '"velocity":\[NaN,NaN\]' "$tmp/refined_nan.json" | wc -l)
[ "$nan_out" -eq "$nan_in" ] || fail "$nan_in NaN velocities in, $nan_out out"
"$results_check" --results="$tmp/refined_nan.json" > "$tmp/check_nan.txt"
grep -q '^0 errors' "$tmp/check_nan.txt" || fail "results_check found errors in the NaN file"

# One checkpoint per class: a car model and a pedestrian model, each refining the class it was
# trained on. Its cars are the car model's alone, to the byte; the pedestrian pass replays every
# pedestrian box and only those; two models of one class are refused before any replay.
"$make_checkpoint" "$tmp/pedestrian.pt" pedestrian
"$refine_tracks" --dataroot="$tmp/data" --version=v1.0-synthetic-tiny --tracking="$tmp/tracks.json" \
  --checkpoint="$tmp/checkpoint.pt,$tmp/pedestrian.pt" --out="$tmp/per_class.json" > "$tmp/per_class.txt"
grep -q 'refining pedestrian' "$tmp/per_class.txt" || fail "no pedestrian pass: $(cat "$tmp/per_class.txt")"
pedestrians=$(grep -E '^  pedestrian ' "$tmp/check_input.txt" | awk '{ print $2 }')
[ "${pedestrians:-0}" -gt 0 ] || fail "the tiny dataset's tracks have no pedestrian"
# The second pass (the pedestrian model's) replayed every pedestrian box.
p_boxes=$(grep -o '"boxes": [0-9]*' "$tmp/per_class.summary.json" | sed -n 2p | grep -o '[0-9]*$')
p_other=$(grep -o '"other_class": [0-9]*' "$tmp/per_class.summary.json" | sed -n 2p | grep -o '[0-9]*$')
[ "$((p_boxes - p_other))" -eq "$pedestrians" ] ||
  fail "the pedestrian pass replayed $((p_boxes - p_other)) boxes, the file has $pedestrians"
# With the pedestrians' velocities blanked, the file is the car model's alone; with them, not.
blank() { sed -E 's/"velocity":\[[^]]*\],("tracking_id":"[^"]*","tracking_name":"pedestrian")/"velocity":[],\1/g' "$1"; }
cmp <(blank "$tmp/per_class.json") <(blank "$tmp/refined_with_annotations.json") ||
  fail "a box other than a pedestrian's differs from the car model's output"
if cmp -s "$tmp/per_class.json" "$tmp/refined_with_annotations.json"; then
  fail "no pedestrian refined"
fi
"$make_checkpoint" "$tmp/car2.pt" car
if "$refine_tracks" --dataroot="$tmp/data" --version=v1.0-synthetic-tiny --tracking="$tmp/tracks.json" \
    --checkpoint="$tmp/checkpoint.pt,$tmp/car2.pt" --out="$tmp/twice.json" > /dev/null 2> "$tmp/twice.txt"; then
  fail "two car models accepted"
fi
grep -q "were both trained on car" "$tmp/twice.txt" || fail "no 'both trained on car': $(cat "$tmp/twice.txt")"
[ ! -e "$tmp/twice.json" ] || fail "a refused run wrote its output"

# Whole tracks (--offline), the annotations still deleted: the same bytes as with them; every car
# box refined or kept with its reason; windows shrunk at the tracks' ends; the static split's
# attributes; the output passes results_check with the input's boxes.
"$refine_tracks" --offline --dataroot="$tmp/data" --version=v1.0-synthetic-tiny \
  --tracking="$tmp/tracks.json" --checkpoint="$tmp/offline.pt" --out="$tmp/offline.json" \
  | tee "$tmp/offline.txt"
cmp "$tmp/offline.json" "$tmp/offline_with_annotations.json" \
  || fail "the offline replay differs with the annotations deleted"
grep -q '"mode": "offline"' "$tmp/offline.summary.json" || fail "no offline summary"
grep -q 'refined from a shrunk window' "$tmp/offline.txt" || fail "no shrunk count printed"
o_boxes=$(grep -o '"boxes": [0-9]*' "$tmp/offline.summary.json" | grep -o '[0-9]*$')
o_other=$(grep -o '"other_class": [0-9]*' "$tmp/offline.summary.json" | grep -o '[0-9]*$')
o_refined=$(grep -o '"refined": [0-9]*' "$tmp/offline.summary.json" | head -1 | grep -o '[0-9]*$')
o_shrunk=$(grep -o '"shrunk": [0-9]*' "$tmp/offline.summary.json" | grep -o '[0-9]*$')
o_static=$(grep -o '"static_boxes": [0-9]*' "$tmp/offline.summary.json" | grep -o '[0-9]*$')
[ "$((o_boxes - o_other))" -eq "$cars" ] || fail "offline: $((o_boxes - o_other)) boxes, the file has $cars cars"
[ "$o_refined" -gt "$refined" ] || fail "offline refined $o_refined, online $refined: a track's first boxes have a future"
[ "$o_shrunk" -gt 0 ] || fail "no window shrunk at a track's end"
# The split: every static track's box parked (the tiny file's tracks are mostly too short to
# split; offline_refine_test has static ones), the dynamic ones moving.
parked=$( (grep -o '"attribute_name":"vehicle.parked"' "$tmp/offline.json" || true) | wc -l)
[ "$parked" -eq "$o_static" ] || fail "$parked parked boxes, $o_static boxes of static tracks"
grep -q '"attribute_name":"vehicle.moving"' "$tmp/offline.json" || fail "no moving attribute written"
"$results_check" --results="$tmp/offline.json" --dataroot="$tmp/data" --version=v1.0-synthetic-tiny \
  > "$tmp/check_offline.txt"
grep -q '^0 errors' "$tmp/check_offline.txt" || fail "results_check found errors in the offline file"
diff <(grep -E '^(tracking results|  )' "$tmp/check_offline.txt") \
     <(grep -E '^(tracking results|  )' "$tmp/check_input.txt") || fail "offline boxes differ from the input's"
# A causal checkpoint with --offline, and the offline one without it: refused, nothing written.
if "$refine_tracks" --offline --dataroot="$tmp/data" --version=v1.0-synthetic-tiny \
    --tracking="$tmp/tracks.json" --checkpoint="$tmp/checkpoint.pt" --out="$tmp/causal_offline.json" \
    > /dev/null 2> "$tmp/causal_offline.txt"; then
  fail "--offline accepted a causal checkpoint"
fi
grep -q "causal checkpoint" "$tmp/causal_offline.txt" || fail "no 'causal checkpoint': $(cat "$tmp/causal_offline.txt")"
if "$refine_tracks" --dataroot="$tmp/data" --version=v1.0-synthetic-tiny \
    --tracking="$tmp/tracks.json" --checkpoint="$tmp/offline.pt" --out="$tmp/offline_online.json" \
    > /dev/null 2> "$tmp/offline_online.txt"; then
  fail "the online replay accepted an offline checkpoint"
fi
grep -qi "offline" "$tmp/offline_online.txt" || fail "no 'offline' in: $(cat "$tmp/offline_online.txt")"
[ ! -e "$tmp/causal_offline.json" ] && [ ! -e "$tmp/offline_online.json" ] || fail "a refused run wrote"

# --scenes: one scene refines only its boxes (the others written as they were); a scene the
# dataroot lacks is refused, naming it; the split's flags need --offline.
scene=$(grep -m1 -o '"synthetic-tiny-[0-9]*"' "$tmp/data/v1.0-synthetic-tiny/scene.json" | tr -d '"')
"$refine_tracks" --offline --dataroot="$tmp/data" --version=v1.0-synthetic-tiny \
  --tracking="$tmp/tracks.json" --checkpoint="$tmp/offline.pt" --scenes="$scene" \
  --out="$tmp/one_scene.json" > /dev/null
s_other=$(grep -o '"other_class": [0-9]*' "$tmp/one_scene.summary.json" | grep -o '[0-9]*$')
s_scenes=$(grep -o '"scene": "[^"]*"' "$tmp/one_scene.summary.json" | sort -u | wc -l)
[ "$s_other" -gt "$o_other" ] || fail "--scenes=$scene wrote $s_other boxes as they were, every scene $o_other"
[ "$s_scenes" -eq 1 ] || fail "--scenes=$scene refined $s_scenes scenes"
for flags in "--offline --scenes=no-such-scene" "--scenes=no-such-scene" "--static_split=false" \
             "--static_max_displacement_m=2"; do
  # shellcheck disable=SC2086  # $flags holds flags
  if "$refine_tracks" --dataroot="$tmp/data" --version=v1.0-synthetic-tiny $flags \
      --tracking="$tmp/tracks.json" --checkpoint="$tmp/offline.pt" --out="$tmp/refused.json" \
      > /dev/null 2> "$tmp/refused.txt"; then
    fail "refine_tracks accepted $flags"
  fi
  grep -qE "no-such-scene|need --offline" "$tmp/refused.txt" || fail "$flags: $(cat "$tmp/refused.txt")"
  [ ! -e "$tmp/refused.json" ] || fail "$flags wrote an output"
done

# Two outputs on one path, or an output on the input: refused before anything is read or
# written, naming both flags; the files there stay as they were.
cp "$tmp/tracks.json" "$tmp/tracks_copy.json"
for flags in "--out=$tmp/same.json --summary=$tmp/same.json" \
             "--out=$tmp/tracks_copy.json" \
             "--out=$tmp/x.json --summary=$tmp/../$(basename "$tmp")/tracks_copy.json"; do
  # shellcheck disable=SC2086  # $flags holds two flags
  if "$refine_tracks" --dataroot="$tmp/data" --version=v1.0-synthetic-tiny \
      --tracking="$tmp/tracks_copy.json" --checkpoint="$tmp/checkpoint.pt" $flags \
      > /dev/null 2> "$tmp/same.txt"; then
    fail "refine_tracks accepted $flags"
  fi
  grep -q "name one file" "$tmp/same.txt" || fail "no 'name one file' for $flags: $(cat "$tmp/same.txt")"
  cmp -s "$tmp/tracks.json" "$tmp/tracks_copy.json" || fail "$flags changed the input"
  [ ! -e "$tmp/same.json" ] || fail "$flags wrote $tmp/same.json"
done
echo PASS
