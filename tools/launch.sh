#!/usr/bin/env bash
# Starts N processes of a command on this machine with torchrun's environment (RANK,
# WORLD_SIZE, LOCAL_RANK, LOCAL_WORLD_SIZE, MASTER_ADDR=127.0.0.1, MASTER_PORT), as
# `torchrun --standalone --nproc-per-node=N` does; when one fails, the others are stopped and
# the launcher exits with the failed rank's status, naming it.
#   tools/launch.sh 2 -- bazel-bin/experiments/train --config=experiments/configs/demo.textproto --out=runs/ddp
# MASTER_PORT: taken from the environment, else a free port.
set -uo pipefail
usage() { echo "usage: tools/launch.sh N -- COMMAND [ARGS...]" >&2; exit 2; }
[ $# -ge 3 ] || usage
n="$1"; shift
[[ "$n" =~ ^[0-9]+$ ]] && [ "$n" -ge 1 ] && [ "$n" -le 256 ] || { echo "launch: N must be 1..256, not '$n'" >&2; exit 2; }
[ "$1" = "--" ] || usage
shift
port="${MASTER_PORT:-}"
if [ -z "$port" ]; then
  # A free port: bind to 0 and read what the kernel chose.
  port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])' 2>/dev/null || echo $((20000 + RANDOM % 20000)))
fi
pids=()
stop_all() {
  for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null; done
  sleep 2
  for p in "${pids[@]}"; do kill -KILL "$p" 2>/dev/null; done
}
trap 'echo "launch: interrupted; stopping every rank" >&2; stop_all; exit 130' INT TERM
for ((r = 0; r < n; r++)); do
  RANK=$r LOCAL_RANK=$r WORLD_SIZE=$n LOCAL_WORLD_SIZE=$n MASTER_ADDR=127.0.0.1 MASTER_PORT=$port \
    "$@" &
  pids+=($!)
done
declare -A rank_of running
for ((r = 0; r < n; r++)); do rank_of[${pids[$r]}]=$r; running[${pids[$r]}]=1; done
status=0
while [ ${#running[@]} -gt 0 ]; do
  wait -n -p done_pid "${!running[@]}"
  rc=$?
  unset "running[$done_pid]"
  if [ "$rc" -ne 0 ]; then
    echo "launch: rank ${rank_of[$done_pid]} (pid $done_pid) exited with status $rc; stopping the others" >&2
    stop_all
    status=$rc
    break
  fi
done
exit "$status"
