"""Benchmark: one comparison over 12 mill conditions at 50 recorded vial revolutions each
(after 5 of warm-up), as issue 4 asks (target: <= 2 minutes on a 2-core machine).

    python benches/compare_bench.py [--revolutions 50] [--warmup 5] [--workers 2] [--report DIR]

The measurement set: N_b = 3..16 except 4 and 13 (12 fillings, n_v 0.16-0.84) at 300 rpm,
e = 0.5, with every mill observable (slip factor, four powers, impacts per revolution, the
departure angle, three 1 mJ histogram bins and the paper's reaction fraction after 3 h
with 3 g of powder) plus drop tests at 0.5-4 m/s. The values are the kinematic baseline's
predictions with 5 % σ, so that the numbers compared are plausible; the timing is what
matters here. Prints the wall time of the predictions and of the whole comparison, and the
per-condition simulation times.
"""

from __future__ import annotations

import argparse
import os
import time

import polars as pl

import pmill_rs
import pmill_rs.comparison as C
from pmill_rs.kinematic import Kinematic

N_BALLS = [3, 5, 6, 7, 8, 9, 10, 11, 12, 14, 15, 16]


def measurement_set() -> pl.DataFrame:
    obs = [
        ("slip_factor", "-"),
        ("power_normal", "W"),
        ("power_tangential", "W"),
        ("power_total", "W"),
        ("power_input", "W"),
        ("impacts_per_rev", "1/rev"),
        ("departure_angle", "deg"),
    ]
    rows = []
    for n in N_BALLS:
        for o, u in obs:
            rows.append({"observable": o, "n_balls": n, "unit": u})
        for b in (0, 5, 20):
            rows.append({"observable": "impact_histogram", "n_balls": n, "energy_bin_mj": b, "unit": "1/rev"})
        rows.append(
            {
                "observable": "reaction_fraction",
                "n_balls": n,
                "time_s": 3 * 3600.0,
                "powder_mass_kg": 0.003,
                "unit": "-",
            }
        )
    for v in (0.5, 1.0, 2.0, 4.0):
        for o, u in (("restitution", "-"), ("contact_duration", "s"), ("peak_force", "N")):
            rows.append({"observable": o, "impact_speed": v, "unit": u})
    tmpl = pl.DataFrame(rows, infer_schema_length=None).with_columns(
        pl.lit(1.0).alias("value"), pl.lit(1.0).alias("sigma")
    )
    # Plausible values: the kinematic baseline where it predicts, the DEM's drop test elsewhere.
    k = Kinematic().predict(tmpl)
    vals = []
    for r in k.iter_rows(named=True):
        if r["observable"] == "reaction_fraction":
            v = 0.3
        elif r["prediction"] is None:
            d = pmill_rs.drop_test(pmill_rs.Model.paper(), r["impact_speed"])
            v = getattr(d, r["observable"])
        else:
            v = r["prediction"]
        vals.append(v)
    return tmpl.with_columns(pl.Series("value", vals)).with_columns(
        (pl.col("value").abs() * 0.05 + 1e-3).alias("sigma")
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--revolutions", type=float, default=50)
    ap.add_argument("--warmup", type=float, default=5)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--report", default=None, help="also write the comparison's report here")
    args = ap.parse_args()
    meas = measurement_set()
    model = pmill_rs.Model.paper()
    C.clear_cache()
    print(
        f"{len(N_BALLS)} mill conditions × {args.revolutions:g} revolutions (+{args.warmup:g} warm-up), "
        f"{meas.height} measurement rows, {args.workers} workers, {os.cpu_count()} CPUs"
    )
    t0 = time.perf_counter()
    comp = C.compare(
        model, meas, revolutions=args.revolutions, warmup=args.warmup, workers=args.workers, progress=None
    )
    wall = time.perf_counter() - t0
    runs = [v for k, v in C._CACHE.items()]
    sim = sum(r.wall_time_s for r in runs)
    print(
        f"comparison wall time: {wall:.1f} s (predictions {comp.wall_time_s:.1f} s; sum of per-condition "
        f"simulation times {sim:.1f} s)"
    )
    for k, r in sorted(C._CACHE.items(), key=lambda kv: kv[0][0].n_balls):
        print(
            f"  N_b = {k[0].n_balls:2d}: {r.wall_time_s:5.1f} s, {r.revolutions} revolutions, f_s = "
            f"{r.summary['slip_factor']:.3f}"
        )
    print(comp.summary())
    base = C.compare(Kinematic(), meas)
    if args.report:
        p = comp.report(args.report, history=[("kinematic", base), ("PMILL DEM", comp)])
        print(f"report: {p}")
    print(f"TARGET <= 120 s: {'met' if wall <= 120 else 'MISSED'} ({wall:.1f} s)")


if __name__ == "__main__":
    main()
