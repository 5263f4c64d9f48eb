#!/usr/bin/env bash
# Fails (exit 1) listing every #include or proto import that climbs bevel's layers (README.md's
# Layout): from a lower layer's folder to a higher one's, or across the two siblings perception
# and estimation. Each top-level folder is a layer; tests/ and third_party/ are not checked, and
# includes of no project folder (system, third-party) are left out. Prints the folders' include
# graph (arrows with their include counts). Checks the tree at $1 (default: this checkout).
#   tools/check_layers.sh [ROOT]
set -euo pipefail
root="${1:-$(cd "$(dirname "$0")/.." && pwd)}"
cd "$root"
folders=()
for f in base datasets perception estimation learning experiments tools; do
  [ -d "$f" ] && folders+=("$f")
done
[ ${#folders[@]} -gt 0 ] || { echo "check_layers: no layer folder under $root"; exit 1; }
find "${folders[@]}" -type f \( -name '*.h' -o -name '*.cc' -o -name '*.proto' \) -print0 |
  xargs -0 -r grep -HnE '^[[:space:]]*(#[[:space:]]*include|import)[[:space:]]+"[^"]+"' |
  awk -F: '
    function rank(f) {
      if (f == "base") return 0
      if (f == "datasets") return 1
      if (f == "perception" || f == "estimation") return 2  # siblings
      if (f == "learning") return 3
      if (f == "experiments") return 4
      if (f == "tools") return 5
      return -1
    }
    {
      file = $1; line = $2
      match($0, /"[^"]+"/); inc = substr($0, RSTART + 1, RLENGTH - 2)
      split(file, a, "/"); from = a[1]
      if (index(inc, "/") == 0) next  # same folder
      split(inc, b, "/"); to = b[1]
      if (rank(to) < 0) next          # not a project folder
      ++includes
      if (to != from) ++arrow[from " -> " to]
      if (rank(to) > rank(from) || (rank(to) == rank(from) && to != from)) {
        printf "check_layers: %s:%s: %s includes %s, a layer above or beside it\n", file, line, from, inc
        ++bad
      }
    }
    END {
      n = 0
      for (e in arrow) { printf "  %s (%d)\n", e, arrow[e] | "sort"; ++n }
      close("sort")
      if (bad > 0) { printf "check_layers: %d include(s) climb the layers\n", bad; exit 1 }
      printf "check_layers: %d project includes, %d folder arrows, none climbs the layers\n", includes, n
    }'
