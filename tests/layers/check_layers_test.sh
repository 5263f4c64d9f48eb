#!/usr/bin/env bash
# tools/check_layers.sh on made-up trees: downward includes pass; an include that climbs, one
# across the perception/estimation siblings and a proto import that climbs each fail, naming
# the file, the line and the include.
set -uo pipefail
check="$(cd "$(dirname "$1")" && pwd)/$(basename "$1")"
tmp="${TEST_TMPDIR:-$(mktemp -d)}/trees"
fail() { echo "FAIL: $*"; exit 1; }

tree() {  # tree DIR: a clean tree, every layer including the ones below it
  rm -rf "$1" && mkdir -p "$1"/{base,datasets/nuscenes,perception/bev,estimation,learning,experiments,tools}
  printf '#include <vector>\n#include "absl/status/status.h"\n' > "$1/base/file.h"
  printf '#include "base/file.h"\n' > "$1/datasets/nuscenes/nuscenes.h"
  printf '#include "datasets/nuscenes/nuscenes.h"\n#include "base/file.h"\n' > "$1/perception/bev/bev.h"
  printf '#include "datasets/nuscenes/nuscenes.h"\n' > "$1/estimation/track.h"
  printf '#include "perception/bev/bev.h"\n#include "estimation/track.h"\n' > "$1/learning/model.cc"
  printf 'import "datasets/nuscenes/windows.proto";\n' > "$1/experiments/experiment.proto"
  printf '#include "learning/model.h"\n#include "local.h"\n' > "$1/experiments/pipeline.cc"
  printf '#include "experiments/pipeline.h"\n' > "$1/tools/app_main.cc"
}

tree "$tmp/clean"
out=$("$check" "$tmp/clean" 2>&1) || fail "a clean tree fails: $out"
echo "$out" | grep -q "none climbs the layers" || fail "no verdict: $out"
echo "$out" | grep -q "learning -> perception (1)" || fail "the graph lacks learning -> perception: $out"

expect_fail() {  # expect_fail NAME FILE LINE-TEXT WHAT
  tree "$tmp/$1"
  printf '%s\n' "$3" >> "$tmp/$1/$2"
  out=$("$check" "$tmp/$1" 2>&1) && fail "$1 passes: $out"
  echo "$out" | grep -q "check_layers: $2:[0-9]*: .*includes $4" || fail "$1 does not name $2 and $4: $out"
  echo "$out" | grep -q "1 include(s) climb the layers" || fail "$1 counts wrong: $out"
}
expect_fail climbs base/file.h '#include "datasets/nuscenes/nuscenes.h"' "datasets/nuscenes/nuscenes.h"
expect_fail siblings perception/bev/bev.h '#include "estimation/track.h"' "estimation/track.h"
expect_fail proto datasets/nuscenes/nuscenes.h 'import "learning/learning.proto";' "learning/learning.proto"
expect_fail apps learning/model.cc '#  include "tools/app.h"' "tools/app.h"
echo PASS
