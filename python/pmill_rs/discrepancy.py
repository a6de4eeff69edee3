"""Model discrepancy estimated from the data: how far an exact model may sit from measurements
made by another implementation (or a real mill) before the difference counts as physics.

The statistical model (Kennedy & O'Hagan 2001, with the discrepancy reduced to one
independent scale per observable — the hierarchical form of their Gaussian-process term
when the conditions are few and far apart)::

    value_i = prediction_i(θ) + δ_i + ε_i,     ε_i ~ N(0, σ_i² + σ_pred,i²),
    δ_i ~ N(0, (τ_o s_i)²)                     for row i of observable o,

with s_i = |prediction_i| for an observable whose discrepancy is relative (powers, impact
rates, drop-test figures) and s_i = 1 for one whose discrepancy is absolute (the slip
factor and the departure angle, which another counting rule shifts by an amount, not a
fraction). Each τ_o has a log-normal prior, ln τ_o ~ N(ln τ0_o, w²), centred on
:data:`DISCREPANCY_PRIOR` (what an independent implementation of the same model differs
by: another integrator, start and time step) with w = ``width`` (default 1: a factor e
either way is unremarkable). The score of a model is the profile of the negative log
posterior,

    S(θ) = min_τ  Σ_i [ r_i² / v_i + ln(v_i / σ_i²) ] + Σ_o ((ln τ_o − ln τ0_o) / w)²,
    v_i = σ_i² + σ_pred,i² + (τ_o s_i)²,

(-2 ln of the posterior up to a constant; rows a model cannot predict add 25 each, as in
calibration). Because the discrepancy is independent from row to row while a missing
effect moves the rows in a pattern its signature fixes, an effect that is really there
lowers S by far more than a re-estimated τ can, and one that only absorbs the scatter
between codes does not. The diagnosis compares candidate models by ΔS − k ln n (a BIC
with the discrepancy profiled out, τ counted alike in every model so it cancels).

Drop tests keep their own weight: a drop test is a single deterministic contact, so its
scale is not profiled in the score but held at τ0 (the profiled τ_o is still fitted and
reported, for the plausibility test below). A mill row cannot overrule a drop test by
inflating a discrepancy they would otherwise share the estimate of.

Regimes: a mill filling near a regime boundary may roll in one implementation (or a real
mill) and cascade in another; its slip factor, impact rate and power then differ by tens of
% to a factor of several, not by τ. With ``regime`` = ε > 0 each mill row may, with prior
probability ε, belong to such an unreached regime, modelled as a broad normal of scale
:data:`REGIME_MULTIPLE` × τ0 s_i, so the row's term becomes

    −2 ln[(1 − ε) e^(−a_i/2) + ε e^(−b_i/2)],   a_i = r_i²/v_i + ln(v_i/σ_i²),
                                               b_i = r_i²/v_o,i + ln(v_o,i/σ_i²),

(the contaminated normal of robust statistics; Box & Tiao 1968). A row in another regime
then costs a bounded amount whatever τ is, so it neither drags its observable's scale past
the plausible nor, when a candidate flips it back, buys that candidate more than about
2 ln(1/ε) + 2 ln :data:`REGIME_MULTIPLE` ≈ 12 per row (a condition's flip moves its three
or so rows together; the diagnosis's leave-one-condition-out test refuses a claim that
rests on one condition).
A pattern over many rows (an effect) still costs more as outliers than as a larger τ, so
it is still carried by the scale and still reported as implausible. Drop tests are single
contacts with no regimes and never get the broad component.

Plausibility: a discrepancy scale beyond ``plausible`` × τ0_o (default 5, the prior's
upper 5 % point at w = 1) is more than implementations of one model differ by. The
model *fits* when every scale it needs is plausible; a scale beyond it says the model
misses physics (or the counting rule is not what the measurement used).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import polars as pl

from . import _exact
from ._fitting import MISS_PENALTY
from .errors import invalid
from .measurements import OBSERVABLES, RULED

__all__ = [
    "DISCREPANCY_PRIOR",
    "REGIME_MULTIPLE",
    "REGIME_PRIOR",
    "UNSTATED_RULE_PRIOR",
    "Fit",
    "fit",
    "prior_for",
]

#: Prior median τ0 of each observable's discrepancy scale: ("relative", fraction) or
#: ("absolute", amount in the observable's unit). Measured between this code and an
#: independent implementation of the same model (``../shared/data/independent``'s D0 with
#: the stated counting rule, and this code's own starts): powers and impact rates 1–3 %,
#: drop-test durations 1–4 %, slip factors 0.02–0.04 under the same rule.
DISCREPANCY_PRIOR: dict[str, tuple[str, float]] = {
    "restitution": ("relative", 0.01),
    "contact_duration": ("relative", 0.02),
    "peak_force": ("relative", 0.02),
    "slip_factor": ("absolute", 0.03),
    "power_normal": ("relative", 0.02),
    "power_tangential": ("relative", 0.02),
    "power_total": ("relative", 0.02),
    "power_input": ("relative", 0.02),
    "impacts_per_rev": ("relative", 0.02),
    "impact_histogram": ("relative", 0.1),
    "departure_angle": ("absolute", 3.0),
    "reaction_fraction": ("relative", 0.02),
    # Speeds read from tracks: the model states them exactly; what is left is the reading's
    # own bias (overlap at the wall, the tracker's clock), a few parts in 1e4.
    "arm_speed": ("relative", 0.001),
    "wall_speed": ("relative", 0.001),
}

#: Prior median for a definition-dependent observable whose rows state no counting rule:
#: the rule itself is then unknown, and the rules this code offers move the slip factor by
#: 0.1–0.3 over tumbling fillings (``cargo run --release --example departures``) and the
#: departure point by ~10°.
UNSTATED_RULE_PRIOR: dict[str, tuple[str, float]] = {
    "slip_factor": ("absolute", 0.1),
    "departure_angle": ("absolute", 10.0),
}


def prior_for(
    observable: str, rule_stated: bool, prior: dict[str, tuple[str, float]] | None = None
) -> tuple[str, float]:
    """The (kind, τ0) prior of ``observable``'s discrepancy."""
    p = DISCREPANCY_PRIOR if prior is None else prior
    if not rule_stated and observable in UNSTATED_RULE_PRIOR and observable in RULED:
        kind, t0 = UNSTATED_RULE_PRIOR[observable]
        return kind, max(t0, p.get(observable, (kind, t0))[1])
    return p.get(observable, ("relative", 0.02))


