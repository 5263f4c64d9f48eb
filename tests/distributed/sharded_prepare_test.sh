#!/bin/bash
# Sharded preparation: `prepare --shard=i --num_shards=3` on each of 3 "machines" fills disjoint
# parts of the shared BEV cache, and the cache and the run directory of the prepare that
# follows are byte-identical to an unsharded prepare's.
set -uo pipefail
make_synthetic="$1" prepare="$2"
tmp="${TEST_TMPDIR}"
fail() { echo "FAIL: $*" >&2; exit 1; }
"$make_synthetic" --preset=tiny --seed=7 --out="$tmp/data" > /dev/null 2>&1 || fail "generation"
config() {  # config NAME CACHE
  cat > "$tmp/$1.textproto" <<CONFIG
name: "sharded_prepare_test"
data { dataroot: "$tmp/data" version: "v1.0-synthetic-tiny" synthetic_preset: "tiny" }
windows { split_file: "splits.textproto" }
input { bev { extent_m: 100 cell_size_m: 4 } crop { size_cells: 16 cell_size_m: 1 } bev_cache_dir: "$2" }
CONFIG
}
# One config (its digest is in the outputs): the unsharded cache is moved aside before the
# shards fill the same path.
config one "$tmp/cache"
"$prepare" --config="$tmp/one.textproto" --out="$tmp/run_one" > "$tmp/one.log" 2>&1 || { cat "$tmp/one.log"; fail "unsharded"; }
mv "$tmp/cache" "$tmp/cache_one"
before=0
for shard in 0 1 2; do
  "$prepare" --config="$tmp/one.textproto" --shard=$shard --num_shards=3 | tee "$tmp/shard$shard.log" ||
    fail "shard $shard"
  [ ! -e "$tmp/run_three" ] || fail "a shard wrote a run directory"
  now=$(ls "$tmp/cache" | wc -l)
  [ "$now" -gt "$before" ] || fail "shard $shard wrote nothing"
  before=$now
done
total=$(ls "$tmp/cache_one" | wc -l)
[ "$before" -eq "$total" ] || fail "the shards wrote $before cache files, unsharded $total"
diff -r "$tmp/cache_one" "$tmp/cache" || fail "the caches differ"
"$prepare" --config="$tmp/one.textproto" --out="$tmp/run_three" > "$tmp/three.log" 2>&1 || fail "merge"
for f in config.textproto windows.pb windows_summary.txt normalization.textproto; do
  cmp "$tmp/run_one/$f" "$tmp/run_three/$f" || fail "$f differs"
done
diff -r "$tmp/cache_one" "$tmp/cache" || fail "the caches differ after the merge"
echo "PASS: $total keyframes' BEVs in 3 shards, identical to the unsharded cache and run"
