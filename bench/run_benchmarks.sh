#!/usr/bin/env bash
# Runs the headline benchmarks, each as the median of 5 repetitions, and writes
#   OUT.json  every aggregate (mean, median, stddev, cv) of every benchmark, merged
#   OUT.md    a Markdown table of the medians, plus the ratios the issue-5 targets ask for
# and prints the table. The set:
#   bench_dem      the DEM step on the paper's settled pile (11 000; 1 and 2 threads; scalar, SIMD;
#                  half and full neighbour list; with and without the near list), and on a pile
#                  dense over a third of the channel only (uneven work, 1 and 2 threads)
#   bench_kernels  the pair kernel on the pile section, and the kernel sweep (1k-1M, dilute/dense)
#   bench_coupled  the coupled slug step and the DEM-only step on the same particles (1 and 2 threads)
#   bench_coupling the coupling's kernels, scalar reference against SIMD (drag β, lenses, the
#                  porosity stencil, the gas sampled at the particles)
#   bench_machine  the machine's own limits: FMA and add peaks, square root and division
#                  throughput, gathers and scatters, read bandwidth from L1 to memory
# Usage: bash bench/run_benchmarks.sh [BUILD_DIR=build] [OUT=bench-results.json]
# Env:   BENCH_FILTER (a --benchmark_filter for all five; default: the set above),
#        BENCH_REPETITIONS (default 5), BENCH_MIN_TIME (seconds per repetition, default 0.5)
# Takes ~20-25 minutes on the 2-core reference machine (the 1M sweep and the pile's settling).
set -euo pipefail
build=${1:-build}
out=${2:-bench-results.json}
reps=${BENCH_REPETITIONS:-5}
min_time=${BENCH_MIN_TIME:-0.5}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

run() {  # run NAME FILTER
  local name=$1 filter=${BENCH_FILTER:-$2}
  echo "== $name ($filter)" >&2
  "$build/bench/$name" --benchmark_filter="$filter" --benchmark_repetitions="$reps" \
    --benchmark_report_aggregates_only=true --benchmark_min_time="$min_time" \
    --benchmark_out="$tmp/$name.json" --benchmark_out_format=json >&2
}
run bench_dem 'BM_DemStep_SettledPile(FullList)?/(11000/)?[12]/|BM_DemStep_SettledPileFloatLaws/|BM_DemStep_SettledPileNearSkin/(0|200)/|BM_DemStep_HalfDensePile/'
run bench_kernels '.'
run bench_coupled '.'
run bench_coupling '.'
run bench_machine '.'

python3 - "$tmp" "$out" <<'PY'
import json, os, sys
tmp, out = sys.argv[1], sys.argv[2]
merged = {"context": None, "benchmarks": []}
for name in ("bench_dem", "bench_kernels", "bench_coupled", "bench_coupling", "bench_machine"):
    path = os.path.join(tmp, name + ".json")
    if os.path.getsize(path) == 0:  # a BENCH_FILTER that matches none of this binary's benchmarks
        print(f"(no {name} benchmark matches the filter)", file=sys.stderr)
        continue
    with open(path) as f:
        d = json.load(f)
    merged["context"] = merged["context"] or d["context"]
    for b in d["benchmarks"]:
        b["executable"] = name
        merged["benchmarks"].append(b)
with open(out, "w") as f:
    json.dump(merged, f, indent=1)

med = {b["run_name"]: b for b in merged["benchmarks"] if b.get("aggregate_name") == "median"}
cv = {b["run_name"]: b for b in merged["benchmarks"] if b.get("aggregate_name") == "cv"}
def fmt(v, spec):
    return "" if v is None else format(v, spec)
# Benchmarks registered with UseRealTime() carry a /real_time suffix; the others
# (the kernel sweep) are timed in CPU time.
def time_key(run):
    return "real_time" if run.endswith("/real_time") else "cpu_time"
lines = ["| benchmark | median time (µs; real, or CPU for the sweep) | cv | ns / particle(-step) | rate |", "|---|---|---|---|---|"]
for run, b in med.items():
    ns = b.get("ns_per_particle_step", b.get("ns_per_particle"))
    rate = ""
    for key, unit in (("pairs_per_s", "pairs/s"), ("particle_steps_per_s", "particle-steps/s"),
                      ("particles_per_s", "particles/s"), ("list_pairs_per_s", "pairs/s")):
        if key in b:
            rate = f"{b[key]:.3g} {unit}"
            if key == "pairs_per_s" and "contacts_per_s" in b:
                rate += f", {b['contacts_per_s']:.3g} contacts/s"
            break
    if "cells_per_s" in b:
        rate += f", {b['cells_per_s']:.3g} cells/s"
    # bench_machine: a peak in GFLOP/s, the time per instruction, or a bandwidth
    if b.get("gflops"):
        rate = f"{b['gflops']:.3g} GFLOP/s"
    if "ns_per_op" in b:
        rate += (", " if rate else "") + f"{b['ns_per_op']:.3g} ns per instruction"
    if "bytes_per_second" in b:
        rate = f"{b['bytes_per_second'] / 1e9:.3g} GB/s"
    key = time_key(run)
    c = cv.get(run, {}).get(key)
    lines.append(f"| {run} | {b[key]:.1f} | {fmt(c and 100 * c, '.1f')}{'%' if c else ''} | {fmt(ns, '.1f')} | {rate} |")

