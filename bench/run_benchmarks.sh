#!/usr/bin/env bash
# Runs the headline DEM benchmarks (medians of 5 repetitions) and writes
# bench/results.json and a Markdown table to stdout.
set -euo pipefail
build=${1:-build}
out=${2:-bench-results.json}
"$build/bench/bench_dem" --benchmark_repetitions=5 --benchmark_report_aggregates_only=true \
  --benchmark_out="$out" --benchmark_out_format=json
python3 - "$out" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
print("| benchmark | median time (us) | ns / particle-step | rate |")
print("|---|---|---|---|")
for b in d["benchmarks"]:
    if b.get("aggregate_name") != "median":
        continue
    ns = b.get("ns_per_particle_step", "")
    rate = b.get("particle_steps_per_s") or b.get("particles_per_s") or ""
    print(f"| {b['run_name']} | {b['real_time']:.1f} | {ns if ns == '' else f'{ns:.1f}'} | {rate if rate == '' else f'{rate:.3g}/s'} |")
PY
