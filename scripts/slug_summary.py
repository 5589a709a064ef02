#!/usr/bin/env python3
"""The base-case measures of a slug run (SPEC §5) from its series.csv, as a
Markdown table beside the paper's values:

    python3 scripts/slug_summary.py OUT_DIR [T_STABLE]     # default T_STABLE = 2 s

Averages are over the rows with t > T_STABLE (the paper's stable slug regime).
The slug is the largest one found by the paper's rule (cross-sections with
mean solid concentration > 0.4). The axial pressure difference P(1.00) − P(1.04)
is split by whether both points lie inside that slug, and also given on the
plateau alone (the slug's front at least 5 cm past 1.04 m and its tail at least
10 cm before 1.00 m: the paper's ~600 Pa is read off Fig. 5a's plateau, and the
ends are ramps), with the overall pressure drop at those same rows (the gas
flowrate is held through x = 0, so the drop depends on where the slug is). The slug velocity is the
least-squares slope of its front's travel (unwrapped across the period).
Standard library only.
"""
import csv
import statistics as st
import sys
from pathlib import Path


def main() -> int:
    if len(sys.argv) < 2:
        print(__doc__)
        return 1
    out = Path(sys.argv[1])
    t_stable = float(sys.argv[2]) if len(sys.argv) > 2 else 2.0
    rows = list(csv.DictReader(open(out / "series.csv")))
    num = lambda r, k: float(r[k])  # noqa: E731
    stable = [r for r in rows if num(r, "time") > t_stable]
    if len(stable) < 3:
        print(f"{out}: only {len(stable)} rows after t = {t_stable} s")
        return 1
    with_slug = [r for r in stable if num(r, "slugs") >= 1]
    t = [num(r, "time") for r in stable]
    front = [num(r, "slug_front_unwrapped") for r in stable]
    tm, fm = st.fmean(t), st.fmean(front)
    velocity = sum((a - tm) * (b - fm) for a, b in zip(t, front)) / sum((a - tm) ** 2 for a in t)
    inside, outside, plateau, drop_inside = [], [], [], []
    for r in stable:
        dp = num(r, "dp_axial_1.00_1.04")
        if num(r, "slugs") >= 1:
            tail, length = num(r, "slug_tail"), num(r, "slug_length")
            if (1.0 - tail) % 1.8 < length and (1.04 - tail) % 1.8 < length:
                inside.append(dp)
                drop_inside.append(num(r, "pressure_drop"))
                if (1.0 - tail) % 1.8 >= 0.10 and length - (1.04 - tail) % 1.8 >= 0.05:
                    plateau.append(dp)
                continue
        outside.append(dp)
    on = [r for r in rows if num(r, "gas_on") > 0]
    wall_per_s = (num(rows[-1], "wall_time") - num(on[0], "wall_time")) / (num(rows[-1], "time") - num(on[0], "time"))
    conc = [num(r, "slug_concentration") for r in with_slug]
    length = [num(r, "slug_length") for r in with_slug]
    dp = [num(r, "pressure_drop") for r in stable]
    mpv = st.fmean(num(r, "slug_mean_particle_velocity") for r in with_slug)
    forces = {k: st.fmean(num(r, f"slug_{k}_force_over_weight") for r in with_slug) for k in ("fluid", "wall", "particle")}
    print(f"{out}: t = {t_stable}–{rows[-1]['time']} s ({len(stable)} rows, a slug in {len(with_slug)})\n")
    print("| measure | slugflow | paper |")
    print("|---|---|---|")
    print(f"| slug solid concentration | {st.fmean(conc):.3f} (sd {st.pstdev(conc):.3f}) | 0.555 (experiment 0.54) |")
    print(f"| slug length | {st.fmean(length):.3f} m (sd {st.pstdev(length):.3f}) | time average reported (Fig. 7) |")
    print(f"| slug velocity (front travel) | {velocity:.3f} m/s | Fig. 7 |")
    print(f"| axial ΔP(1.00–1.04 m), slug there | {st.fmean(inside):.0f} Pa (median {st.median(inside):.0f}, {len(inside)} rows) | ≈ 600 Pa |")
    if plateau:
        print(f"| axial ΔP(1.00–1.04 m), plateau (front ≥ 5 cm past, tail ≥ 10 cm before) | {st.fmean(plateau):.0f} Pa (median {st.median(plateau):.0f}, {len(plateau)} rows) | ≈ 600 Pa |")
    print(f"| overall pressure drop at the rows with the slug there | {st.fmean(drop_inside):.0f} Pa | — |")
    print(f"| axial ΔP(1.00–1.04 m), no slug | {st.fmean(outside):.0f} Pa (median {st.median(outside):.0f}, {len(outside)} rows) | ≈ 0 |")
    print(f"| overall pressure drop | {st.fmean(dp):.0f} Pa (sd {st.pstdev(dp):.0f}) | fluctuates about a constant (Fig. 3) |")
    print(f"| radial ΔP at 1.00 m, mean abs | {st.fmean(abs(num(r, 'dp_radial_1.00')) for r in stable):.1f} Pa | significant only in a slug |")
    print(f"| solid flowrate at x = 1.0 m | {st.fmean(num(r, 'solid_flowrate_1.00') for r in stable):.3f} kg/s | 0.15 kg/s |")
    print(f"| mean particle velocity in slug / slug velocity (eq. 16) | {mpv / velocity:.2f} | approaches 0.9 at high gas velocity (Fig. 8) |")
    print(f"| axial fluid / wall / contact force over weight (eqs. 17–19) | {forces['fluid']:.3f} / {forces['wall']:.3f} / {forces['particle']:.3f} | fluid ≈ −wall, total ≈ 0 |")
    print(f"| wall time per simulated second (gas on) | {wall_per_s:.0f} s | — |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
