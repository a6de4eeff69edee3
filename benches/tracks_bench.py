"""Camera-track regression benchmark (issue: camera tracks as measurements).

    python benches/tracks_bench.py                # the matrix below, 20 µm and 50 µm noise
    python benches/tracks_bench.py --seeds 2      # fewer seeds

Own-model tracks of three fillings at once (N = 5, 8, 11; 0.2 s at 10 kHz after 3
revolutions; 48 000 rows, with a ``spin`` column as marked balls give it) with each hidden
force of ``FORMS`` at two strengths (about 1.5 % and 6 % of the centrifugal acceleration,
printed per case), ``--seeds`` seeds fixed before any result was looked at (11, 22, ...),
the null case, and the independent development tracks ``D0_traj.parquet`` (no extra force).
Each case is regressed by :func:`pmill_rs.tracks.regress` (weak form) and by
:func:`pmill_rs.tracks.pointwise_baseline` (second differences) on the same tracks. Prints
per noise level: how often exactly the right term is selected, the coefficient error
(median / max), false terms on null data, and the regression's wall time.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import polars as pl

import pmill_rs
from pmill_rs import synthetic, tracks

#: form -> (library term, expression fx, fy with coefficient c, two strengths c).
FORMS = {
    "linear drag": ("u", "-c*mass*ux", "-c*mass*uy", (1.3, 5.0)),
    "quadratic drag": ("|u|u", "-c*mass*sqrt(ux^2+uy^2)*ux", "-c*mass*sqrt(ux^2+uy^2)*uy", (0.7, 2.7)),
    "Magnus": ("spin*z×u", "-c*mass*spin*uy", "c*mass*spin*ux", (0.0125, 0.05)),
    "saddle": ("saddle", "-c*mass*y", "-c*mass*x", (130.0, 500.0)),
}
#: Sign of the library coefficient for a positive c above.
SIGN = {"linear drag": -1.0, "quadratic drag": -1.0, "Magnus": 1.0, "saddle": -1.0}
SEEDS = (11, 22, 33, 44, 55)
FILLINGS = (5, 8, 11)


def three_fillings(hidden, noise: float, seed: int) -> pl.DataFrame:
    m = pmill_rs.Model.paper()
    parts = []
    for n in FILLINGS:
        mm = m.replace(n_balls=n)
        t = synthetic.trajectory(
            mm,
            hidden,
            revolutions=0.2 / mm.revolution_period,
            warmup=3,
            position_noise=noise,
            seed=seed * 100 + n,
            spin=True,
        )
        parts.append(t.with_columns(pl.lit(n).alias("n_balls")))
    return pl.concat(parts)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--noise", type=float, nargs="+", default=[20e-6, 50e-6])
    a = ap.parse_args()
    model = pmill_rs.Model.paper()
    for noise in a.noise:
        print(f"\n## position noise {noise * 1e6:g} µm\n")
        rows = []
        for seed in SEEDS[: a.seeds]:
            cases = [("none", None, None, 0.0)]
            for form, (term, fx, fy, strengths) in FORMS.items():
                for c in strengths:
                    cases.append((form, term, (fx, fy), c))
            for form, term, expr, c in cases:
                hidden = (
                    None
                    if expr is None
                    else (lambda m, e=expr, c=c: m.with_expression("hidden", fx=e[0], fy=e[1], c=c))
                )
                tr = three_fillings(hidden, noise, seed)
                t0 = time.perf_counter()
                fit = tracks.regress(tr, model)
                wall = time.perf_counter() - t0
                pw = tracks.pointwise_baseline(tr, model)
                truth = SIGN.get(form, 0.0) * c
                got = fit.terms.get(term, (np.nan, np.nan))[0] if term else np.nan
                exact = set(fit.terms) == ({term} if term else set())
                pw_exact = set(pw.terms) == ({term} if term else set())
                err = abs(got / truth - 1) if term and term in fit.terms else np.nan
                share = np.nan
                if term:
                    r = tracks.weak_rows(tr, model)
                    k = r.names.index(term)
                    share = (
                        abs(truth)
                        * np.sqrt((r.weight * r.theta[:, k] ** 2).sum() / r.weight.sum())
                        / r.model_scale
                    )
                rows.append(
                    {
                        "form": form,
                        "c": c,
                        "exact": exact,
                        "err": err,
                        "pw_exact": pw_exact,
                        "time": wall,
                        "rows": tr.height,
                    }
                )
                print(
                    f"{form:<15} c={c:<7g} s{seed}  "
                    f"{'' if np.isnan(share) else f'{share:5.1%} of centrifugal'}  weak: "
                    f"{sorted(fit.terms) or 'nothing'}"
                    + (f" ξ={got:.4g} (truth {truth:.4g}, {err:+.1%})" if term and term in fit.terms else "")
                    + f"  pointwise: {sorted(pw.terms) or 'nothing'}  {wall:.1f} s",
                    flush=True,
                )
        eff = [r for r in rows if r["form"] != "none"]
        nul = [r for r in rows if r["form"] == "none"]
        errs = sorted(r["err"] for r in eff if r["exact"])
        print("\n| measure | weak form | pointwise |")
        print("|---|---|---|")
        print(
            f"| exactly the right term ({len(eff)} cases) | {sum(r['exact'] for r in eff)}/{len(eff)} | "
            f"{sum(r['pw_exact'] for r in eff)}/{len(eff)} |"
        )
        if errs:
            print(f"| coefficient error, median / max | {errs[len(errs) // 2]:.1%} / {errs[-1]:.1%} | |")
        print(
            f"| null data: nothing selected | {sum(r['exact'] for r in nul)}/{len(nul)} | "
            f"{sum(r['pw_exact'] for r in nul)}/{len(nul)} |"
        )
        print(
            f"| regression wall time ({rows[0]['rows']} rows), median / max | "
            f"{sorted(r['time'] for r in rows)[len(rows) // 2]:.1f} / {max(r['time'] for r in rows):.1f} s "
            "| |"
        )
        for form in FORMS:
            sel = [r for r in eff if r["form"] == form]
            print(
                f"| {form}: right term | {sum(r['exact'] for r in sel)}/{len(sel)} | "
                f"{sum(r['pw_exact'] for r in sel)}/{len(sel)} |"
            )
    d0 = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "independent" / "D0_traj.parquet"
    if d0.exists():
        t = pl.read_parquet(d0)
        fit = tracks.regress(t, model)
        print(
            f"\nD0 tracks ({t.height} rows): selected {sorted(fit.terms) or 'nothing'}; largest inclusion "
            f"{fit.table['inclusion'].max():.2f} ({fit.table.sort('inclusion', descending=True)['term'][0]})"
        )


if __name__ == "__main__":
    main()
