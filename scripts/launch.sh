#!/usr/bin/env bash
# Starts the plant, observer and controller without the executive, for people who start
# processes by hand or under their own supervisor. Same flags as the processes take.
#
#   scripts/launch.sh SCENARIO [--mode realtime|lockstep] [--strategy event|spin|hybrid]
#                     [--duration S] [--priority P] [--run-id ID] [--out DIR]
#
# The plant starts on its own (--autostart) once the others are up. Ctrl-C or SIGTERM stops
# the set in order (controller first, plant to its safe stop); the script reaps every process
# and removes the run's iceoryx2 files. Each process writes its histograms (.hgrm) and summary
# (.json) to --out; the full run report (report.json, plots) is the executive's job:
# `executive run` does all of this and more.
set -euo pipefail

here="$(cd "$(dirname "$0")/.." && pwd)"
bin="${VFX_BIN:-$here/target/release}"
[ $# -ge 1 ] || { sed -n '2,13p' "$0"; exit 2; }
scenario="$1"; shift
mode=realtime; strategy=event; duration=""; priority=""; run_id="sh$$"; out="runs/launch-$$"
while [ $# -gt 0 ]; do
  case "$1" in
    --mode) mode="$2"; shift 2 ;;
    --strategy) strategy="$2"; shift 2 ;;
    --duration) duration="$2"; shift 2 ;;
    --priority) priority="$2"; shift 2 ;;
    --run-id) run_id="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    *) echo "launch.sh: unknown flag $1" >&2; exit 2 ;;
  esac
done
for b in plant observer controller executive; do
  [ -x "$bin/$b" ] || { echo "launch.sh: $bin/$b missing; run cargo build --release" >&2; exit 2; }
done
mkdir -p "$out"
common=(--scenario "$scenario" --run-id "$run_id" --run-dir "$out" --mode "$mode" --strategy "$strategy")
[ -n "$duration" ] && common+=(--duration "$duration")
ncpu=$(nproc)
pin_plant=(); pin_other=()
if [ "$mode" = realtime ] && [ "$ncpu" -ge 2 ]; then
  pin_plant=(--cpu $((ncpu - 1))); pin_other=(--cpu 0)
fi
prio() { [ -n "$priority" ] && [ "$mode" = realtime ] && echo "--priority $(( priority - $1 ))"; true; }

pids=()
stopping=
stop() {
  stopping=1
  # Controller first; the plant then misses its torques and holds safely until it stops.
  for p in "${pids[@]:2:1}" "${pids[@]:0:1}" "${pids[@]:1:1}"; do kill -TERM "$p" 2>/dev/null || true; done
}
trap stop INT TERM

"$bin/observer" "${common[@]}" "${pin_other[@]}" $(prio 1) & pids+=($!)
"$bin/controller" "${common[@]}" "${pin_other[@]}" $(prio 2) & pids+=($!)
"$bin/plant" "${common[@]}" "${pin_plant[@]}" $(prio 0) --autostart & plant=$!
pids=("$plant" "${pids[@]}")   # plant, observer, controller
# A signal that came while the processes were being started stops them now.
[ -n "$stopping" ] && stop
echo "launch.sh: run $run_id ($mode, $strategy): plant $plant, observer ${pids[1]}, controller ${pids[2]}; output in $out"

status=0
# `wait` returns early when a trapped signal arrives; wait until the plant is really gone.
while kill -0 "$plant" 2>/dev/null; do
  status=0
  wait "$plant" || status=$?
done
# The plant's final state tells the others to finish; give them a moment, then make sure.
for p in "${pids[@]:1}"; do
  for _ in $(seq 50); do kill -0 "$p" 2>/dev/null || break; sleep 0.1; done
  kill -TERM "$p" 2>/dev/null || true
  wait "$p" || true
done
"$bin/executive" clean --run-id "$run_id" >/dev/null || true
echo "launch.sh: plant exited with $status"
exit "$status"
