#!/usr/bin/env bash
# Builds the libFuzzer targets of tests/fuzz with --config=fuzz (clang-14, ASan, UBSan) and runs
# each on a copy of its seed corpus (tests/fuzz/corpus/<fuzzer>/), then prints its final line
# (executions, coverage, exec/s). Exits non-zero when any fuzzer finds a crash, a sanitizer
# report, a leak or a timeout; the reproducer is kept under $BEVEL_FUZZ_FINDINGS
# (default /tmp/bevel-fuzz-findings).
#
#   tools/run_fuzzers.sh                  # 30 s per fuzzer
#   tools/run_fuzzers.sh 120              # 120 s per fuzzer
#   tools/run_fuzzers.sh --runs=10000     # a fixed number of executions per fuzzer
#   tools/run_fuzzers.sh 60 table_fuzzer  # only the fuzzers named
#
# The build has an output base of its own (BEVEL_FUZZ_OUTPUT_BASE), so that switching the C++
# toolchain to clang does not throw away the workspace's GCC build, and it creates no bazel-*
# symlinks.
set -euo pipefail
cd "$(dirname "$0")/.."

usage() {
  echo "usage: $0 [seconds_per_fuzzer | --runs=N] [fuzzer ...]" >&2
  exit 2
}

ALL_FUZZERS=(table_fuzzer point_cloud_fuzzer results_fuzzer config_fuzzer checkpoint_fuzzer)
seconds=30
runs=""
fuzzers=()
for arg in "$@"; do
  case "$arg" in
    --runs=*)
      runs=${arg#--runs=}
      [[ "$runs" =~ ^[0-9]+$ ]] || usage
      ;;
    *_fuzzer) fuzzers+=("$arg") ;;
    *)
      [[ "$arg" =~ ^[0-9]+$ ]] || usage
      seconds=$arg
      ;;
  esac
done
[ ${#fuzzers[@]} -gt 0 ] || fuzzers=("${ALL_FUZZERS[@]}")
for f in "${fuzzers[@]}"; do
  [ -d "tests/fuzz/corpus/$f" ] || { echo "run_fuzzers: no fuzzer $f (no tests/fuzz/corpus/$f)" >&2; exit 2; }
done

output_base=${BEVEL_FUZZ_OUTPUT_BASE:-"${XDG_CACHE_HOME:-$HOME/.cache}/bevel-fuzz/$(pwd | md5sum | cut -c1-16)"}
findings=${BEVEL_FUZZ_FINDINGS:-/tmp/bevel-fuzz-findings}
bazel_fuzz() { bazel --output_base="$output_base" --max_idle_secs=900 "$@"; }

targets=()
for f in "${fuzzers[@]}"; do targets+=("//tests/fuzz:$f"); done
echo "run_fuzzers: building ${fuzzers[*]} with --config=fuzz"
bazel_fuzz build --config=fuzz --symlink_prefix=/ --jobs="$(nproc)" "${targets[@]}"
bin=$(bazel_fuzz info --config=fuzz bazel-bin 2>/dev/null)

# The harnesses write their files for every input: in memory (/dev/shm) when there is one.
tmp_root=${TMPDIR:-/tmp}
if [ -d /dev/shm ] && [ -w /dev/shm ]; then tmp_root=/dev/shm; fi
work=$(mktemp -d "$tmp_root/bevel-fuzz-run.XXXXXX")
trap 'rm -rf "$work"' EXIT
if [ -n "$runs" ]; then limit=("-runs=$runs"); else limit=("-max_total_time=$seconds"); fi

# LibTorch's own leaks on corrupt archives (tests/fuzz/lsan_suppressions.txt names only system
# libraries).
export LSAN_OPTIONS="suppressions=$(pwd)/tests/fuzz/lsan_suppressions.txt${LSAN_OPTIONS:+:$LSAN_OPTIONS}"

# File and line in sanitizer reports (llvm-14; addr2line otherwise).
if [ -x /usr/bin/llvm-symbolizer-14 ]; then export ASAN_SYMBOLIZER_PATH=/usr/bin/llvm-symbolizer-14; fi

status=0
for f in "${fuzzers[@]}"; do
  mkdir -p "$work/$f/corpus" "$work/$f/artifacts"
  cp tests/fuzz/corpus/"$f"/* "$work/$f/corpus/"
  echo "run_fuzzers: $f ${limit[*]} on $(ls "$work/$f/corpus" | wc -l) seed(s)"
  rc=0
  # The run's own directory is the fuzzer's cwd and TMPDIR: nothing is written elsewhere.
  (cd "$work/$f" && TMPDIR="$work/$f" "$bin/tests/fuzz/$f" "${limit[@]}" -rss_limit_mb=4096 \
    -timeout=10 -print_final_stats=1 -artifact_prefix="$work/$f/artifacts/" corpus \
    >"$work/$f/log" 2>&1) || rc=$?
  final=$(grep -E '^#[0-9]+' "$work/$f/log" | tail -1 || true)
  echo "run_fuzzers: $f: ${final:-no status line}"
  grep -E '^Done [0-9]+ runs' "$work/$f/log" | sed "s/^/run_fuzzers: $f: /" || true
  if [ "$rc" -ne 0 ]; then
    status=1
    echo "run_fuzzers: $f FAILED (exit $rc); the end of its log:" >&2
    tail -80 "$work/$f/log" >&2
    if compgen -G "$work/$f/artifacts/*" >/dev/null; then
      mkdir -p "$findings"
      for a in "$work/$f/artifacts"/*; do
        cp "$a" "$findings/$f-$(basename "$a")"
        echo "run_fuzzers: reproducer: $findings/$f-$(basename "$a")" >&2
      done
    fi
  fi
done
exit "$status"
