"""Scores of the diagnosis: χ² with the model-discrepancy floors (the fixed rule) or the
discrepancy score S of :mod:`pmill_rs.discrepancy` (the estimated rule), over the scored
rows of a comparison."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import polars as pl

from .. import discrepancy as _disc
from .._fitting import MISS_PENALTY
from ..comparison import Comparison

__all__ = ["DEFINITION_FLOORS", "chi2_table"]


#: Observables whose value depends on a definition an implementation must choose, not only
#: on the physics: (relative, absolute) model-discrepancy floors that replace ``floor`` for
#: them. The slip factor hangs on what counts as a departure, which the paper leaves open
#: and MODEL.md asks each implementation to choose: across re-arm angles of 45°, 90° and
#: 135° this code's f_s moves by 0.1–0.4 in tumbling charges (e = 0.5, N = 5–14: 0.73 /
#: 0.84 / 0.89 at N = 5, 0.14 / 0.43 / 0.58 at N = 12; ``cargo run --release --example
#: departures``), so an independent implementation's slip factor is only known to about
#: ±0.1 — the absolute floor; the departure angle, which the same choice moves less, gets
#: 0.1 rad. Impacts per revolution count contact episodes, which chattering splits
#: differently under another integrator or time step: 5 %.
DEFINITION_FLOORS: dict[str, tuple[float, float]] = {
    "slip_factor": (0.0, 0.1),
    "departure_angle": (0.0, 0.1),
    "impacts_per_rev": (0.05, 0.0),
}


def _floor_exprs(floor: float, floors: dict[str, tuple[float, float]]) -> tuple[pl.Expr, pl.Expr]:
    rel: pl.Expr = pl.lit(float(floor))
    ab: pl.Expr = pl.lit(0.0)
    for name, (r, a) in floors.items():
        hit = pl.col("observable") == name
        rel = pl.when(hit).then(pl.lit(float(r))).otherwise(rel)
        ab = pl.when(hit).then(pl.lit(float(a))).otherwise(ab)
    return rel, ab


def chi2_table(
    comp: Comparison, floor: float, floors: dict[str, tuple[float, float]] | None = None
) -> pl.DataFrame:
    """The comparison's rows with ``sigma_eff`` = (σ_meas² + σ_pred² + (f × pred)² + a²)^½
    — f = ``floor`` and a = 0, or the (relative, absolute) pair ``floors`` gives the row's
    observable (default :data:`DEFINITION_FLOORS`; ``{}`` for none) — and ``z_eff`` =
    residual / sigma_eff (null where unpredicted)."""
    rel, ab = _floor_exprs(floor, DEFINITION_FLOORS if floors is None else floors)
    t = comp.table
    return t.with_columns(
        (pl.col("combined_sigma") ** 2 + (rel * pl.col("prediction")) ** 2 + ab**2).sqrt().alias("sigma_eff"),
    ).with_columns(
        pl.when(pl.col("used")).then(pl.col("residual") / pl.col("sigma_eff")).otherwise(None).alias("z_eff")
    )


@dataclass
class _Score:
    comp: Comparison
    table: pl.DataFrame
    chi2: float
    """What the search minimises: the discrepancy score S (estimated mode) or χ² with the
    fixed floors."""
    n: int
    lost: int
    fit: _disc.Fit | None = None
    plain_chi2: float = math.nan
    """Σ z_eff² at the fitted discrepancy (= ``chi2`` with fixed floors)."""

    @classmethod
    def of(
        cls,
        comp: Comparison,
        floor: float,
        scored: np.ndarray,
        floors: dict[str, tuple[float, float]] | None = None,
        disc: _DiscSettings | None = None,
    ) -> _Score:
        if disc is not None and disc.estimated:
            f = _disc.fit(comp.table, scored.tolist(), width=disc.width, prior=disc.prior, regime=disc.regime)
            return cls(comp, f.table, f.score, int(scored.size), f.lost, f, f.chi2)
        t = chi2_table(comp, floor, floors)
        z = dict(zip(t["row"].to_list(), t["z_eff"].to_list()))
        chi2, lost = 0.0, 0
        for r in scored.tolist():
            v = z.get(r)
            if v is None or not math.isfinite(v):
                lost += 1
                chi2 += MISS_PENALTY
            else:
                chi2 += v * v
        return cls(comp, t, chi2, int(scored.size), lost, None, chi2)


@dataclass(frozen=True)
class _DiscSettings:
    estimated: bool
    width: float
    prior: dict[str, tuple[str, float]]
    plausible: float
    regime: float = 0.0
    """ε: each mill row's prior probability of lying in a regime the model does not reach."""


def _chi2(sc: _Score) -> float:
    return sc.chi2


#: A row whose other-regime share at a fit exceeds this is left out of the score its error
#: is read from (:func:`inlier_scores`).
OUTLIER_SHARE = 0.5


def inlier_scores(
    points: dict[float, _Score], best: _Score, scored: np.ndarray, disc: _DiscSettings
) -> dict[float, float] | None:
    """With the regime mixture on (ε > 0), the score each evaluation in ``points`` gets
    from the ``scored`` rows that the ``best`` one puts in the model's regime (other-regime
    share ≤ :data:`OUTLIER_SHARE`), without the mixture: the score a value's error is read
    from. The mixed score saturates where a row moves far, and read over a wide design that
    is a flat profile (errors 4–10× too large, measured on the development matrix). A row
    in another regime at the fit carries no information on the value, so the inliers'
    Gaussian score holds the curvature; the set of rows is fixed at the best evaluation, so
    the score is smooth across the points. None when the mixture is off: the search's own
    score then gives the error."""
    if not (disc.estimated and disc.regime > 0):
        return None  # (estimated: every score holds its discrepancy fit and regime shares)
    share = dict(zip(best.table["row"].to_list(), best.table["regime_share"].to_list()))
    inliers = [int(r) for r in scored.tolist() if (share.get(r) or 0.0) <= OUTLIER_SHARE]
    return {
        u: float(_disc.fit(sc.comp.table, inliers, width=disc.width, prior=disc.prior, regime=0.0).score)
        for u, sc in points.items()
    }


def _prior_sigma(table: pl.DataFrame, prior: dict[str, tuple[str, float]]) -> np.ndarray:
    """σ of each row of ``table`` with its observable's discrepancy at the prior centre τ0:
    √(σ² + σ_pred² + (τ0 × prediction)²) for a relative prior, √(σ² + σ_pred² + τ0²) for an
    absolute one (rows of an observable without a prior keep ``sigma_eff``)."""
    sm = table["sigma"].to_numpy().astype(float)
    sp = np.nan_to_num(table["prediction_sigma"].fill_null(0.0).to_numpy().astype(float), nan=0.0)
    p = table["prediction"].fill_null(float("nan")).to_numpy().astype(float)
    out = table["sigma_eff"].to_numpy().astype(float).copy()
    for i, o in enumerate(table["observable"].to_list()):
        if o in prior:
            kind, t0 = prior[o]
            d = t0 * abs(p[i]) if kind == "relative" else t0
            out[i] = math.sqrt(sm[i] ** 2 + sp[i] ** 2 + d * d)
    return out
