#!/bin/bash
# The example, built only against include/bevel/refiner.h and libbevel_refiner.so, runs: its
# first keyframes fall back (short history), the later ones are refined with a finite velocity
# and a prior, and a NaN point is refused with its place named. It needs no bevel library but
# the .so: readelf shows what it links.
set -euo pipefail
example="$1"
make_checkpoint="$2"
checkpoint="${TEST_TMPDIR}/checkpoint.pt"
"$make_checkpoint" "$checkpoint"
out="${TEST_TMPDIR}/out.txt"
"$example" "$checkpoint" | tee "$out"

fail() { echo "FAIL: $*" >&2; exit 1; }
needed="$(readelf -d "$example" | grep NEEDED || true)"
echo "$needed"
grep -q 'libbevel_refiner.so' <<<"$needed" || fail "the example does not link libbevel_refiner.so"
if grep -Eq 'libtorch|libc10|libprotobuf' <<<"$needed"; then
  fail "the example links LibTorch or protobuf itself"
fi
# T = 4: keyframes 0, 0.5 and 1.0 s lack history; 1.5 s on are refined.
[ "$(grep -c 'short_history' "$out")" -eq 3 ] || fail "expected 3 short_history keyframes"
[ "$(grep -c ': refined, velocity from model' "$out")" -eq 6 ] || fail "expected 6 refined keyframes"
if grep -Eq 'nan|inf' <(grep 'refined' "$out"); then fail "a refined velocity is not finite"; fi
grep -q 'prior (' "$out" || fail "refined results carry no prior"
grep -q 'a NaN point: INVALID_ARGUMENT: .*point 3 field z is not finite' "$out" ||
  fail "the NaN point was not refused with its place"
# The .so exports the public API only.
so="$(dirname "$example")/../libbevel_refiner.so"
[ -f "$so" ] || fail "no $so"
exported="$(nm -D --defined-only -C "$so" | awk '{ $1 = ""; $2 = ""; print }')"
if grep -v 'bevel::refiner::' <<<"$exported" | grep -q 'bevel::'; then
  fail "libbevel_refiner.so exports bevel internals"
fi
grep -q 'bevel::refiner::Refiner::Create' <<<"$exported" || fail "Create is not exported"
echo PASS