def ratio(num, den, what):
    if num in med and den in med:
        r = med[num][time_key(num)] / med[den][time_key(den)]
        lines.append(f"| ratio: {what} | {r:.2f}× | | | |")
    else:
        lines.append(f"| ratio: {what} | missing ({num if num not in med else den} not run) | | | |")
for t in ("1", "2"):
    ratio(f"BM_CoupledStep_Slug/{t}/1/real_time", f"BM_DemStep_Slug/{t}/real_time", f"coupled / DEM-only step, {t} thread(s) (target ≤ 2)")
    for s in ("0", "1"):
        ratio(f"BM_DemStep_SettledPile/11000/{t}/{s}/real_time", f"BM_DemStep_SettledPileFullList/{t}/{s}/real_time",
              f"pile step half / full list, {t} thread(s), {'SIMD' if s == '1' else 'scalar'}")
    ratio(f"BM_CoupledStep_Slug/{t}/1/real_time", f"BM_CoupledStep_SlugFullList/{t}/real_time",
          f"coupled slug step half / full list, {t} thread(s)")
    # kernels.pair_precision = "float" (AVX-512 builds only: elsewhere these rows say missing)
    ratio(f"BM_DemStep_SettledPileFloatLaws/{t}/real_time", f"BM_DemStep_SettledPile/11000/{t}/1/real_time",
          f"pile step float / double pair laws, {t} thread(s)")
    ratio(f"BM_CoupledStep_SlugFloatLaws/{t}/real_time", f"BM_CoupledStep_Slug/{t}/1/real_time",
          f"coupled slug step float / double pair laws, {t} thread(s)")
    # neighbor.near_skin: the default (200 µm) against none (the pair kernel walks the whole Verlet list)
    ratio(f"BM_DemStep_SettledPileNearSkin/200/{t}/real_time", f"BM_DemStep_SettledPileNearSkin/0/{t}/real_time",
          f"pile step with / without the near list, {t} thread(s)")
    ratio(f"BM_CoupledStep_Slug/{t}/1/real_time", f"BM_CoupledStep_SlugNoNearList/{t}/real_time",
          f"coupled slug step with / without the near list, {t} thread(s)")
for s in ("0", "1"):
    ratio(f"BM_DemStep_SettledPile/11000/1/{s}/real_time", f"BM_DemStep_SettledPile/11000/2/{s}/real_time",
          f"pile step 1 / 2 threads, {'SIMD' if s == '1' else 'scalar'} (target ≥ 1.8)")
ratio("BM_DemStep_HalfDensePile/1/real_time", "BM_DemStep_HalfDensePile/2/real_time",
      "uneven pile step 1 / 2 threads (runs of equal work)")
for n in ("1000", "10000", "100000", "1000000"):
    for p in ("dilute", "dense"):
        for arch in ("Avx512", "Avx2"):  # (a build registers the sweep of its own instruction set only)
            if f"BM_Sweep_PairSimd{arch}/{n}/{p}" in med or not any(k.startswith("BM_Sweep_PairSimd") for k in med):
                ratio(f"BM_Sweep_PairScalar/{n}/{p}", f"BM_Sweep_PairSimd{arch}/{n}/{p}",
                      f"pair kernel scalar / SIMD {arch}, {n} {p} (target ≥ 3)")
# (the lens reference /2 with GCC's vectoriser off: /0 is the reference as GCC auto-vectorises it)
for bench, scalar, what in (("BM_DragBeta", "0", "drag β"), ("BM_SphereLens", "2", "lens volumes"),
                            ("BM_MeasuringStencil", "0", "porosity stencil")):
    ratio(f"{bench}/{scalar}/real_time", f"{bench}/1/real_time", f"{what} scalar / SIMD (target ≥ 3)")
# the gas at Morton-sorted particles, as the engine samples it: by rows with AVX-512 (/2), else by gathers (/1)
for simd, how in (("2", "rows"), ("1", "gathers")):
    ratio("BM_GasSample/0/1/real_time", f"BM_GasSample/{simd}/1/real_time",
          f"gas at the particles scalar / SIMD by {how} (target ≥ 3)")
table = "\n".join(lines) + "\n"
base = out[:-5] if out.endswith(".json") else out
with open(base + ".md", "w") as f:
    f.write(table)
print(table, end="")
PY
