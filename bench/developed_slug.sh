#!/usr/bin/env bash
# The coupled step where the paper's base case spends its hours: on the developed slug.
#
# bench_coupled's slug starts the gas on the settling bed, whose first steps are cheaper than the
# base case's (PERFORMANCE.md, "The developed slug as a benchmark"). This script measures the real
# thing and projects the base case from it:
#   1. once: the built-in slug scene (the base case) run to START seconds, which writes a
#      checkpoint at its end (~4 minutes for START = 1.0 s on the 2-core reference machine: 215 s measured);
#      kept in WORK_DIR/base and reused by later calls;
#   2. ROUNDS times: that checkpoint continued by STEPS steps (`--resume DIR --until T`) with a
#      per-step phase trace of every step;
#   3. from each trace: the median and the mean step (the mean includes the neighbour builds),
#      the median of each phase on the time loop's thread and the median end of the gas task's
#      thread; then the base case's wall time projected as
#        (the base run's wall time up to gas.start_time: the DEM-only settling, measured)
#        + (the base case's coupled steps) x (the mean step),
#      with time.end, gas.start_time and gas.coupling_interval read from the base run's scene.
# Usage: bash bench/developed_slug.sh [BUILD_DIR=build] [WORK_DIR=BUILD_DIR/developed-slug]
# Env:   THREADS (2), ROUNDS (3), STEPS (2000), START (1.0 s; must be after gas.start_time = 0.4 s
#        for the continuation to couple), BASE_END (15.0 s: the base case's time.end, for the
#        projection)
set -euo pipefail
build=${1:-build}
work=${2:-$build/developed-slug}
threads=${THREADS:-2}
rounds=${ROUNDS:-3}
steps=${STEPS:-2000}
start=${START:-1.0}
base_end=${BASE_END:-15.0}
slugflow="$build/apps/slugflow"
[[ -x $slugflow ]] || { echo "developed_slug.sh: $slugflow not found: build first (README)" >&2; exit 1; }
for v in THREADS:$threads ROUNDS:$rounds STEPS:$steps; do
  [[ ${v#*:} =~ ^[1-9][0-9]*$ ]] || { echo "developed_slug.sh: ${v%%:*} = ${v#*:}: allowed: a positive integer" >&2; exit 1; }
done

base="$work/base"
# the base run's end checkpoint, at START (a cached base run of another START is run again)
checkpoint() {
  [[ -f $base/scene.resolved.toml ]] || return 0
  local step
  step=$(python3 -c "import sys, tomllib; s = tomllib.load(open(sys.argv[1], 'rb')); \
print(round(float(sys.argv[2]) / s['time']['dt']))" "$base/scene.resolved.toml" "$start")
  ls "$base/checkpoints/$(printf 'ckpt_%012d.bin' "$step")" 2>/dev/null || true
}
if [[ ! -f $base/summary.json ]] || ! grep -q '"status": "completed"' "$base/summary.json" || [[ -z $(checkpoint) ]]; then
  echo "== the base case to t = $start s, once ($threads threads; ~4 min for 1.0 s): $base" >&2
  rm -rf "$base"
  "$slugflow" run --threads "$threads" --out "$base" --set time.end="$start" >&2
fi
ckpt=$(checkpoint)
echo "== continuing $ckpt by $steps steps, $rounds rounds" >&2

traces=()
for r in $(seq 1 "$rounds"); do
  d="$work/round_$r"
  rm -rf "$d"
  mkdir -p "$d/checkpoints"
  cp "$base/scene.resolved.toml" "$d/"
  cp "$ckpt" "$d/checkpoints/"
  until=$(python3 -c "import sys, tomllib; s = tomllib.load(open(sys.argv[1], 'rb')); \
print(repr(float(sys.argv[2]) + int(sys.argv[3]) * s['time']['dt']))" "$base/scene.resolved.toml" "$start" "$steps")
  "$slugflow" run --threads "$threads" --resume "$d" --until "$until" --trace "$d/trace.json" \
    --trace-steps "$steps" > "$d/log.txt"
  traces+=("$d/trace.json")
done

python3 - "$base" "$base_end" "${traces[@]}" <<'PY'
import collections, csv, json, statistics, sys, tomllib
base, base_end, traces = sys.argv[1], float(sys.argv[2]), sys.argv[3:]
scene = tomllib.load(open(base + "/scene.resolved.toml", "rb"))
dt, gas_start = scene["time"]["dt"], scene["gas"]["start_time"]
# the DEM-only settling, measured in the base run: the wall time per step up to its series' last
# row before the gas starts (rows every time.series_interval), times the steps before gas.start_time
with open(base + "/series.csv") as f:
    rows = [r for r in csv.DictReader(f) if r["gas_on"] == "0" and int(r["step"]) > 0]
steps_total, steps_dem_only = round(base_end / dt), round(gas_start / dt)
if not rows:
    sys.exit(f"developed_slug.sh: {base}/series.csv has no row before the gas starts")
measured_steps = int(rows[-1]["step"])
dem_only_seconds = float(rows[-1]["wall_time"]) / measured_steps * steps_dem_only
print(f"| round | median step [us] | mean step [us] | time loop's thread: drag, kick-drift, contacts, walls, "
      f"second half-kick [us] | gas task's thread ends [us] | base case ({base_end:g} s) projected |")
print("|---|---|---|---|---|---|")
for n, path in enumerate(traces, 1):
    events = [e for e in json.load(open(path))["traceEvents"] if e.get("ph") == "X"]
    by_step = collections.defaultdict(list)
    for e in events:
        by_step[e["args"]["step"]].append(e)
    durations, per_phase, other_end = [], collections.defaultdict(list), []
    for es in by_step.values():
        step = [e for e in es if e["name"] == "step"]
        if not step:
            continue
        t0, tid = step[0]["ts"], step[0]["tid"]
        durations.append(step[0]["dur"])
        if any(e["name"] == "neighbor" for e in es):
            continue  # the phases of steps without a rebuild
        kicks = sorted((e for e in es if e["name"] == "integration" and e["tid"] == tid), key=lambda e: e["ts"])
        for e in es:
            if e["tid"] == tid and e["name"] in ("drag", "contacts", "walls"):
                per_phase[e["name"]].append(e["dur"])
        if len(kicks) == 2:
            per_phase["kick_drift"].append(kicks[0]["dur"])
            per_phase["second_kick"].append(kicks[1]["dur"])
        ends = [e["ts"] + e["dur"] - t0 for e in es if e["tid"] != tid]
        if ends:
            other_end.append(max(ends))
    med = lambda v: statistics.median(v) if v else float("nan")
    mean = statistics.mean(durations)
    # (with gas.coupling_interval > 1 the traced steps mix coupled and DEM-only ones as the run does)
    later = steps_total - steps_dem_only
    projected = dem_only_seconds + later * mean * 1e-6
    chain = ", ".join(f"{med(per_phase[p]):.0f}" for p in ("drag", "kick_drift", "contacts", "walls", "second_kick"))
    print(f"| {n} | {med(durations):.1f} | {mean:.1f} | {chain} | {med(other_end):.0f} | "
          f"{projected / 3600:.2f} h ({steps_dem_only} DEM-only steps: {dem_only_seconds:.0f} s, from "
          f"{measured_steps} measured; "
          f"{later} steps after it x the mean) |")
PY