def check_prior(prior: Any) -> dict[str, tuple[str, float]]:
    """Validate a user's ``prior`` {observable: (kind, τ0)} over :data:`DISCREPANCY_PRIOR`."""
    out = dict(DISCREPANCY_PRIOR)
    if prior is None:
        return out
    if not isinstance(prior, dict):
        raise invalid(
            "discrepancy_prior", prior, "must be a dict {observable: ('relative' | 'absolute', scale > 0)}"
        )
    for k, v in prior.items():
        if k not in OBSERVABLES:
            raise invalid(
                "discrepancy_prior", k, f"must name an observable ({', '.join(sorted(OBSERVABLES))})"
            )
        ok = (
            isinstance(v, (tuple, list))
            and len(v) == 2
            and v[0] in ("relative", "absolute")
            and isinstance(v[1], (int, float))
            and not isinstance(v[1], bool)
            and math.isfinite(v[1])
            and v[1] > 0
        )
        if not ok:
            raise invalid(
                f"discrepancy_prior[{k!r}]", v, "must be ('relative' | 'absolute', a finite scale > 0)"
            )
        out[k] = (str(v[0]), float(v[1]))
    return out


@dataclass
class Fit:
    """The discrepancy fitted to one comparison."""

    score: float
    """S: the profile negative log posterior (see the module docstring); lower is better."""
    chi2: float
    """Σ r²/v at the fitted scales (plus 25 per unpredicted row)."""
    n: int
    lost: int
    tau: dict[str, float]
    """Fitted scale of each observable (fraction or amount, as its prior's kind)."""
    prior: dict[str, tuple[str, float]]
    """(kind, τ0) used for each observable."""
    table: pl.DataFrame = field(repr=False)
    """The comparison's table with ``sigma_eff`` = √v and ``z_eff`` = r / √v."""
    chi2_at_prior: float = math.nan
    """Σ r²/v with every scale at its prior centre τ0 (plus 25 per unpredicted row): a
    yardstick common to all models, for how much of a misfit a candidate removes."""

    def scales(self) -> dict[str, tuple[float, float]]:
        """Each observable's fitted scale beside its prior centre: name -> (τ, τ0)."""
        return {o: (t, self.prior[o][1]) for o, t in self.tau.items()}

    def implausible(self, plausible: float) -> dict[str, tuple[float, float]]:
        """Observables whose fitted scale exceeds ``plausible`` × τ0: name -> (τ, bound).
        The plausibility test is the verdict's (:func:`pmill_rs.diagnosis.verdict.implausible`,
        which reads :meth:`scales`); this is the same test on one fit, for callers below the
        diagnosis, which this module may not import."""
        return {o: (t, plausible * t0) for o, (t, t0) in self.scales().items() if t > plausible * t0}


#: How far another regime moves a row, in units of what implementations differ by (τ0 s):
#: rolling against cascading changes powers and impact rates by tens of % to a factor of
#: several, and the slip factor by ~0.5 (τ0 = 0.02 relative, 0.03 absolute).
REGIME_MULTIPLE = 20.0

