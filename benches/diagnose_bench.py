"""Full-strength diagnosis benchmark (the default test run uses small configurations).

    python benches/diagnose_bench.py                 # speed: one diagnosis, whole catalog, 12 mill conditions
    python benches/diagnose_bench.py --sweep         # + every hidden-effect case, null and out-of-catalog
    python benches/diagnose_bench.py --sweep --cases wall_damping hertz
    python benches/diagnose_bench.py --matrix        # how often it is right (see below)
    python benches/diagnose_bench.py --matrix --revolutions 10 --seeds 1   # a cheaper matrix

``--matrix``: every catalog effect at two strengths × ``--seeds`` seeds (fixed before any
result was looked at: 101, 202, ...) of synthetic data from this project's model, on the
conditions of the independent development set (8 mill fillings at 250 / 350 rpm, drop
tests at 0.75 / 1.5 / 3 m/s; 3 % noise, 40 revolutions of the truth), the null case for
every seed, and the independent sets ``../shared/data/independent/D0.csv`` (no effect),
``D1.csv`` (wall damping 1.3e9) and ``D2.csv`` (wall friction 0.4) with their stated counting
rule. Prints one line per case and then the rates: top-1 and claim rate over the cases
whose effect moves the data by ΔBIC ≥ 10 (the true candidate's own fitted ΔBIC), false
claims on null data, the parameter error, how often ±1σ and ±2σ cover the truth, and the
wall time per diagnosis.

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


#: The matrix: effect -> (parameter, two strengths).
MATRIX = {
    "floor_friction": ("friction", (0.15, 0.4)),
    "rolling_resistance": ("coefficient", (0.03, 0.08)),
    "wall_friction": ("friction", (0.45, 0.3)),
    "wall_damping": ("normal_damping", (1.05e9, 1.5e9)),
    "adhesion": ("strength", (1.5e7, 3e7)),
    "viscous_drag": ("coefficient", (0.05, 0.15)),
    "mill_speed_factor": ("factor", (0.95, 0.88)),
    "hertz": ("modulus", (1e11, 5e10)),
}
#: The independent development sets: file -> (effect, parameter, truth) or None.
INDEPENDENT = {
    "D0": None,
    "D1": ("wall_damping", "normal_damping", 1.3e9),
    "D2": ("wall_friction", "friction", 0.4),
}
SEEDS = (101, 202, 303, 404)


def _independent(name: str):
    import polars as pl
    from pathlib import Path

    path = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "independent" / f"{name}.csv"
    t = pl.read_csv(path, infer_schema=False)
    # The README of that folder states the rule: radial, one radius, no re-arm.
    return t.with_columns(pl.when(pl.col("observable") == "slip_factor").then(pl.lit("radial")).otherwise(None).alias("counting_rule")), path


def matrix(a) -> None:
    import math

    template = _independent("D0")[0].with_columns(pl_null_rule())
    cases = []
    for seed in SEEDS[: a.seeds]:
        for eff, (param, values) in MATRIX.items():
            for v in values:
                cases.append((f"{eff}={v:g} s{seed}", {eff: {param: v}}, seed, (eff, param, v)))
        cases.append((f"none s{seed}", None, seed, None))
    if a.cases:
        cases = [c for c in cases if any(c[0].startswith(k) for k in a.cases)]
    rows = []
    t_all = time.perf_counter()
    for name, hidden, seed, truth in cases:
        meas = synthetic.measurements(hidden=hidden, template=template, revolutions=a.truth_revolutions, noise=0.03, seed=seed, progress=False)
        rows.append(_judge(name, meas, truth, a))
    if not a.no_independent:
        for name, truth in INDEPENDENT.items():
            meas, _ = _independent(name)
            rows.append(_judge(name, meas, truth, a))
    _rates(rows, time.perf_counter() - t_all)


def pl_null_rule():
    import polars as pl

    return pl.lit(None, dtype=pl.Utf8).alias("counting_rule")


def _judge(name, meas, truth, a):
    import math

    d = pmill_rs.diagnose(pmill_rs.Model.paper(), meas, revolutions=a.revolutions, warmup=5, progress=a.progress)
    claim = d.claimed[0] if d.claimed else None
    first = d.ordered()[0].effect if d.candidates else None
    r = {"case": name, "truth": truth, "fits": d.fits, "claim": claim, "first": first, "time": d.wall_time_s}
    if truth is not None:
        c = d.candidate(truth[0])
        r["true_dbic"] = c.delta_bic if c.refined else c.linear_delta_chi2 - math.log(max(d.n, 1))
    txt = f"{name:<28} {d.wall_time_s:5.0f} s  fits {str(d.fits):<5}  first {first:<18} "
    txt += f"claimed {claim.effect}={claim.value:.4g}±{claim.error:.2g}" if claim else "claimed nothing"
    if truth is not None:
        txt += f"  (truth {truth[0]}={truth[2]:.4g}; its ΔBIC {r['true_dbic']:.1f})"
    print(txt, flush=True)
    if a.progress:
        print(d.summary(), flush=True)
    return r


def _rates(rows, wall) -> None:
    def frac(k, n):
        return f"{k}/{n} ({k / n:.0%})" if n else "0/0"

    eff = [r for r in rows if r["truth"] is not None]
    strong = [r for r in eff if r["true_dbic"] >= 10]
    null = [r for r in rows if r["truth"] is None]
    top1 = sum(r["first"] == r["truth"][0] for r in strong)
    claimed_right = [r for r in strong if r["claim"] is not None and r["claim"].effect == r["truth"][0]]
    wrong = [r for r in eff if r["claim"] is not None and r["claim"].effect != r["truth"][0]]
    right_all = [r for r in eff if r["claim"] is not None and r["claim"].effect == r["truth"][0]]
    errs = [abs(r["claim"].value / r["truth"][2] - 1) for r in right_all]
    c1 = sum(abs(r["claim"].value - r["truth"][2]) <= r["claim"].error for r in right_all)
    c2 = sum(abs(r["claim"].value - r["truth"][2]) <= 2 * r["claim"].error for r in right_all)
    print()
    print("| measure | result |")
    print("|---|---|")
    print(f"| cases (effect / null) | {len(eff)} / {len(null)} |")
    print(f"| effect cases with ΔBIC ≥ 10 (detectable) | {len(strong)} |")
    print(f"| named first (detectable) | {frac(top1, len(strong))} |")
    print(f"| claimed right (detectable) | {frac(len(claimed_right), len(strong))} |")
    print(f"| claimed right (all effect cases) | {frac(len(right_all), len(eff))} |")
    print(f"| wrong effect claimed | {frac(len(wrong), len(eff))} |")
    print(f"| false claims on null data | {frac(sum(r['claim'] is not None for r in null), len(null))} |")
    print(f"| null data judged `fits` | {frac(sum(r['fits'] for r in null), len(null))} |")
    if errs:
        print(f"| parameter error, median / max | {sorted(errs)[len(errs) // 2]:.1%} / {max(errs):.1%} |")
        print(f"| ±1σ covers the truth | {frac(c1, len(right_all))} |")
        print(f"| ±2σ covers the truth | {frac(c2, len(right_all))} |")
    print(f"| wall time per diagnosis, median | {sorted(r['time'] for r in rows)[len(rows) // 2]:.0f} s |")
    print(f"| whole matrix | {wall / 60:.1f} min |")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sweep", action="store_true")
    ap.add_argument("--matrix", action="store_true")
    ap.add_argument("--cases", nargs="+", default=None)
    ap.add_argument("--revolutions", type=float, default=20)
    ap.add_argument("--truth-revolutions", type=float, default=40)
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--no-independent", action="store_true")
    ap.add_argument("--progress", action="store_true")
    a = ap.parse_args()
    if a.matrix:
        matrix(a)
        return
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
