# Shared by the host fault scripts (sourced): a virtual axis and the host on a vcan interface,
# in real time at a 10 ms SYNC, with an independent candump of the bus. Every wait polls for a
# condition with a time limit; none is a pass condition by itself.
#   source lib.sh AUTOSHAPER PLUGIN IFACE NAME
set -euo pipefail
autoshaper=$1 plugin=$2 iface=$3 name=$4
dir=$(mktemp -d)
va="" host="" dump=""
cleanup() {
  for p in $host $va $dump; do kill -CONT "$p" 2>/dev/null || true; kill "$p" 2>/dev/null || true; done
  [ -z "${keep_qdisc:-}" ] && tc qdisc del dev "$iface" root 2>/dev/null || true
  rm -rf "$dir"
}
trap cleanup EXIT
fail() {
  echo "$name: FAIL: $*"
  [ -f "$dir/candump.log" ] && { echo "--- independent candump, frames of other senders:"; grep -vE ' (080|[12]85|205|705|605|585|000)#' "$dir/candump.log" | tail -n 10 || true; }
  for f in "$dir"/*.txt; do
    [ -f "$f" ] && { echo "--- $f"; tail -n 40 "$f"; }
  done
  exit 1
}
ok() { echo "$name: ok: $*"; }

# matches_after FILE REGEX [AFTER_LINE=0]: FILE has a line matching REGEX (grep -E) after its
# first AFTER_LINE lines. No pipe into grep -q: under pipefail, grep -q leaving at the first
# match makes the writer die of SIGPIPE and the pipeline fail, so a long file (a candump log)
# whose match came early never matched.
matches_after() {
  [ -r "$1" ] && grep -Eq -- "$2" <(tail -n +$((${3:-0} + 1)) "$1")
}

# wait_for FILE REGEX [SECONDS=30] [AFTER_LINE=0]: polls until FILE has a line matching REGEX
# (after its first AFTER_LINE lines).
wait_for() {
  local deadline=$((SECONDS + ${3:-30}))
  until matches_after "$1" "$2" "${4:-0}"; do
    [ $SECONDS -lt "$deadline" ] || fail "no line matching '$2' in ${1##*/} within ${3:-30} s"
    sleep 0.05
  done
}

# write_config HEARTBEAT_MS MAX_MISSING_CYCLES: one axis, node 5, 10 ms SYNC.
write_config() {
  cat >"$dir/config.json" <<JSON
{ "host": { "cycle_period_s": 0.01, "heartbeat_ms": $1, "max_missing_cycles": $2 },
  "axes": [ { "node_id": 5, "counts_per_unit": 1000 } ] }
JSON
}

# write_program REPEAT: moves 0 -> 10 -> 0 mm, 0.3 s dwell; REPEAT x about 0.9 s. The runs
# that end on a fault use long programs: the fault ends them.
write_program() {
  cat >"$dir/program.json" <<JSON
{ "repeat": $1, "start_delay_s": 0.05, "axes": [ { "node_id": 5, "moves": [
  { "to": 10, "profile": "trapezoid", "velocity": 100, "acceleration": 2000, "dwell_s": 0.3 },
  { "to": 0, "profile": "trapezoid", "velocity": 100, "acceleration": 2000, "dwell_s": 0.3 } ] } ] }
JSON
}

start_candump() { # the independent peer's view of the bus, until the script ends
  candump -L "$iface" >"$dir/candump.log" &
  dump=$!
}

lines() { wc -l <"$1"; }

start_virtual_axis() {
  "$autoshaper" virtual-axis --iface "$iface" --node 5 --mode 4,0.02 --cycle-period 0.01 \
    --duration 120 >"$dir/va.txt" 2>&1 &
  va=$!
  wait_for "$dir/va.txt" '^virtual axis on'
}

# start_host RUN: the host in the background (output in RUN.txt, candump log RUN.log, events
# RUN.log.events.jsonl); waits until the axis is enabled.
start_host() {
  "$autoshaper" host --iface "$iface" --config "$dir/config.json" --plugin "$plugin" \
    --program "$dir/program.json" --log "$dir/$1.log" >"$dir/$1.txt" 2>&1 &
  host=$!
  wait_for "$dir/$1.txt" '^1 axes enabled'
}

# wait_host: the host's exit code in host_rc (it must exit within 60 s).
wait_host() {
  local deadline=$((SECONDS + 60))
  while kill -0 "$host" 2>/dev/null; do
    [ $SECONDS -lt "$deadline" ] || fail "the host did not exit within 60 s"
    sleep 0.05
  done
  host_rc=0
  wait "$host" || host_rc=$?
  host=""
}

# expect_rc RUN CODE
expect_rc() {
  [ "$host_rc" = "$2" ] || fail "$1: the host exited with $host_rc, expected $2"
}
# has FILE REGEX WHAT
has() { grep -Eq -- "$2" "$1" || fail "$3 (no line matching '$2' in ${1##*/})"; }