#: Default ε of :func:`fit`'s ``regime`` in the diagnosis (``DiagnoseSettings.regime``): a
#: mill row's prior probability of lying in a regime the model does not reach. Off (0) by
#: default until the refinement's errors take it into account: with ε = 0.05 the claims on
#: the development cases stay right, but a wall friction's error grows 4–10× (the mixed
#: score saturates away from the fit, and the parabola over the refinement's wide design
#: reads that as a flat profile). ``diagnose(regime=0.05)`` turns it on.
REGIME_PRIOR = 0.0


def _with_regime(own: np.ndarray, other: np.ndarray, eps: float) -> np.ndarray:
    """−2 ln[(1 − ε) e^(−a/2) + ε e^(−b/2)] elementwise, for the rows' own terms ``a``
    (k × m: one row of m per grid scale) and their other-regime terms ``b`` (m), exactly
    rounded libm logarithms (pmill_rs._exact)."""
    la, lb = math.log1p(-eps), math.log(eps)
    out = np.empty_like(own)
    for k in range(own.shape[0]):
        for i in range(own.shape[1]):
            x, y = la - 0.5 * float(own[k, i]), lb - 0.5 * float(other[i])
            hi, lo = (x, y) if x >= y else (y, x)
            out[k, i] = -2.0 * (hi + math.log1p(math.exp(lo - hi)))
    return out


def _regime_share(mixed: np.ndarray, other: np.ndarray, eps: float) -> np.ndarray:
    """The other regime's posterior share of each row: ε e^(−b/2) / mixture."""
    return np.array([math.exp(math.log(eps) - 0.5 * (b - m)) for m, b in zip(mixed.tolist(), other.tolist())])


def _pinned(observable: str) -> bool:
    """A drop test's observable: its scale is held at τ0 in the score (module docstring)."""
    info = OBSERVABLES.get(observable)
    return info is not None and info.kind == "drop"


def _grid(t0: float, width: float) -> np.ndarray:
    # ln τ from ln τ0 − 4w to ln τ0 + 4.5w: the prior makes anything beyond negligible
    # unless the data demand it, and then the top of the grid says "implausible" anyway.
    return t0 * _exact.exp(np.linspace(-4.0 * width, 4.5 * width, 69))


