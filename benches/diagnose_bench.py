"""Full-strength diagnosis benchmark (the default test run uses small configurations).

    python benches/diagnose_bench.py                 # speed: one diagnosis, whole catalog,
                                                     # 13 mill conditions
    python benches/diagnose_bench.py --select        # the same with the forward selection and
                                                     # the mis-set parameters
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

``--selection``: forward selection with the mis-set-parameter candidates (``select=True,
parameters=True``) on own-model data with two hidden catalog effects (``PAIRS``), the speed
ratio at −1.30 instead of −1.25, and the null case, ``--seeds`` seeds each (fixed: 505,
606, ...), same conditions as the matrix, with camera tracks of the truth beside the table
as the independent set has them (``_tracks``; ``--no-tracks``: without). Prints the
exact-set recovery rate, parameter errors, P("nothing missing") on null data, a reliability
table of the most probable set's probability, and the wall time.

Each case: synthetic measurements (drop tests at 0.5-4 m/s on wall and ball, five mill
observables at 13 fillings, 3 % noise, 60 revolutions of the truth) and a diagnosis at
20 revolutions per condition over the whole catalog on 2 workers. Prints, per case, the
rank of the hidden effect, its recovered parameter against the truth, χ²/dof before and
after (with the 2 % discrepancy floor, and plain), the verdict and the wall time.
"""

from __future__ import annotations

import argparse
import time

import pmill_rs
from pmill_rs import synthetic

FILLINGS = tuple(range(4, 17))  # 13 mill conditions (the budget: 13 conditions + drop tests ≤ 5 min)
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
    from pathlib import Path

    import polars as pl

    path = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "independent" / f"{name}.csv"
    t = pl.read_csv(path, infer_schema=False)
    # The README of that folder states the rule: radial, one radius, no re-arm.
    return t.with_columns(
        pl.when(pl.col("observable") == "slip_factor")
        .then(pl.lit("radial"))
        .otherwise(None)
        .alias("counting_rule")
    ), path


def matrix(a) -> None:
    template = _independent("D0")[0].with_columns(pl_null_rule())
    cases = []
    for seed in SEEDS[a.seed_offset : a.seed_offset + a.seeds]:
        for eff, (param, values) in MATRIX.items():
            for v in values:
                cases.append((f"{eff}={v:g} s{seed}", {eff: {param: v}}, seed, (eff, param, v)))
        cases.append((f"none s{seed}", None, seed, None))
    rows = []
    t_all = time.perf_counter()
    for name, meas, truth in _synthetic_cases(cases, template, a):
        rows.append(_judge(name, meas, truth, a))
    if not a.no_independent:
        for name, truth in INDEPENDENT.items():
            meas, _ = _independent(name)
            rows.append(_judge(name, meas, truth, a))
    _rates(rows, time.perf_counter() - t_all)


def _synthetic_cases(cases, template, a):
    """(name, measurements, truth) of each case named by ``--cases`` (all by default): the
    truth's data on the template's conditions, 3 % noise, the case's own seed."""
    for name, hidden, seed, truth in cases:
        if a.cases and not any(name.startswith(k) for k in a.cases):
            continue
        yield (
            name,
            synthetic.measurements(
                hidden=hidden,
                template=template,
                revolutions=a.truth_revolutions,
                noise=0.03,
                seed=seed,
                progress=False,
            ),
            truth,
        )


def pl_null_rule():
    import polars as pl

    return pl.lit(None, dtype=pl.Utf8).alias("counting_rule")


def _judge(name, meas, truth, a):
    import math

    d = pmill_rs.diagnose(
        pmill_rs.Model.paper(), meas, revolutions=a.revolutions, warmup=5, progress=a.progress
    )
    claim = d.claimed[0] if d.claimed else None
    first = d.ordered()[0].effect if d.candidates else None
    r = {"case": name, "truth": truth, "fits": d.fits, "claim": claim, "first": first, "time": d.wall_time_s}
    r["p_top"], r["top_right"] = _top_set(d, set() if truth is None else {truth[0]})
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
    _reliability([r for r in rows if "p_top" in r])
    print(f"| wall time per diagnosis, median | {sorted(r['time'] for r in rows)[len(rows) // 2]:.0f} s |")
    print(f"| whole matrix | {wall / 60:.1f} min |")


def _top_set(d, truth: set) -> tuple[float, bool]:
    """P of the most probable set of ``d.probabilities`` and whether it is ``truth``."""
    import math

    pr = d.probabilities
    if pr is None or not pr.height:
        return math.nan, False
    top = pr.row(0, named=True)
    return float(top["probability"]), set(top["members"]) == truth


