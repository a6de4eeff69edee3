"""Full-strength diagnosis benchmark (the default test run uses small configurations).

    python benches/diagnose_bench.py                 # speed: one diagnosis, whole catalog, 12 mill conditions
    python benches/diagnose_bench.py --sweep         # + every hidden-effect case, null and out-of-catalog
    python benches/diagnose_bench.py --sweep --cases wall_damping hertz

Each case: synthetic measurements (drop tests at 0.5-4 m/s on wall and ball, five mill
observables at 12 fillings, 3 % noise, 60 revolutions of the truth) and a diagnosis at
20 revolutions per condition over the whole catalog on 2 workers. Prints, per case, the
rank of the hidden effect, its recovered parameter against the truth, χ²/dof before and
after (with the 2 % discrepancy floor, and plain), the verdict and the wall time.
"""

from __future__ import annotations

import argparse
import time

import pmill_rs
from pmill_rs import synthetic

FILLINGS = tuple(range(4, 16))  # 12 mill conditions
CASES = {
    "wall_damping": ("normal_damping", 1.4e9),
    "adhesion": ("strength", 3e7),
    "mill_speed_factor": ("factor", 0.88),
    "wall_friction": ("friction", 0.2),
    "hertz": ("modulus", 5e10),
    "rolling_resistance": ("coefficient", 0.06),
    "none": None,
    "saddle": "expression",
}


def hidden_of(case: str):
    spec = CASES[case]
    if spec is None:
        return None
    if spec == "expression":
        return lambda m: m.with_expression("saddle", fx="-k*mass*y", fy="-k*mass*x", k=6000.0)
    return {case: {spec[0]: spec[1]}}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sweep", action="store_true")
    ap.add_argument("--cases", nargs="+", default=None)
    ap.add_argument("--revolutions", type=float, default=20)
    a = ap.parse_args()
    cases = a.cases or (list(CASES) if a.sweep else ["mill_speed_factor"])
    for case in cases:
        t0 = time.perf_counter()
        meas = synthetic.measurements(hidden=hidden_of(case), n_balls=FILLINGS, revolutions=60, noise=0.03, seed=7, progress=False)
        t1 = time.perf_counter()
        d = pmill_rs.diagnose(pmill_rs.Model.paper(), meas, revolutions=a.revolutions, warmup=5, progress=True)
        spec = CASES[case]
        line = f"{case:<19} synth {t1 - t0:5.0f} s  diagnose {d.wall_time_s:5.0f} s  baseline χ²/dof {d.baseline_chi2_dof:6.3g} (plain {d.baseline.chi2_dof:.3g})"
        if isinstance(spec, tuple):
            c = d.candidate(case)
            line += f"  rank {d.rank_of(case)}  {c.path} = {c.value:.4g} (truth {spec[1]:.4g}, {c.value / spec[1] - 1:+.1%})  χ²/dof after {c.chi2_dof:.3g}"
        print(line)
        print("   verdict:", d.verdict, flush=True)


if __name__ == "__main__":
    main()