def _profile_scale(
    o: str,
    r2: np.ndarray,
    base_v: np.ndarray,
    sm: np.ndarray,
    s: np.ndarray,
    t0: float,
    width: float,
    regime: float,
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """One observable's rows (squared residuals ``r2``, variances ``base_v`` = σ² + σ_pred²,
    measurement σ ``sm``, scale units ``s``): the profiled scale τ, the rows' variances v at
    the scale the score holds, their terms there, and each row's other-regime share.

    Each sum is exactly rounded and each logarithm libm's (pmill_rs._exact): a last-digit
    difference here once changed a verdict between two CPUs."""
    g = _grid(t0, width)
    lt = _exact.log(g)
    v = base_v[None, :] + (g[:, None] * s[None, :]) ** 2
    mixed = regime > 0 and not _pinned(o)
    per_row = r2[None, :] / v + _exact.log(v / sm[None, :] ** 2)
    if mixed:
        vo = base_v + (REGIME_MULTIPLE * t0 * s) ** 2
        other = r2 / vo + _exact.log(vo / sm**2)
        per_row = _with_regime(per_row, other, regime)
    terms = np.array(
        [_exact.fsum(row) + ((lt[k] - math.log(t0)) / width) ** 2 for k, row in enumerate(per_row.tolist())]
    )
    j = int(np.argmin(terms))
    gj = float(g[j])
    # A parabola through the grid's three best points refines ln τ (smooth terms).
    if 0 < j < g.size - 1:
        a, b, _ = _exact.parabola3(lt[j - 1 : j + 2], terms[j - 1 : j + 2])
        if a > 0:
            gj = math.exp(float(np.clip(-b / (2 * a), lt[j - 1], lt[j + 1])))
    # A drop test is one deterministic contact: its only discrepancy is what implementations
    # of one contact law differ by (τ0; this code and the independent one agree to 1e-4 on e
    # and the duration). Its scale is not profiled, so the mill rows cannot overrule it by
    # inflating it: the score holds it at τ0, and the profiled τ is kept only to say whether
    # the model misses it by more than implementations differ (the plausibility test).
    held = t0 if _pinned(o) else gj
    v1 = base_v + (held * s) ** 2
    own = r2 / v1 + _exact.log(v1 / sm**2)
    share = np.zeros(r2.size)
    if mixed:
        own = _with_regime(own[None, :], other, regime)[0]
        share = _regime_share(own, other, regime)
    return gj, v1, own, share


def fit(
    comp_table: pl.DataFrame,
    scored: list[int],
    *,
    width: float = 1.0,
    prior: dict[str, tuple[str, float]] | None = None,
    fixed: dict[str, tuple[float, float]] | None = None,
    floor: float = 0.02,
    regime: float = 0.0,
) -> Fit:
    """Fit the discrepancy scales to a comparison's table (columns ``row``, ``observable``,
    ``value``, ``sigma``, ``prediction``, ``prediction_sigma``, ``used``, and
    ``counting_rule`` if present) over the ``scored`` rows. Each observable's scale is the
    minimiser of its own terms on a log grid (the terms separate by observable).

    ``fixed``: instead of estimating, use fixed (relative, absolute) floors per observable
    with ``floor`` for the rest (the earlier fixed-floor rule; ``fixed={}``, ``floor=0``:
    the plain χ²).

    ``regime`` = ε > 0: each mill row may, with prior probability ε, lie in a regime the
    model does not reach (*Regimes* in the module docstring); its term is then the
    mixture's, and ``regime_share`` in the table is that component's posterior share."""
    pr = DISCREPANCY_PRIOR if prior is None else prior
    t = comp_table
    rule = t["counting_rule"].to_list() if "counting_rule" in t.columns else [None] * t.height
    rows = t["row"].to_list()
    want = set(int(r) for r in scored)
    obs = t["observable"].to_list()
    y = t["value"].to_numpy().astype(float)
    sm = t["sigma"].to_numpy().astype(float)
    p = t["prediction"].fill_null(float("nan")).to_numpy().astype(float)
    sp = np.nan_to_num(t["prediction_sigma"].fill_null(0.0).to_numpy().astype(float), nan=0.0)
    used = np.array([bool(u) for u in t["used"].fill_null(False).to_list()]) & np.isfinite(p)
    inset = np.array([int(r) in want for r in rows])
    base_v = sm**2 + sp**2
    r2 = (y - p) ** 2
    sig_eff = np.full(t.height, np.nan)
    regime_p = np.zeros(t.height)
    lost = int(np.sum(inset & ~used))
    score = MISS_PENALTY * lost
    chi2 = MISS_PENALTY * lost
    chi2_prior = MISS_PENALTY * lost
    tau: dict[str, float] = {}
    priors: dict[str, tuple[str, float]] = {}
    for o in dict.fromkeys(obs):
        sel = np.array([ob == o for ob in obs]) & inset & used
        if not sel.any():
            continue
        stated = all(rule[i] is not None for i in np.flatnonzero(sel))
        kind, t0 = prior_for(o, stated, pr)
        priors[o] = (kind, t0)
        s = np.abs(p[sel]) if kind == "relative" else np.ones(int(sel.sum()))
        # Every sum below is exactly rounded and every logarithm libm's (pmill_rs._exact):
        # a last-digit difference here once changed a verdict between two CPUs.
        chi2_prior += _exact.fsum((r2[sel] / (base_v[sel] + (t0 * s) ** 2)).tolist())
        if fixed is not None:
            rel, ab = fixed.get(o, (floor, 0.0))
            v = base_v[sel] + (rel * np.abs(p[sel])) ** 2 + ab**2
            tau[o] = math.nan
            sc = _exact.fsum((r2[sel] / v).tolist())
            score += sc
            chi2 += sc
        else:
            gj, v, own, share = _profile_scale(o, r2[sel], base_v[sel], sm[sel], s, t0, width, regime)
            tau[o] = gj
            regime_p[np.flatnonzero(sel)] = share
            # The scale the score holds (a drop test's is τ0: see _profile_scale).
            held = t0 if _pinned(o) else gj
            score += _exact.fsum(own.tolist()) + ((math.log(held) - math.log(t0)) / width) ** 2
            chi2 += _exact.fsum((r2[sel] / v).tolist())
        sig_eff[np.flatnonzero(sel)] = np.sqrt(v)
    # Rows outside the scored set keep a σ_eff with their observable's scale.
    for i in np.flatnonzero(~inset & used):
        o = obs[i]
        if o in tau and fixed is None:
            kind, t0 = priors[o]
            s1 = abs(p[i]) if kind == "relative" else 1.0
            sig_eff[i] = math.sqrt(base_v[i] + ((t0 if _pinned(o) else tau[o]) * s1) ** 2)
    table = t.with_columns(pl.Series("sigma_eff", sig_eff), pl.Series("regime_share", regime_p)).with_columns(
        pl.when(pl.col("used") & pl.col("sigma_eff").is_not_nan())
        .then((pl.col("value") - pl.col("prediction")) / pl.col("sigma_eff"))
        .otherwise(None)
        .alias("z_eff")
    )
    return Fit(
        score=score,
        chi2=chi2,
        n=len(want),
        lost=lost,
        tau=tau,
        prior=priors,
        table=table,
        chi2_at_prior=chi2_prior,
    )