# A value from the host's final lines: host_value RUN REGEX (one capture group, sed -E).
host_value() { sed -nE "s#$2#\\1#p" "$dir/$1.txt" | tail -n 1; }

# moves_on RUN [MOVES=1]: waits for MOVES more moves of the virtual axis (from now), then ends
# the host's run with Ctrl-C (SIGINT: exit 0, "interrupted"). Returns 1 (host_rc set) when the
# host ended by itself first: the master stopped the axis. The injected faults take an unknown
# time to start in the emulated VM, so these runs have long programs and end this way once the
# fault is over, not at the program's end.
moves_on() {
  local n deadline
  n=$(lines "$dir/va.txt")
  deadline=$((SECONDS + 20 * ${2:-1}))
  until [ "$(tail -n +$((n + 1)) "$dir/va.txt" | grep -cE 'move [0-9]+,')" -ge "${2:-1}" ]; do
    kill -0 "$host" 2>/dev/null || { wait_host; return 1; }
    [ $SECONDS -lt "$deadline" ] || fail "$1: the axis made fewer than ${2:-1} moves in $((20 * ${2:-1})) s"
    sleep 0.05
  done
  kill -0 "$host" 2>/dev/null || fail "$1: the host ended before it was interrupted"
  kill -INT "$host"
  wait_host
  expect_rc "$1" 0
  has "$dir/$1.txt" '^interrupted: stopping the axes' "$1: the host was not running the program any more"
}

# keep_moving RUN [MOVES=1]: moves_on, and the host must not have ended by itself.
keep_moving() {
  moves_on "$@" || fail "$1: the master stopped the axis (exit $host_rc): $(grep -m1 -E '^event: .*quick-stopped' "$dir/$1.txt" || echo 'no event')"
}

# restart_virtual_axis: a fresh drive (after the master stopped the old one: it stays in quick
# stop active until a new bring-up, and a new process is the plainest way to get one).
restart_virtual_axis() {
  kill -INT "$va" 2>/dev/null || true
  wait "$va" || true
  start_virtual_axis
}

# check_steps RUN: neither the program's set-point nor the shaped one moved further in one
# cycle than the program's speed allows (write_program: 100 mm/s at 1000 counts/mm and a 10 ms
# SYNC: 1000 counts), however late the host's cycles came in the loaded VM: the program's time
# advances one period per cycle, so a stall delays the program instead of making it jump.
# Sets steps (a summary).
check_steps() {
  local step shaped
  step=$(host_value "$1" '^axis 1 .*largest step target ([0-9]+) / shaped.*')
  shaped=$(host_value "$1" '^axis 1 .*largest step target [0-9]+ / shaped ([0-9]+) counts.*')
  [ -n "$step" ] && [ -n "$shaped" ] || fail "$1: the host printed no largest steps"
  [ "$step" -le 1001 ] || fail "$1: the program's set-point moved $step counts in one cycle (its speed allows 1000)"
  [ "$shaped" -le "$step" ] || fail "$1: the shaped target jumped by $shaped counts in a cycle (program: $step)"
  steps="largest step: shaped $shaped, program $step counts (v·T = 1000)"
}

# has_all FILE WHAT PATTERN...: one line of FILE matches every (fixed-string) PATTERN (JSON keys
# come in any order).
has_all() {
  local file=$1 what=$2 lines
  shift 2
  lines=$(cat "$file")
  for p in "$@"; do lines=$(grep -F -- "$p" <<<"$lines" || true); done
  [ -n "$lines" ] || fail "$what (no line of ${file##*/} with all of: $*)"
}

# go_on_or_stop RUN: after a fault that may or may not stop the axis: either the master stops
# it (the host ends by itself with exit 4, an event saying why and the fault line), or the
# axis moves on (one more move, then Ctrl-C: exit 0). Sets verdict.
go_on_or_stop() {
  local n deadline
  n=$(lines "$dir/va.txt")
  deadline=$((SECONDS + 20))
  while kill -0 "$host" 2>/dev/null && ! matches_after "$dir/va.txt" 'move [0-9]+,' "$n"; do
    [ $SECONDS -lt $deadline ] || fail "$1: the axis neither moved on nor stopped within 20 s"
    sleep 0.05
  done
  kill -INT "$host" 2>/dev/null || true
  wait_host
  if [ "$host_rc" = 4 ]; then
    has "$dir/$1.txt" '^event: node 5 \(axis 0\): .*axis quick-stopped' "$1: exit 4 without an event saying why"
    has "$dir/$1.txt" '^fault: the master stopped axis 1' "$1: exit 4 without the fault line"
    verdict="the axis stopped: $(grep -m1 -E '^event: node 5 .*quick-stopped' "$dir/$1.txt")"
  else
    expect_rc "$1" 0
    has "$dir/$1.txt" '^interrupted: stopping the axes' "$1: exit 0 but the host was not running the program"
    verdict="the axis went on moving"
  fi
}
