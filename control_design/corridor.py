"""Trim sweep across the XV-15 conversion corridor (``xv15 trim --corridor``).

Nacelle angles 90/75/60/30/0 deg across their airspeed ranges, from the flown corridor of
TM-81244 Fig. 14 (KCAS), sea level, default weight; flaps 40 deg in helicopter mode and at 75/60
deg nacelle, 20 deg at 30 deg nacelle, 0 in airplane mode (TM-81244 operating text). Writes a CSV
table and a figure (collective/power, longitudinal stick, pitch attitude vs airspeed), each
atomically (``xv15gym.io``): an interrupted sweep leaves the previous files or none.
"""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path

import numpy as np

from control_design.trim import TrimCondition, Trimmer, _in_x64, summary
from xv15gym.io import Progress, atomic_path, writable_dir
from xv15gym.io import progress as progress_of_command
from xv15gym.model import units as U

# (nacelle deg, flap deg, airspeeds kt): TM-81244 Fig. 14 corridor (V min, V max) per nacelle.
CORRIDOR = [
    (90.0, 40.0, np.arange(0.0, 101.0, 5.0)),
    (75.0, 40.0, np.arange(60.0, 121.0, 5.0)),
    (60.0, 40.0, np.arange(90.0, 141.0, 5.0)),
    (30.0, 20.0, np.arange(115.0, 171.0, 5.0)),
    (0.0, 0.0, np.arange(130.0, 231.0, 5.0)),
]


def corridor_flap_deg(nacelle_deg: float) -> float:
    """The flap setting (deg) of the :data:`CORRIDOR` nacelle angle nearest ``nacelle_deg``
    (TM-81244 operating text: 40 deg at nacelle 90/75/60, 20 at 30, 0 at 0); halfway between
    two, the larger flap. The default of ``xv15 trim`` and ``xv15 linearize``."""
    dist = [(abs(n - nacelle_deg), -f) for n, f, _ in CORRIDOR]
    return -min(dist)[1]


COLUMNS = [
    "nacelle_deg",
    "flap_deg",
    "airspeed_kt",
    "converged",
    "residual",
    "pitch_deg",
    "long_stick_in",
    "collective_deg",
    "collective_stick_in",
    "power_shp",
    "power_fraction_of_mcp",
    "elevator_deg",
    "rotor_rpm",
]


@_in_x64
def run_corridor(trimmer: Trimmer, out: Path, progress: bool = True) -> dict:
    """Trim every corridor point (warm-started along each nacelle line); write table and figure.

    ``progress``: count the trims on the running command's progress bar (``xv15gym.io``).
    Returns the counts, the wall time and the paths (``table``, ``figure``, ``files``).

    Raises:
        OutputError: when ``out`` cannot be written (checked before the first trim).
    """
    writable_dir(out)
    conds = [
        TrimCondition(airspeed=v * U.KT, nacelle=math.radians(n), flap=math.radians(f))
        for n, f, vs in CORRIDOR
        for v in vs
    ]
    reporter = progress_of_command() if progress else Progress(enabled=False)
    bar = reporter.bar(len(conds), "corridor trim")
    rows = []
    t0 = time.perf_counter()
    for n, f, _ in CORRIDOR:
        line = [c for c in conds if math.isclose(c.nacelle, math.radians(n))]
        guess = None
        for c in line:
            r = trimmer.trim(c, guess)
            if r.converged:
                guess = r.z
            s = summary(trimmer.params, r)
            rows.append(
                {k: (s[k] if k in s else None) for k in COLUMNS} | {"nacelle_deg": n, "flap_deg": f}
            )
            # One density for the whole sweep, so one rating (for the figure).
            mcp_shp = s["power_max_continuous_shp"]
            bar.update()
    wall = time.perf_counter() - t0
    bar.close()
    reporter.phase("table and figure")
    with atomic_path(out / "corridor.csv") as tmp, tmp.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    fig_path = None
    try:
        fig_path = _figure(rows, out / "corridor.png", mcp_shp)
    except ImportError:  # pragma: no cover
        pass
    n_ok = sum(bool(r["converged"]) for r in rows)
    table = str(out / "corridor.csv")
    return {
        "points": len(rows),
        "converged": n_ok,
        "converged_fraction": n_ok / len(rows),
        "wall_s": wall,
        "table": table,
        "figure": fig_path,
        "files": [table] + ([fig_path] if fig_path else []),
    }


def _figure(rows: list[dict], path: Path, mcp_shp: float) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(11, 8), sharex=True)
    panels = [
        ("collective_deg", "collective at 0.75R (deg)"),
        ("power_shp", "power (shp)"),
        ("long_stick_in", "longitudinal stick (in from aft)"),
        ("pitch_deg", "pitch attitude (deg)"),
    ]
    for n, _, _ in CORRIDOR:
        pts = [r for r in rows if r["nacelle_deg"] == n and r["converged"]]
        v = [r["airspeed_kt"] for r in pts]
        for a, (k, _) in zip(ax.flat, panels, strict=True):
            a.plot(v, [r[k] for r in pts], "o-", label=f"nacelle {n:.0f} deg")
    ax[0, 1].axhline(mcp_shp, color="k", ls="--", lw=1.0, label="max. continuous, 2 engines")
    top = max([mcp_shp] + [r["power_shp"] for r in rows if r["converged"]])
    ax[0, 1].set_ylim(top=1.08 * top)
    ax[0, 1].legend(loc="best", fontsize=8)
    for a, (_, lab) in zip(ax.flat, panels, strict=True):
        a.set_ylabel(lab)
        a.grid(True, alpha=0.3)
    for a in ax[-1]:
        a.set_xlabel("calibrated airspeed (kt)")
    ax[0, 0].legend()
    fig.suptitle("XV-15 trim across the conversion corridor (xv15gym, sea level, 13,000 lb)")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return str(path)
