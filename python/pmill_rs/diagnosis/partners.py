"""Step 4b: a claim's error, averaged over the partners it might have.

A claim's value is fitted with every other candidate at its null. When the data hold a
second effect that was not claimed (its gain on top of the claim below the threshold), the
claimed one absorbs part of it: the seventh held-out matrix's wall friction 0.367 ± 0.011
for a truth of 0.30 beside a rolling resistance of 0.25, a viscous drag 0.46 ± 0.069 for
0.20 beside another rolling resistance. Those errors are right *given* that nothing else is
missing, and that condition is what the data leave open.

So the error stated is the model-averaged one (Burnham & Anderson, *Model Selection and
Multimodel Inference*, 2002, §4.3.2, the unconditional variance; Hoeting et al., *Statistical
Science* 1999, Bayesian model averaging): over the claim alone (model 0) and the claim with
each candidate k that the round after it screened on top of it,

    σ² = σ_c² + Σ_k P_k β_k² E_k[φ_k²],

where, from the linearised screening of that round (the residuals r the claims leave, their
signatures S, one column a claim, the partner's s_k, the weights w = 1/σ_eff² of that
round's score):

- ``β_k`` is how much the claimed values move per unit of the partner: the claims'
  signatures regressed on the partner's (``(SᵀWS)⁻¹ SᵀW s_k``; one claim: Σ w s_c s_k /
  Σ w s_c²), so a pair's members share what the partner would take;
- ``φ_k`` is the partner's value in the joint linear fit of the claims and k: a normal with
  mean ``μ = Σ w s⊥ r / Σ w s⊥²`` and variance ``κ / Σ w s⊥²``, where ``s⊥ = s_k − S β_k``
  is what the partner does that the claims cannot (κ, the diagnosis's temper), held to the
  partner's physical range (a friction is not negative): ``E_k[φ_k²]`` is that truncated
  normal's second moment about the null;
- ``P_k ∝ exp((Δχ²_k − ln n) / 2κ)`` against 1 for the claim alone: the BIC weight of the
  pair, its Δχ²_k what the partner removes at its best value in the range.

A partner the data say is absent (Δχ² near 0, μ at or below its null) weighs about
1/√n and moves the value by what its own error allows; one that gains nearly the threshold
but was not claimed weighs most and moves the value by what it would take if it were. The
conditional error and each partner's weight and shift are in :class:`PartnerShare`
(``Diagnosis.partners``).

Only a claim that some round screened on top of has partners: without ``select`` a pair
claimed in the last round has none (there is no round after it), and neither does a claim
off the selection's path. Switch candidates (no null) are not partners.

**Measured along the ridge.** The linear fit is taken where the claim was fitted alone, and
there two effects that slow the charge alike (a rolling resistance near the end of its range
and a drag) share a saturated channel: the partner, screened on top of the claim, moves the
rows far less per unit than it would beside a smaller claim, and the claim's signature, taken
at its null, says nothing of how far it would give way. So the linear fit can give a partner no
weight (μ at its null) where the claim lowered and the partner raised fit nearly as well.
The tenth held-out matrix, w20: rolling resistance 0.390 ± 0.021 for 0.25 beside a viscous
drag of 0.2; the linear fit puts the drag at its null, while rolling 0.195 with drag 0.23
scores 13.0 against the claim's 12.1. With that point the error is ± 0.052.

So a single claim's partners whose whitened signature lies within cosine
:data:`RIDGE_COSINE` of the claim's (at most :data:`MAX_RIDGE`, the closest first) and that
would do part of its work (β φ > 0 in the claim's direction) are measured
(:func:`ridge_share`): the partner is set to take a quarter and a half of the claim's offset
from its null by the linear β (:data:`RIDGE_TAKES`), the claim lowered by that share once
and twice (:data:`RIDGE_STEPS`), and the four points are scored beside the claim alone,
with the same starts. The best of them is the pair's point on the ridge: its weight is
P_k ∝ exp((S_claim − S_k − ln n) / 2κ) and its share of the variance P_k (v_k − v)², in
place of the linear one. The claimed value stays the fit's; only its error changes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import polars as pl

from .. import _exact
from .result import CandidateResult

__all__ = ["PartnerShare", "partner_errors", "ridge_share", "truncated_second_moment"]

#: A partner whose σ_eff-whitened signature lies within this cosine of a single claim's is
#: measured along the ridge (:func:`ridge_share`): the two do the same work on the rows,
#: and the linearisation at the null cannot say how much of it the partner could take.
RIDGE_COSINE = 0.5
#: At most this many partners of a claim are measured (the closest first): 1 + 4 each
#: evaluations of the model.
MAX_RIDGE = 2
#: The partner is set to take these shares of the claim's offset from its null (by the
#: linear β).
RIDGE_TAKES = (0.25, 0.5)
#: At each share the claim is lowered by these multiples of it: once (the linear ridge) and
#: twice (a claim that saturates moves the rows less per unit at its fitted value than at its
#: null, so it must give up more of its value to leave the partner that share).
RIDGE_STEPS = (1.0, 2.0)

#: Scores a list of parameter settings (path -> value, the rest of the claim as fitted), in
#: their order, with the same starts: the diagnosis's score S of each.
Scorer = Callable[[list[dict[str, float]]], list[float]]


@dataclass
class PartnerShare:
    """How the partners a claim might have widen its error (parameter's SI unit)."""

    path: str
    conditional_error: float
    """The error with every other candidate at its null (the fit's own)."""
    error: float
    """The model-averaged error stated with the claim."""
    weights: dict[str, float] = field(default_factory=dict)
    """P_k of each partner (the claim alone has 1 − Σ P_k)."""
    shifts: dict[str, float] = field(default_factory=dict)
    """−β_k φ_k at the partner's best value in its range: how far the joint fit with partner k
    would move the claimed value (its sign too); for a partner measured along the ridge, the
    claim's best value beside it less the claimed one."""
    measured: list[str] = field(default_factory=list)
    """The partners measured along the ridge (:func:`ridge_share`), in name order."""

    def to_dict(self) -> dict[str, Any]:
        return {
            "path": self.path,
            "conditional_error": self.conditional_error,
            "error": self.error,
            "weights": {k: self.weights[k] for k in sorted(self.weights)},
            "shifts": {k: self.shifts[k] for k in sorted(self.shifts)},
            "measured": list(self.measured),
        }


def _phi(x: float) -> float:
    return math.exp(-0.5 * x * x) / math.sqrt(2.0 * math.pi)


def _cdf(x: float) -> float:
    return 0.5 * math.erfc(-x / math.sqrt(2.0))


def truncated_second_moment(mu: float, sd: float, lo: float, hi: float) -> float:
    """E[φ²] of a normal N(μ, sd²) truncated to [lo, hi] (lo < hi; ±inf allowed): the
    partner's value as the data place it, within its physical range. Where the range holds
    almost none of the normal's mass, the bound nearest μ (the data's best physical value)."""
    if not (sd > 0 and math.isfinite(mu)):
        x = min(max(mu, lo), hi) if math.isfinite(mu) else 0.0
        return x * x
    a, b = (lo - mu) / sd, (hi - mu) / sd
    z = _cdf(b) - _cdf(a)
    if not z > 1e-12:
        x = lo if mu < lo else hi
        return x * x
    pa = _phi(a) if math.isfinite(a) else 0.0
    pb = _phi(b) if math.isfinite(b) else 0.0
    apa = a * pa if math.isfinite(a) else 0.0
    bpb = b * pb if math.isfinite(b) else 0.0
    lam = (pa - pb) / z
    mean = mu + sd * lam
    var = sd * sd * (1.0 + (apa - bpb) / z - lam * lam)
    return max(var, 0.0) + mean * mean


def _vectors(base: Any, scored: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(residuals, σ_eff) of a round's baseline score over the scored rows, in their order."""
    bt = base.table.filter(pl.col("row").is_in(scored.tolist()))
    if bt.height != scored.size:
        return None
    return bt["residual"].to_numpy().astype(float), bt["sigma_eff"].to_numpy().astype(float)


def _wdot(w: np.ndarray, x: np.ndarray, y: np.ndarray) -> float:
    """Σ w x y, exactly rounded (:func:`pmill_rs._exact.dot` of w x and y)."""
    return _exact.dot(w * x, y)


def _shares(
    claims: list[CandidateResult], k: CandidateResult, r: np.ndarray, s: np.ndarray, n: int, kappa: float
) -> tuple[float, list[float], list[float]] | None:
    """Partner ``k`` of the ``claims`` (refitted with it in one linear fit): (its P weight
    before normalisation, β_c² E[φ²] for each claim, −β_c φ at the best physical φ for each
    claim). β_c: the claims' regression on the partner's signature, so a pair's members
    share what the partner would take."""
    sk = np.asarray(k.signature, dtype=float)
    cols = [np.asarray(c.signature, dtype=float) for c in claims]
    if sk.size != r.size or any(x.size != r.size for x in cols):
        return None
    ok = np.isfinite(sk) & np.isfinite(r) & np.isfinite(s) & (s > 0)
    for x in cols:
        ok &= np.isfinite(x)
    w = 1.0 / s[ok] ** 2
    sk, rr, cols = sk[ok], r[ok], [x[ok] for x in cols]
    m = len(cols)
    gram = np.array([[_wdot(w, cols[i], cols[j]) for j in range(m)] for i in range(m)], dtype=float)
    b = _wdot(w, sk, sk)
    if not (b > 0 and all(gram[i, i] > 0 for i in range(m))):
        return None
    beta = _exact.solve(gram, [_wdot(w, x, sk) for x in cols])  # the claims' share of s_k
    # The partner's signature with what the claims can do taken out, and its information.
    perp = sk - sum(float(beta[i]) * cols[i] for i in range(m))
    curv = _wdot(w, perp, perp)
    if not curv > 1e-12 * b:
        return None
    mu = _wdot(w, perp, rr) / curv
    sp = k.spec
    lo, hi = sp.lower - sp.null, sp.upper - sp.null
    best = min(max(mu, lo), hi)
    dchi2 = 2.0 * best * mu * curv - best * best * curv
    log_w = (dchi2 - math.log(max(n, 1))) / (2.0 * kappa)
    m2 = truncated_second_moment(mu, math.sqrt(kappa / curv), lo, hi)
    bl = [float(x) for x in beta]
    return math.exp(min(log_w, 700.0)), [x * x * m2 for x in bl], [-x * best for x in bl]


def _alignment(
    c: CandidateResult, k: CandidateResult, r: np.ndarray, s: np.ndarray
) -> tuple[float, float] | None:
    """(β, cosine) of partner ``k`` against the single claim ``c``: how much the claimed value
    moves per unit of the partner (Σ w s_c s_k / Σ w s_c²) and their σ_eff-whitened cosine."""
    sc, sk = np.asarray(c.signature, dtype=float), np.asarray(k.signature, dtype=float)
    if sc.size != r.size or sk.size != r.size:
        return None
    ok = np.isfinite(sc) & np.isfinite(sk) & np.isfinite(s) & (s > 0)
    w = 1.0 / s[ok] ** 2
    cc, kk, ck = _wdot(w, sc[ok], sc[ok]), _wdot(w, sk[ok], sk[ok]), _wdot(w, sc[ok], sk[ok])
    if not (cc > 0 and kk > 0):
        return None
    return ck / cc, ck / math.sqrt(cc * kk)


def ridge_share(
    c: CandidateResult, k: CandidateResult, beta: float, score: Scorer, n: int, kappa: float
) -> tuple[float, float, float] | None:
    """Partner ``k`` of the single claim ``c`` measured along the ridge (module docstring):
    (its P weight before normalisation, (v_k − v)², v_k − v), v_k the claim's value at the best
    of the points :data:`RIDGE_TAKES` × :data:`RIDGE_STEPS` by the linear ``beta``.
    None when the partner would not do the claim's work (β φ of the other sign, or no room
    in its range) or a score is not finite. ``score``: :data:`Scorer`."""
    sc, sk = c.spec, k.spec
    if sc.null is None or sk.null is None or not (math.isfinite(c.value) and beta != 0.0):
        return None
    off = c.value - sc.null
    pairs: list[tuple[float, float]] = []  # (claim value, partner value)
    for take in RIDGE_TAKES:
        phi = min(max(take * off / beta, sk.lower - sk.null), sk.upper - sk.null)
        shift = -beta * phi
        if phi != 0.0 and shift * off < 0.0:
            for f in RIDGE_STEPS:
                pair = (min(max(c.value + f * shift, sc.lower), sc.upper), sk.null + phi)
                if pair not in pairs:  # a share its range clips repeats the one below it
                    pairs.append(pair)
    if not pairs:
        return None
    points = [{c.path: c.value}] + [{c.path: v, k.path: u} for v, u in pairs]
    got = [float(x) for x in score(points)]
    if len(got) != len(points) or not all(math.isfinite(x) for x in got):
        return None
    i = min(range(len(pairs)), key=lambda j: (got[1 + j], j))
    d = pairs[i][0] - c.value
    log_w = (got[0] - got[1 + i] - math.log(max(n, 1))) / (2.0 * kappa)
    return math.exp(min(log_w, 700.0)), d * d, d


def partner_errors(
    selected: list[CandidateResult],
    rounds: list[Any],
    path_selected: list[CandidateResult],
    scored: np.ndarray,
    errors: dict[str, float],
    n: int,
    kappa: float,
    ridge: Scorer | None = None,
) -> tuple[dict[str, float], list[PartnerShare]]:
    """The claims' model-averaged errors by path, and each claim's :class:`PartnerShare`.
    ``rounds``: the path's rounds (baseline score, comparison, screened, refined);
    ``path_selected``: that path's choices. A claim whose path has no round after its last
    choice, or whose set is not the path's, keeps its error. ``kappa``: the diagnosis's
    temper (at least 1 is used). ``ridge``: scores settings of the claim's parameters (the
    model as claimed otherwise, :data:`Scorer`); with it a single claim's closest partners
    are measured along the ridge (:func:`ridge_share`), the others linearised."""
    out = dict(errors)
    if not selected or [c.effect for c in selected] != [c.effect for c in path_selected]:
        return out, []
    if len(rounds) <= len(path_selected):
        return out, []
    base, _, screened, _ = rounds[len(path_selected)]
    vec = _vectors(base, scored)
    if vec is None:
        return out, []
    r, s = vec
    claimed = {c.effect for c in selected}
    claims = [
        c
        for c in selected
        if c.signature is not None and c.spec.null is not None and math.isfinite(errors.get(c.path, math.nan))
    ]
    if not claims:
        return out, []
    kappa = max(kappa, 1.0)
    partners = [
        k
        for k in sorted(screened, key=lambda x: x.effect)
        if k.effect not in claimed and k.spec.null is not None and k.signature is not None
    ]
    parts: dict[str, tuple[float, list[float], list[float]]] = {}
    for k in partners:
        got = _shares(claims, k, r, s, n, kappa)
        if got is not None:
            parts[k.effect] = got
    measured = {}
    if len(claims) == 1:
        # The partners as the claim's own round screened them: from the same null as the claim.
        base_c, _, screened_c, _ = rounds[len(path_selected) - 1]
        same = {x.effect: x for x in screened_c if x.signature is not None}
        vec_c = _vectors(base_c, scored) if base_c is not None else None
        if vec_c is not None:
            at_null = [same[k.effect] for k in partners if k.effect in same]
            measured = _measure_ridge(claims, at_null, vec_c[0], vec_c[1], n, kappa, ridge)
    for e in sorted(measured):
        weight, var, shift = measured[e]
        parts[e] = (weight, [var], [shift])
    total = 1.0 + _exact.fsum([parts[e][0] for e in sorted(parts)])
    weights = {e: parts[e][0] / total for e in sorted(parts)}
    shares: list[PartnerShare] = []
    for i, c in enumerate(claims):
        err = errors[c.path]
        extra = _exact.fsum([weights[e] * parts[e][1][i] for e in sorted(parts)])
        out[c.path] = math.sqrt(err * err + extra)
        shares.append(
            PartnerShare(
                c.path,
                err,
                out[c.path],
                dict(weights),
                {e: parts[e][2][i] for e in sorted(parts)},
                sorted(measured),
            )
        )
    return out, shares


def _measure_ridge(
    claims: list[CandidateResult],
    partners: list[CandidateResult],
    r: np.ndarray,
    s: np.ndarray,
    n: int,
    kappa: float,
    ridge: Scorer | None,
) -> dict[str, tuple[float, float, float]]:
    """The single claim's partners measured along the ridge (:func:`ridge_share`): those within
    :data:`RIDGE_COSINE`, at most :data:`MAX_RIDGE`, the closest first (ties by name)."""
    if ridge is None:
        return {}
    (c,) = claims
    aligned = []
    for k in partners:
        a = _alignment(c, k, r, s)
        if a is not None and math.isfinite(a[1]) and abs(a[1]) >= RIDGE_COSINE:
            aligned.append((-abs(a[1]), k.effect, k, a[0]))
    out: dict[str, tuple[float, float, float]] = {}
    for _, name, k, beta in sorted(aligned, key=lambda x: (x[0], x[1]))[:MAX_RIDGE]:
        got = ridge_share(c, k, beta, ridge, n, kappa)
        if got is not None:
            out[name] = got
    return out