def _reliability(rows) -> None:
    """Rows of the reliability table: of the most probable sets with P in a band, how many
    are the truth."""
    for lo, hi in ((0.0, 0.5), (0.5, 0.9), (0.9, 1.01)):
        sel = [r for r in rows if lo <= r["p_top"] < hi]
        print(
            f"| most probable set with P in [{lo:.1f}, {min(hi, 1.0):.1f}]: the truth | "
            f"{sum(r['top_right'] for r in sel)}/{len(sel)} |"
        )


#: Two hidden effects at once (effect -> (parameter, value)).
PAIRS = [
    {"wall_damping": ("normal_damping", 1.4e9), "wall_friction": ("friction", 0.3)},
    {"adhesion": ("strength", 2e7), "mill_speed_factor": ("factor", 0.92)},
    {"hertz": ("modulus", 6e10), "wall_friction": ("friction", 0.35)},
    {"wall_damping": ("normal_damping", 1.3e9), "viscous_drag": ("coefficient", 0.15)},
]
SELECTION_SEEDS = (505, 606, 707, 808, 909)  # 808 and 909 fixed on 2026-12-18, each before any run of it


def _tracks(hidden, seed):
    """Camera tracks of the truth as the independent set has them (``D0_traj``: N = 6 and
    10 at 250 rpm, 0.2 s at 10 kHz, 20 µm tracking noise), with the spin of marked balls
    (which gives the wall speed, and so the speed ratio)."""
    import polars as pl

    parts = []
    for n in (6, 10):
        m = pmill_rs.Model.paper(n_balls=n, rpm=250.0)
        t = synthetic.trajectory(
            m,
            hidden,
            revolutions=0.2 / m.revolution_period,
            warmup=3,
            position_noise=20e-6,
            seed=seed * 100 + n,
            spin=True,
        )
        parts.append(t.with_columns(pl.lit(n).alias("n_balls"), pl.lit(float(m.rpm)).alias("rpm")))
    return pl.concat(parts)


