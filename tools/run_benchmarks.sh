#!/usr/bin/env bash
# Runs every Google Benchmark target (tag `benchmark`), optimized, one after another.
#   tools/run_benchmarks.sh                 all of them
#   tools/run_benchmarks.sh //perception/...  those under a package
# Extra arguments after -- go to each benchmark (e.g. -- --benchmark_filter=FullBev).
set -euo pipefail
cd "$(dirname "$0")/.."
scope="//..."
if [ $# -gt 0 ] && [ "$1" != "--" ]; then scope="$1"; shift; fi
[ "${1:-}" = "--" ] && shift
mapfile -t targets < <(bazel query "attr(tags, '\\bbenchmark\\b', kind(cc_binary, $scope))" 2>/dev/null)
if [ ${#targets[@]} -eq 0 ]; then echo "run_benchmarks: no benchmark targets under $scope"; exit 1; fi
bazel build -c opt "${targets[@]}"
for t in "${targets[@]}"; do
  echo "== $t"
  bin="bazel-bin/$(echo "${t#//}" | tr ':' '/')"
  "$bin" --benchmark_counters_tabular=true "$@"
done
