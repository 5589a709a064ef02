#!/usr/bin/env python3
"""Plots a run's series.csv to PNG: energies and contacts for every run; for
coupled runs also the pressure drop over the period, the axial pressure
difference between x = 1.00 and 1.04 m (the paper's Fig. 5a), and the slug's
front, length and concentration.

    python3 scripts/plot_series.py OUT_DIR            # writes OUT_DIR/series.png

Needs matplotlib (Debian: apt-get install python3-matplotlib); not used by the tests.
"""
import csv
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main() -> int:
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    out = Path(sys.argv[1])
    with open(out / "series.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        print(f"{out / 'series.csv'}: no rows", file=sys.stderr)
        return 1
    col = lambda name: [float(r[name]) for r in rows]  # noqa: E731
    t = col("time")
    coupled = "pressure_drop" in rows[0]
    panels = 4 if coupled else 2
    fig, ax = plt.subplots(panels, 1, figsize=(8, 2.6 * panels), sharex=True)
    ax[0].semilogy(t, [max(v, 1e-30) for v in col("kinetic_energy")], label="translational")
    ax[0].semilogy(t, [max(v, 1e-30) for v in col("rotational_energy")], label="rotational")
    ax[0].set_ylabel("kinetic energy [J]")
    ax[0].legend()
    ax[1].plot(t, col("pair_contacts"), label="particle-particle")
    ax[1].plot(t, col("wall_contacts"), label="particle-wall")
    ax[1].set_ylabel("contacts")
    ax[1].legend()
    if coupled:
        ax[2].plot(t, col("pressure_drop"), label="over the period")
        ax[2].plot(t, col("dp_axial_1.00_1.04"), label="x = 1.00 to 1.04 m")
        ax[2].set_ylabel("pressure drop [Pa]")
        ax[2].legend()
        ax[3].plot(t, col("slug_length"), label="slug length [m]")
        ax[3].plot(t, col("slug_concentration"), label="slug concentration")
        ax[3].plot(t, col("slug_front"), label="slug front [m]")
        ax[3].legend()
    ax[-1].set_xlabel("time [s]")
    fig.tight_layout()
    png = out / "series.png"
    fig.savefig(png, dpi=110)
    print(png)
    return 0


if __name__ == "__main__":
    sys.exit(main())