def selection(a) -> None:
    import math

    import polars as pl

    template = _independent("D0")[0].with_columns(pl_null_rule())
    cases = []
    for seed in SELECTION_SEEDS[a.seed_offset : a.seed_offset + a.seeds]:
        for pair in PAIRS:
            hidden = {e: {p: v} for e, (p, v) in pair.items()}
            truth = {e: v for e, (_, v) in pair.items()}
            cases.append(
                (" + ".join(f"{e}={v:g}" for e, (_, v) in pair.items()) + f" s{seed}", hidden, seed, truth)
            )
        cases.append(
            (
                f"speed_ratio=-1.30 s{seed}",
                lambda m: m.replace(speed_ratio=-1.30),
                seed,
                {"speed_ratio": -1.30},
            )
        )
        cases.append((f"none s{seed}", None, seed, {}))
    if a.cases:
        cases = [c for c in cases if any(c[0].startswith(k) for k in a.cases)]
    rows = []
    t_all = time.perf_counter()
    hidden_by = {name: (hidden, seed) for name, hidden, seed, _ in cases}
    for name, meas, truth in _synthetic_cases(cases, template, a):
        tr = None if a.no_tracks else _tracks(*hidden_by[name])
        d = pmill_rs.diagnose(
            pmill_rs.Model.paper(),
            meas,
            revolutions=a.revolutions,
            warmup=5,
            progress=a.progress,
            select=True,
            parameters=True,
            tracks=tr,
            refinement=a.refinement,
        )
        got = {c.effect: c for c in d.claimed}
        exact = set(got) == set(truth)
        errs = [abs(got[e].value / v - 1) for e, v in truth.items() if e in got]
        p_top, top_right = _top_set(d, set(truth))
        p_null = (
            float(d.probabilities.filter(pl.col("set") == "nothing missing")["probability"].sum())
            if d.probabilities is not None
            else math.nan
        )
        rows.append(
            {
                "case": name,
                "exact": exact,
                "errs": errs,
                "p_top": p_top,
                "top_right": top_right,
                "p_null": p_null,
                "null": not truth,
                "time": d.wall_time_s,
            }
        )
        claims = (
            ", ".join(f"{c.effect}={c.value:.4g}±{c.error:.2g} ({c.kind})" for c in d.claimed) or "nothing"
        )
        print(
            f"{name:<52} {d.wall_time_s:5.0f} s  claimed {claims}  exact {exact}  P(top) {p_top:.2f} "
            f"({'right' if top_right else 'wrong'})  P(nothing) {p_null:.2g}",
            flush=True,
        )
        if d.separating is not None:
            t = d.separating.row(0, named=True)
            test = (
                f"{t['observable']} on the {t['surface']} at {t['impact_speed']:g} m/s, {t['top']:.4g} vs "
                f"{t['runner_up']:.4g} ({t['z']:.1f} σ)"
            )
            told = (
                f"would be told apart by {test}"
                if t["z"] >= pmill_rs.diagnosis.SEPARATES_Z
                else f"no drop test tells them apart (the most separating: {test}); they differ in the "
                "mill only"
            )
            print(f"{'':<52} runner-up {d.probabilities['set'][1]}: {told}", flush=True)
        if a.progress:
            print(d.summary(), flush=True)
    wall = time.perf_counter() - t_all
    eff = [r for r in rows if not r["null"]]
    nul = [r for r in rows if r["null"]]
    errs = [e for r in eff for e in r["errs"]]
    print()
    print("| measure | result |")
    print("|---|---|")
    print(
        f"| exact set recovered (hidden effects or parameter) | {sum(r['exact'] for r in eff)}/{len(eff)} |"
    )
    if errs:
        print(
            f"| parameter error of the right claims, median / max | {sorted(errs)[len(errs) // 2]:.1%} / "
            f"{max(errs):.1%} |"
        )
    print(f"| null: nothing claimed | {sum(r['exact'] for r in nul)}/{len(nul)} |")
    if nul:
        print(f"| null: P(nothing missing), min | {min(r['p_null'] for r in nul):.2f} |")
    _reliability(rows)
    print(f"| wall time per diagnosis, median | {sorted(r['time'] for r in rows)[len(rows) // 2]:.0f} s |")
    print(f"| whole run | {wall / 60:.1f} min |")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sweep", action="store_true")
    ap.add_argument("--matrix", action="store_true")
    ap.add_argument("--selection", action="store_true")
    ap.add_argument(
        "--refinement",
        default="auto",
        choices=("auto", "grid", "surrogate"),
        help="diagnose(refinement=...): A/B of the fits' cost",
    )
    ap.add_argument(
        "--select",
        action="store_true",
        help="the speed run with the forward selection and the mis-set parameters",
    )
    ap.add_argument("--cases", nargs="+", default=None)
    ap.add_argument("--revolutions", type=float, default=20)
    ap.add_argument("--truth-revolutions", type=float, default=40)
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument(
        "--seed-offset",
        type=int,
        default=0,
        help="skip this many of the fixed seeds (e.g. 1: the selection's 606 only)",
    )
    ap.add_argument("--no-independent", action="store_true")
    ap.add_argument("--no-tracks", action="store_true", help="--selection without the camera tracks")
    ap.add_argument("--progress", action="store_true")
    a = ap.parse_args()
    if a.matrix:
        matrix(a)
        return
    if a.selection:
        selection(a)
        return
    cases = a.cases or (list(CASES) if a.sweep else ["mill_speed_factor"])
    for case in cases:
        t0 = time.perf_counter()
        meas = synthetic.measurements(
            hidden=hidden_of(case), n_balls=FILLINGS, revolutions=60, noise=0.03, seed=7, progress=False
        )
        t1 = time.perf_counter()
        d = pmill_rs.diagnose(
            pmill_rs.Model.paper(),
            meas,
            revolutions=a.revolutions,
            warmup=5,
            progress=True,
            select=a.select,
            parameters=a.select,
            refinement=a.refinement,
        )
        spec = CASES[case]
        line = (
            f"{case:<19} synth {t1 - t0:5.0f} s  diagnose {d.wall_time_s:5.0f} s  baseline χ²/dof "
            f"{d.baseline_chi2_dof:6.3g} (plain {d.baseline.chi2_dof:.3g})"
        )
        if isinstance(spec, tuple):
            c = d.candidate(case)
            line += (
                f"  rank {d.rank_of(case)}  {c.path} = {c.value:.4g} (truth {spec[1]:.4g}, "
                f"{c.value / spec[1] - 1:+.1%})  χ²/dof after {c.chi2_dof:.3g}"
            )
        print(line)
        print("   verdict:", d.verdict, flush=True)
        print(
            f"   {d.evaluations} model variants simulated ({d.mill_runs} mill runs); phases: "
            + ", ".join(f"{k} {v:.0f} s" for k, v in d.timings.items()),
            flush=True,
        )


if __name__ == "__main__":
    main()
