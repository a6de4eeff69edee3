"""Step 3b of a round: is a candidate's gain evidence, or the score's own chaos?

A mill score is chaotic. Two parameter values a hair apart run the same starts into other
trajectories, and a multistable filling (5–6 balls: rolling or cascading) can flip between
regimes, which moves the score by 50–100 at once, ten times the claim threshold. The best
of a dozen such evaluations then "gains" whatever the flips happened to give. So before a
candidate may be claimed, this stage measures, with the same starts (common random
numbers):

1. **The score's jitter near the candidate's null and its fit.** The score at the null value (the
   baseline, bit for bit) and at :data:`OFFSETS` small offsets from it, steps of a fifth of
   the screening's error (at most :data:`MAX_OFFSET_U` of the search axis): too small to
   explain much, large enough to re-draw the chaos. Their scatter about a straight line
   (what the offsets do deterministically, :func:`jitter`) is pooled with the scatter of
   the refinement's evaluations near the fit about their parabola (:func:`fit_residuals`):
   the candidate's own jitter σ_J (:func:`pooled_jitter`), at both ends of its gain. Each
   candidate has its own: one whose small steps flip a multistable row is jittery, and that
   says nothing of another whose steps flip none.
2. **The bar.** A claim's ΔBIC is the difference of two jittered scores: its standard
   deviation is √2 σ_J, and the fitted score is the best of many evaluations, biased low by
   about that much again. A claim needs ΔBIC ≥ max(threshold, :data:`JITTER_BAR` × σ_J)
   (three standard deviations of the difference).
   **Or the steady conditions carry it** (:func:`steady_bar`): one condition whose starts
   flip regime sets σ_J for all (a 5-ball row's σ_J of 470 beside 0.9 for the rest). With
   every row of one condition, or of all the multistable ones, left out and everything
   re-scored (the same simulations), the claim's ΔBIC without them reaches the bar of their
   own σ_J. That σ_J then sets κ below; rule 5 still asks the gain to survive the loss of
   any one condition.
3. **One temper for the bar, the errors and the probabilities.** The bar is κ × threshold
   with κ = max(1, JITTER_BAR σ_J / threshold): the score is read as if divided by κ (its
   jitter treated as over-dispersion, as one scales a fit's errors by √(χ²/dof)). So every
   tested candidate's error is the ΔS = κ half-width of the profile of its score near its
   minimum (:func:`profile_error`; the refinement's error × √κ where the profile has too
   few points), and the probabilities weigh the sets by
   exp(−BIC / 2κ) (:func:`pmill_rs.diagnosis.probabilities._probabilities`, ``temper``):
   the claim rule, the errors and the probabilities read the same tempered score. The
   probabilities' κ is the largest of the candidates that pass (those that can be claimed);
   only when none passes is it the largest of those tested. A failed candidate's κ (its
   wide steps flipping multistable rows) would otherwise flatten the weights until
   "nothing missing" is the most probable set beside a claim.
4. **The value stands clear of the null**: at least :data:`NULL_Z` (honest) errors from it.
5. **No single condition carries it**: with the rows of any one mill condition left out
   (the same simulations, re-scored), the gain still reaches ``threshold``. A flipped row
   then cannot make a claim on its own.
6. **The conditions' own say on the value**: the refinement's evaluations re-scored with
   each mill condition's rows left out give the value each leave-one-out set fits; their
   jackknife spread (:func:`jackknife_error`) is the error when it exceeds the profile's.
   Conditions that disagree on the value (another implementation, a regime the model does
   not reach) then widen the error, where the curvature of the summed score alone would not.
7. **An offset shared by every condition**: the score treats the discrepancy between codes
   as independent from row to row, but an implementation can also shift an observable by a
   few % in every condition alike, and that moves the value whatever the number of
   conditions. Each observable shifted by its discrepancy prior τ0 in every row, propagated
   through the candidate's signature (:func:`implementation_error`), is added in quadrature
   to the error.

A candidate that fails any of 2, 4, 5 is "not distinguishable from nothing", with its
numbers (:attr:`Robustness.reasons`). Two candidates that both pass and whose gains lie
within :data:`ALTERNATIVE_BAR` × σ_J (at least ``NOT_DECISIVELY_BETTER``) of each other are
"A or B": the data do not tell them apart (:func:`alternatives`). Nor is a candidate that
passes claimed by elimination: one tested beside it that gains more but failed is "A or B"
with it too (:func:`outranked`), and so is one that failed but gains within that margin
below it (:func:`near_failed`).

Cost: :data:`OFFSETS` model variants per candidate tested (:data:`TESTED` per round, or
:data:`TESTED_NEAR` when the third gains within the "not decisively better" margin of the
best, :func:`to_test`): about 10 % of a whole-catalog diagnosis.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import _exact
from .._fitting import LATTICE, snap, vertex_error
from .candidates import _spec_model
from .context import _Context
from .result import CandidateResult
from .scoring import _Score

__all__ = [
    "Robustness",
    "OFFSETS",
    "MAX_OFFSET_U",
    "JITTER_BAR",
    "ALTERNATIVE_BAR",
    "NULL_Z",
    "TESTED",
    "TESTED_NEAR",
    "bar",
    "temper",
    "jitter",
    "profile_error",
    "resolved",
    "chord_error",
    "PROFILE_RESOLVED",
    "examine",
    "steady_bar",
]

#: Offsets from the null at which the score's jitter is measured (in units of the step δ).
OFFSETS = (1.0, 2.0, -1.0)
#: Further offsets for a null at an end of its range.
SPARE_OFFSETS = (3.0, -2.0, -3.0)
#: Largest step δ on the unit search axis (the step is a fifth of the screening's error).
MAX_OFFSET_U = 0.01
#: A claim's ΔBIC must reach this many σ_J: three standard deviations of the difference of
#: two jittered scores (3 √2).
JITTER_BAR = 3.0 * math.sqrt(2.0)
#: Two claimable candidates whose ΔBIC differ by less than this many σ_J (two standard
#: deviations of a difference) are "A or B".
ALTERNATIVE_BAR = 2.0 * math.sqrt(2.0)
#: A claimed value lies at least this many (honest) errors from the candidate's null.
NULL_Z = 2.0
#: Candidates tested per round (the best by ΔBIC and its runner-up): enough for "A or B".
TESTED = 2
#: At most this many when the next ones gain within the verdict's "not decisively better"
#: margin of the best (:func:`to_test`).
TESTED_NEAR = 3


@dataclass
class Robustness:
    """What the robustness stage measured for one candidate (scores are the diagnosis's S)."""

    effect: str
    jitter: float
    """σ_J of this candidate: its offsets near the null and its evaluations near the fit,
    pooled (:func:`pooled_jitter`)."""
    own_jitter: float
    """σ_J of the offsets near the null alone."""
    points: list[tuple[float, float]] = field(default_factory=list)
    """(parameter value, score) at the null and the offsets."""
    bar: float = math.nan
    """The ΔBIC a claim needs: max(threshold, JITTER_BAR σ_J)."""
    delta_bic: float = math.nan
    temper: float = 1.0
    """κ = max(1, JITTER_BAR σ_J / threshold): the bar is κ × threshold. When the claim
    stands on the steady conditions (:attr:`steady`), their σ_J gives κ."""
    error_scale: float = 1.0
    """The honest error over the refinement's (the profile's, or √κ)."""
    null_z: float = math.nan
    """Honest errors between the value and the null."""
    without: dict[str, float] = field(default_factory=dict)
    """ΔBIC with the rows of one mill condition left out: condition label -> ΔBIC."""
    reasons: list[str] = field(default_factory=list)
    """Why it is not distinguishable from nothing (empty: it passes)."""
    fit_jitter: float = math.nan
    """The scatter of the evaluations near the fit about their parabola (nan: too few)."""
    jackknife_error: float = math.nan
    """The jackknife error of the value over mill conditions (:func:`jackknife_error`)."""
    jackknife_values: dict[str, float] = field(default_factory=dict)
    """The value re-fitted with each condition's rows left out: condition label -> value."""
    implementation_error: float = math.nan
    """What an offset of each observable by its discrepancy prior in every row alike would
    move the value by (:func:`implementation_error`), added in quadrature to the error."""
    steady: tuple[str, float, float, float] | None = None
    """When the claim fails its bar on every condition but stands clear of it on the steady
    ones (:func:`steady_bar`): (the conditions left out, ΔBIC without them, their bar, their
    σ_J). None otherwise."""

    camera: Any = None
    """What the camera tracks say of it (:class:`pmill_rs.diagnosis.camera.TrackTest`; None
    without tracks). A candidate they refute is not an "A or B" with a claim either."""

    @property
    def passes(self) -> bool:
        return not self.reasons

    @property
    def refuted_by_tracks(self) -> bool:
        return self.camera is not None and bool(self.camera.refuted)

    def describe(self) -> str:
        """One line: the numbers and the outcome."""
        worst = min(self.without.items(), key=lambda kv: kv[1]) if self.without else None
        w = f"; without {worst[0]}: ΔBIC {worst[1]:.1f}" if worst is not None else ""
        if self.steady is not None:
            lab, d, b, sj = self.steady
            w += f"; without the jittery {lab}: ΔBIC {d:.1f} against a bar of {b:.1f} (σ_J {sj:.2g})"
        head = (
            f"{self.effect}: ΔBIC {self.delta_bic:.1f} against a bar of {self.bar:.1f}"
            f" (score jitter σ_J {self.jitter:.2g}), {self.null_z:.1f} errors from its null{w}"
        )
        return head + (
            "" if self.passes else ": not distinguishable from nothing (" + "; ".join(self.reasons) + ")"
        )

    def to_dict(self) -> dict[str, Any]:
        camera = {} if self.camera is None else {"camera": self.camera.to_dict()}
        return camera | {
            "effect": self.effect,
            "jitter": self.jitter,
            "own_jitter": self.own_jitter,
            "fit_jitter": self.fit_jitter,
            "jackknife_error": self.jackknife_error,
            "jackknife_values": dict(sorted(self.jackknife_values.items())),
            "implementation_error": self.implementation_error,
            "points": [list(p) for p in self.points],
            "bar": self.bar,
            "delta_bic": self.delta_bic,
            "temper": self.temper,
            "error_scale": self.error_scale,
            "null_z": self.null_z,
            "without": dict(sorted(self.without.items())),
            "steady": list(self.steady) if self.steady is not None else None,
            "reasons": list(self.reasons),
            "passes": self.passes,
        }


def _line_residuals(points: list[tuple[float, float]]) -> tuple[float, int]:
    """(Σ r², degrees of freedom) of the (u, score) ``points`` about their least-squares line
    (exact sums; (0, 0) below three points)."""
    pts = [(float(u), float(s)) for u, s in points if math.isfinite(s)]
    if len(pts) < 3:
        return 0.0, 0
    k = len(pts)
    mu = _exact.fsum([u for u, _ in pts]) / k
    ms = _exact.fsum([s for _, s in pts]) / k
    suu = _exact.fsum([(u - mu) ** 2 for u, _ in pts])
    sus = _exact.fsum([(u - mu) * (s - ms) for u, s in pts])
    slope = sus / suu if suu > 0 else 0.0
    res = [s - ms - slope * (u - mu) for u, s in pts]
    return _exact.fsum([r * r for r in res]), k - 2


def jitter(points: list[tuple[float, float]]) -> float:
    """The score's scatter about a straight line through (u, score) ``points``: the residual
    standard deviation of the least-squares line (exact sums; 0 below three points). The
    line takes out what the offsets do deterministically (a drop test's slope: a strong
    signal moves the score by ~ 0.4 √ΔS over a fifth of an error), so what is left is the
    chaos."""
    ss, dof = _line_residuals(points)
    return math.sqrt(ss / dof) if dof > 0 else 0.0


def pooled_jitter(*parts: tuple[float, int]) -> float:
    """σ_J from several independent (Σ r², dof) estimates of the same scatter: the pooled
    standard deviation √(Σ Σr² / Σ dof) (0 without degrees of freedom)."""
    dof = sum(d for _, d in parts)
    return math.sqrt(_exact.fsum([ss for ss, _ in parts]) / dof) if dof > 0 else 0.0


def temper(threshold: float, sigma_j: float) -> float:
    """κ at score jitter ``sigma_j``: max(1, JITTER_BAR σ_J / threshold)."""
    return max(1.0, JITTER_BAR * float(sigma_j) / float(threshold))


def bar(threshold: float, sigma_j: float) -> float:
    """The ΔBIC a claim needs at score jitter ``sigma_j``: κ × threshold."""
    return temper(threshold, sigma_j) * float(threshold)


#: The profile error reads the evaluations within max(PROFILE_WINDOW, PROFILE_JITTERS σ_J)
#: of the best one: the local minimum, where the score is parabolic; further out a
#: re-estimated discrepancy absorbs the misfit and the score grows more slowly than a
#: parabola, which would make the curvature, and the error, a poor statement of it.
PROFILE_WINDOW = 25.0
PROFILE_JITTERS = 4.0


@dataclass(frozen=True)
class _Profile:
    """A least-squares parabola S ≈ a u² + b u + c through a candidate's evaluations near
    its best one (unit search axis)."""

    a: float
    b: float
    xtx_inv: np.ndarray
    """(XᵀX)⁻¹ of the design: times σ² it is the coefficients' covariance."""
    residual_ss: float
    dof: int
    us: tuple[float, ...] = ()
    """The evaluations it was fitted to (unit search axis)."""


def _profile(c: CandidateResult, window: float) -> _Profile | None:
    """The parabola through the evaluations within ``window`` of the best one; None without
    four of them on both sides of the best, or when the design is singular."""
    return _profile_of(c.spec, _error_points(c), window)


def _error_points(c: CandidateResult) -> list[tuple[float, float]]:
    """(value, score) the error is read from: :attr:`~CandidateResult.error_points` or the fit's."""
    return getattr(c, "error_points", None) or c.fit_points


def _on_axis(sp: Any, points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """``points`` with a finite score inside the range, as (u, score) on the unit axis, by u."""
    return sorted((sp.to_u(x), s) for x, s in points if math.isfinite(s) and sp.lower <= x <= sp.upper)


def _profile_of(
    sp: Any, points: list[tuple[float, float]], window: float, interior: bool = True
) -> _Profile | None:
    """:func:`_profile` of (parameter value, score) ``points`` on the search axis of ``sp``
    (``interior=False``: the best evaluation may lie at an end of them)."""
    pts = _on_axis(sp, points)
    if len(pts) < 4:
        return None
    u_b, s_b = min(pts, key=lambda p: p[1])
    near = [(u, s) for u, s in pts if s <= s_b + window]
    us = np.array([u for u, _ in near])
    ss = np.array([s for _, s in near])
    if us.size < 4 or (interior and not (us.min() < u_b < us.max())):
        return None
    X = np.column_stack([us**2, us, np.ones(us.size)])
    coef = _exact.lstsq(X, ss)
    try:
        xtx_inv = _exact.inv(_exact.matmul(X.T, X))
    except np.linalg.LinAlgError:
        return None
    res = [float(s - (coef[0] * u * u + coef[1] * u + coef[2])) for u, s in zip(us.tolist(), ss.tolist())]
    return _Profile(
        float(coef[0]),
        float(coef[1]),
        xtx_inv,
        _exact.fsum([r * r for r in res]),
        int(us.size) - 3,
        tuple(float(u) for u in us.tolist()),
    )


def profile_window(sigma_j: float) -> float:
    """The score above the best evaluation within which the profile is read."""
    return max(PROFILE_WINDOW, PROFILE_JITTERS * sigma_j)


def fit_residuals(c: CandidateResult, sigma_j: float) -> tuple[float, int]:
    """(Σ r², dof) of the evaluations near the candidate's best one about their parabola:
    the score's jitter where the claim is made ((0, 0) without a profile)."""
    p = _profile(c, profile_window(sigma_j))
    return (p.residual_ss, p.dof) if p is not None else (0.0, 0)


#: A profile's parabola gives the error only when resolved (:func:`resolved`); else the
#: curvature is the jitter's (heldout6 r01: ± 9.8 on [0.05, 1.5], its null 70 higher) or the
#: profile is no parabola there (development2 p04: a long slope and a steep rise put the
#: vertex past the range, ± 1.2 on [0, 0.4]), and :func:`chord_error` reads the error.
PROFILE_RESOLVED = 4.0


def resolved(p: _Profile | None, sigma_j: float, kappa: float) -> bool:
    """The profile's parabola is convex, its vertex within its evaluations, and it rises
    across their half-span by max(κ, :data:`PROFILE_RESOLVED` σ_J)."""
    if p is None or not p.a > 0 or not p.us:
        return False
    lo, hi = min(p.us), max(p.us)
    half = 0.5 * (hi - lo)
    return lo <= -p.b / (2.0 * p.a) <= hi and p.a * half * half >= max(kappa, PROFILE_RESOLVED * sigma_j)


def chord_error(c: CandidateResult, sigma_j: float, kappa: float) -> float | None:
    """The error read from the evaluations themselves when the profile's parabola is not
    resolved: each evaluation whose score stands above the best one by ΔS, less the jitter
    of the difference of the two (2√2 σ_J, two standard deviations), by at least 4κ (beyond
    the 2σ level of the tempered score), bounds the half-width: a parabola through the best
    and it has the ΔS = κ half-width |Δu| √(κ / (ΔS − 2√2 σ_J)). The smallest such bound, in
    the parameter's unit at the best; None when no evaluation stands that far above it. For a
    parabolic profile every bound is its half-width; where the profile flattens further out
    (a discrepancy absorbing the misfit) the nearest ones bound it."""
    sp = c.spec
    pts = _on_axis(sp, _error_points(c))
    if len(pts) < 2:
        return None
    u_b, s_b = min(pts, key=lambda p: p[1])
    if not (pts[0][0] < u_b < pts[-1][0]):
        return None  # a best at an end of the evaluations: a bound, whose error is the range's
    allowance = 2.0 * math.sqrt(2.0) * sigma_j
    bounds = [
        abs(u - u_b) * math.sqrt(kappa / (s - s_b - allowance))
        for u, s in pts
        if s - s_b - allowance >= 4.0 * kappa and u != u_b
    ]
    if not bounds:
        return None
    return min(bounds) * sp.dx_du(min(max(u_b, 0.0), 1.0))


def profile_error(c: CandidateResult, sigma_j: float, kappa: float) -> float | None:
    """The error of the candidate's value from the profile of its score, tempered: a least
    squares parabola S ≈ a u² + b u + c through the evaluations near the best one (on the
    unit search axis), the error √(κ / a + var(u₀)) — the ΔS = κ half-width, plus the
    vertex's own uncertainty with the score's jitter σ_J as the scatter (delta method on
    the coefficients) — in the parameter's unit, when that parabola is :func:`resolved`;
    else :func:`chord_error`, or the parabola's when no evaluation bounds it. None without
    four evaluations on both sides of the best, or without a convex parabola, when no chord
    bounds it either."""
    p = _profile(c, profile_window(sigma_j))
    if not resolved(p, sigma_j, kappa):
        chord = chord_error(c, sigma_j, kappa)
        if chord is not None:
            return chord
    if p is None or not p.a > 0:
        return None
    err_u = vertex_error(p.a, p.b, p.xtx_inv * sigma_j**2, kappa)
    sp = c.spec
    u0 = min(max(sp.to_u(c.value), 0.0), 1.0)
    return err_u * sp.dx_du(u0)


#: The jackknife over conditions needs the value re-fitted without at least this many of them.
JACKKNIFE_MIN = 3


def jackknife_error(
    c: CandidateResult, groups: dict[str, list[int]], scored: np.ndarray, score: Any, window: float
) -> tuple[float, dict[str, float]]:
    """The jackknife error of the candidate's value over mill conditions: for each condition,
    the vertex of the profile of the refinement's own evaluations re-scored with that
    condition's rows left out (θ₍ᵢ₎; the same simulations), then √((K−1)/K Σ (θ₍ᵢ₎ − θ̄)²).
    Where the conditions disagree on the value (another implementation, a regime the model
    does not reach) this is larger than the profile's curvature says; the honest error is the
    larger of the two. (nan, {}) with fewer than :data:`JACKKNIFE_MIN` re-fitted values.
    ``score(comparison, rows)``: the diagnosis's score."""
    full = _profile(c, window)
    if len(groups) < JACKKNIFE_MIN or not c.fit_comparisons or full is None:
        return math.nan, {}
    sp = c.spec
    # The same local design for every left-out set: the evaluations the full profile used.
    # A left-out parabola is then a local re-fit, and a condition that pulls hard moves the
    # vertex at most to the design's edge (an extrapolated vertex would measure the jitter).
    near = set(full.us)
    local = [(x, comp) for x, comp in c.fit_comparisons if float(sp.to_u(x)) in near]
    lo, hi = min(full.us), max(full.us)
    theta: dict[str, float] = {}
    for label, keep in _left_out(groups, scored).items():
        p = _profile_of(sp, [(x, score(comp, keep).chi2) for x, comp in local], math.inf, interior=False)
        if p is None or not p.a > 0:
            continue
        theta[label] = float(sp.to_x(min(max(-p.b / (2.0 * p.a), lo), hi)))
    k = len(theta)
    if k < JACKKNIFE_MIN:
        return math.nan, theta
    vals = [theta[lab] for lab in sorted(theta)]
    mean = _exact.fsum(vals) / k
    return math.sqrt((k - 1) / k * _exact.fsum([(v - mean) ** 2 for v in vals])), theta


def implementation_error(c: CandidateResult, base: _Score, scored: np.ndarray) -> float:
    """The error a shared offset between implementations puts on the value: each observable
    o shifted in every row at once by its discrepancy prior τ0_o (relative: τ0 × prediction;
    absolute: τ0), propagated through the candidate's signature s (∂prediction/∂value, from
    the screening) by weighted least squares, δθ_o = Σ s w e_o / Σ s² w with w = 1/σ_eff²,
    and summed in quadrature over observables. The score treats the discrepancy as
    independent from row to row, which is right for scatter between codes but not for an
    offset the other code makes in every condition alike (an integrator's few %), and such an
    offset moves the value by δθ_o whatever the number of conditions. nan without a
    signature, an estimated discrepancy or a null (a switch's signature is per unit of its
    amplitude, not of its parameter)."""
    fit, sig = base.fit, c.signature
    if fit is None or sig is None or c.spec.null is None:
        return math.nan
    t = base.table
    info = {
        int(r): (o, p, se)
        for r, o, p, se in zip(
            t["row"].to_list(), t["observable"].to_list(), t["prediction"].to_list(), t["sigma_eff"].to_list()
        )
    }
    rows = [
        (float(sv), *info[int(r)])
        for sv, r in zip(np.asarray(sig, dtype=float).tolist(), scored.tolist())
        if int(r) in info
    ]
    rows = [
        (sv, o, p, se)
        for sv, o, p, se in rows
        if math.isfinite(sv) and p is not None and se is not None and math.isfinite(se) and se > 0
    ]
    denom = _exact.fsum([sv * sv / (se * se) for sv, _, _, se in rows])
    if not rows or not denom > 0:
        return math.nan
    parts = []
    for o in sorted({o for _, o, _, _ in rows}):
        if o not in fit.prior:
            continue
        kind, t0 = fit.prior[o]
        num = _exact.fsum(
            [
                sv * (t0 * abs(p) if kind == "relative" else t0) / (se * se)
                for sv, ob, p, se in rows
                if ob == o
            ]
        )
        parts.append((num / denom) ** 2)
    return math.sqrt(_exact.fsum(parts)) if parts else math.nan


def _offsets(c: CandidateResult) -> list[float]:
    """Parameter values near the null (or, for a switch without one, near the fit)."""
    sp = c.spec
    centre = sp.null if sp.null is not None else c.value
    if not (math.isfinite(centre) and sp.lower <= centre <= sp.upper):
        return []
    u0 = sp.to_u(centre)
    s_u = c.linear_error / max(sp.dx_du(u0), 1e-300) if math.isfinite(c.linear_error) else math.inf
    step = min(0.2 * s_u, MAX_OFFSET_U) if s_u > 0 else MAX_OFFSET_U
    # On the lattice, at least one step of it (_fitting.snap: the step follows the data).
    step = max(snap(step), 1.0 / LATTICE)
    out: list[float] = []
    # A null at an end of its range (no drag is 0): the offsets that fall outside are
    # replaced by further ones on the inside, so there are always len(OFFSETS) of them.
    for k in (*OFFSETS, *SPARE_OFFSETS):
        u = snap(u0 + k * step) if sp.null is None else u0 + k * step
        if len(out) < len(OFFSETS) and 0.0 <= u <= 1.0 and abs(u - u0) > 1e-12:
            out.append(float(u))
    return [sp.to_x(u) for u in out]


def _left_out(groups: dict[str, list[int]], scored: np.ndarray) -> dict[str, np.ndarray]:
    """The scored rows with each condition's rows left out: condition label -> rows (the
    conditions that would leave none are skipped)."""
    out = {}
    for label, rows in groups.items():
        gone = set(rows)
        keep = np.array([int(x) for x in scored.tolist() if int(x) not in gone], dtype=int)
        if keep.size:
            out[label] = keep
    return out


def _conditions(base_comp: Any, scored: np.ndarray) -> dict[str, list[int]]:
    """Scored rows by mill condition (drop tests apart: they are deterministic)."""
    t = base_comp.table
    rows = t["row"].to_list()
    nb = t["n_balls"].to_list() if "n_balls" in t.columns else [None] * len(rows)
    rpm = t["rpm"].to_list() if "rpm" in t.columns else [None] * len(rows)
    want = {int(r) for r in scored.tolist()}
    out: dict[str, list[int]] = {}
    for r, n, w in zip(rows, nb, rpm):
        if int(r) in want and n is not None and w is not None:
            out.setdefault(f"{int(n)} balls at {float(w):g} rpm", []).append(int(r))
    return dict(sorted(out.items()))


@dataclass(frozen=True)
class _Steady:
    """What :func:`steady_bar` reads for one candidate: its offsets' comparisons ((value,
    comparison), the same starts as the baseline's), the condition sets it may leave out
    ((name, condition labels), :func:`_jittery_sets`), the scored rows by condition
    (:func:`_conditions`) and the baseline's comparison."""

    offsets: list[tuple[float, Any]]
    sets: list[tuple[str, list[str]]]
    groups: dict[str, list[int]]
    base_comp: Any


def _jittery_sets(ctx: _Context, groups: dict[str, list[int]]) -> list[tuple[str, list[str]]]:
    """The condition sets a claim may stand without (:func:`steady_bar`): each mill condition
    alone, and every condition predicted from an ensemble of starts (the probe found them
    multistable) together, when there are two or more of them and others besides. Empty
    with fewer than two conditions: nothing would be left."""
    if len(groups) < 2:
        return []
    out = [(label, [label]) for label in groups]
    split = sorted(f"{int(n)} balls at {float(w):g} rpm" for n, w, _ in ctx.ens)
    split = [lab for lab in dict.fromkeys(split) if lab in groups]
    if 2 <= len(split) < len(groups):
        out.append((" and ".join(split), split))
    return out


def steady_bar(
    ctx: _Context, c: CandidateResult, steady: _Steady, scored: np.ndarray
) -> tuple[str, float, float, float] | None:
    """A claim that fails its jitter bar because some conditions jitter (a multistable row
    whose starts flip regime under a small step of the parameter moves the score by 50–100
    and sets σ_J for all), tested on the others: for each set of :func:`_jittery_sets`,
    everything is re-scored with its rows left out (the same simulations) — the baseline, the
    offsets near the null, the refinement's evaluations near the fit — giving that set's own
    σ_J and the claim's ΔBIC without it. The claim stands when, without some set, ΔBIC ≥
    max(threshold, JITTER_BAR σ_J) of what is left: the steady conditions carry it on their
    own, above their own chaos. Returns (the set's name, ΔBIC, bar, σ_J) of the set it
    stands clearest of (the largest ΔBIC over bar), or None."""
    if c.comparison is None or not steady.sets:
        return None
    thr = ctx.settings.threshold
    sp, base_comp = c.spec, steady.base_comp
    best: tuple[float, tuple[str, float, float, float]] | None = None
    for name, _ in steady.sets:
        keep = steady_rows(steady, name, scored)
        if not keep.size or keep.size == scored.size:
            continue
        b = ctx.score(base_comp, keep).chi2
        null_pts = [(float(sp.null), b)] if sp.null is not None else []
        null_pts += [(x, ctx.score(comp, keep).chi2) for x, comp in steady.offsets]
        null_part = _line_residuals([(sp.to_u(x), s) for x, s in null_pts])
        fit_pts = [(x, ctx.score(comp, keep).chi2) for x, comp in (c.fit_comparisons or [])]
        p = _profile_of(sp, fit_pts, profile_window(pooled_jitter(null_part))) if fit_pts else None
        sigma = pooled_jitter(null_part, (p.residual_ss, p.dof) if p is not None else (0.0, 0))
        gain = b - ctx.score(c.comparison, keep).chi2 - math.log(max(int(keep.size), 1))
        need = bar(thr, sigma)
        if gain >= need and (best is None or gain / need > best[0]):
            best = (gain / need, (name, gain, need, sigma))
    return best[1] if best is not None else None


def steady_rows(steady: _Steady, name: str, scored: np.ndarray) -> np.ndarray:
    """The scored rows left when the condition set ``name`` of :func:`_jittery_sets` is
    left out: those :func:`steady_bar`'s claim stands on."""
    labels = next((lab for n, lab in steady.sets if n == name), [])
    gone = {r for lab in labels for r in steady.groups.get(lab, [])}
    return np.array([int(x) for x in scored.tolist() if int(x) not in gone], dtype=int)


def _on_rows(ctx: _Context, c: CandidateResult, keep: np.ndarray) -> CandidateResult:
    """``c`` with its error read from the refinement's evaluations re-scored on the rows
    ``keep`` (the same simulations)."""
    pts = [(x, ctx.score(comp, keep).chi2) for x, comp in (c.fit_comparisons or [])]
    if not pts:
        return c
    out = copy.copy(c)  # shallow: only the points the error is read from differ
    out.error_points = pts
    return out


def examine(
    ctx: _Context,
    current: Any,
    tested: list[CandidateResult],
    base: _Score,
    base_comp: Any,
    scored: np.ndarray,
    gain: Any,
) -> dict[str, Robustness]:
    """Steps 1–5 of the module docstring for the candidates ``tested`` (refined, on top of
    ``current``, whose score is ``base``): one pool of simulations for all their offsets.
    ``gain(c)``: the ΔBIC the rule reads (the selection's or the plain one). Scales each
    tested candidate's error in place; returns effect -> :class:`Robustness`."""
    if not tested:
        return {}
    t0 = time.perf_counter()
    plan = [(c, x) for c in tested for x in _offsets(c)]
    models = [_spec_model(current, c.spec, x) for c, x in plan]
    ctx.say(
        f"  robustness: the score's jitter near the null of {', '.join(c.effect for c in tested)}"
        f" ({len(models)} model variants, the same starts)"
    )
    comps = ctx.comparisons(models, n_fitted=1) if models else []
    own: dict[str, list[tuple[float, float]]] = {}
    own_comps: dict[str, list[tuple[float, Any]]] = {c.effect: [] for c in tested}
    for c in tested:
        centre = c.spec.null if c.spec.null is not None else c.value
        own[c.effect] = [(float(centre), base.chi2)] if c.spec.null is not None else []
    for (c, x), comp in zip(plan, comps):
        own[c.effect].append((float(x), ctx.score(comp, scored).chi2))
        own_comps[c.effect].append((float(x), comp))
    groups = _conditions(base_comp, scored)
    # The baseline with each condition left out, once for every candidate tested.
    base_without = (
        {lab: (keep, ctx.score(base_comp, keep).chi2) for lab, keep in _left_out(groups, scored).items()}
        if len(groups) > 1
        else {}
    )
    out: dict[str, Robustness] = {}
    jittery = _jittery_sets(ctx, groups)
    for c in tested:
        steady = _Steady(own_comps[c.effect], jittery, groups, base_comp)
        out[c.effect] = _assess(ctx, c, own[c.effect], groups, base, base_without, scored, gain(c), steady)
        ctx.say("  " + out[c.effect].describe())
    ctx.lap("robustness", t0)
    return out


def _assess(
    ctx: _Context,
    c: CandidateResult,
    null_pts: list[tuple[float, float]],
    groups: dict[str, list[int]],
    base: _Score,
    base_without: dict[str, tuple[np.ndarray, float]],
    scored: np.ndarray,
    delta_bic: float,
    steady: _Steady | None = None,
) -> Robustness:
    """Steps 1–7 for one candidate, from the scores at its null and offsets (``null_pts``)
    and the baseline's with each condition left out (``base_without``: label -> (rows,
    score)): its record; sets the candidate's honest error in place. ``steady``: what
    :func:`steady_bar` reads."""
    thr = ctx.settings.threshold
    # The candidate's own jitter, where the gain is measured: at its null (the offsets,
    # about a line) and at its fit (the refinement's evaluations near the best, about
    # their parabola), pooled. Another candidate's chaos is not this one's.
    null_part = _line_residuals([(c.spec.to_u(x), s) for x, s in null_pts])
    own_null = pooled_jitter(null_part)
    fit_part = fit_residuals(c, own_null)
    sigma_j = pooled_jitter(null_part, fit_part)
    kappa = temper(thr, sigma_j)
    # Above the bar on the steady conditions alone, when every condition's is too high.
    found = (
        steady_bar(ctx, c, steady, scored) if steady is not None and delta_bic < bar(thr, sigma_j) else None
    )
    if found is not None:
        kappa = temper(thr, found[3])
    # A claim the steady conditions carry reads its error from them too (their rows, their
    # σ_J): the jittery rows it stands without cannot also widen its error by their chaos
    # (heldout9 v22: rolling resistance 0.185 for 0.2, ΔBIC 20.1 on the steady rows against
    # their bar of 12.4, was ± 0.31 through the 5-ball row's σ_J of 150: 0.6 errors from
    # its null).
    prof = (
        profile_error(_on_rows(ctx, c, steady_rows(steady, found[0], scored)), found[3], kappa)
        if found is not None and steady is not None
        else profile_error(c, sigma_j, kappa)
    )
    before = c.error
    if prof is not None:
        c.error = prof
    elif math.isfinite(c.error):
        c.error *= math.sqrt(kappa)
    # The conditions' own say: the value re-fitted without each (the same simulations).
    jk, theta = jackknife_error(c, groups, scored, ctx.score, profile_window(sigma_j))
    if math.isfinite(jk) and (not math.isfinite(c.error) or jk > c.error):
        c.error = jk
    # And what an offset the other implementation makes in every condition alike would move.
    impl = implementation_error(c, base, scored)
    if math.isfinite(impl) and math.isfinite(c.error):
        c.error = math.hypot(c.error, impl)
    scale = c.error / before if math.isfinite(before) and before > 0 else math.nan
    r = Robustness(c.effect, sigma_j, own_null, null_pts, bar(thr, sigma_j), delta_bic, kappa, scale)
    r.steady = found
    r.fit_jitter = math.sqrt(fit_part[0] / fit_part[1]) if fit_part[1] > 0 else math.nan
    r.jackknife_error, r.jackknife_values = jk, theta
    r.implementation_error = impl
    r.null_z = c.null_z
    if r.delta_bic < r.bar and r.steady is None:
        r.reasons.append(f"ΔBIC {r.delta_bic:.1f} < {r.bar:.1f}, the score's jitter bar")
    if c.spec.null is not None and not (r.null_z >= NULL_Z):
        r.reasons.append(f"{_below(r.null_z, NULL_Z)} errors from its null (< {NULL_Z:g})")
    if c.comparison is not None:
        for label, (keep, b) in base_without.items():
            r.without[label] = b - ctx.score(c.comparison, keep).chi2 - math.log(max(int(keep.size), 1))
        if r.without:
            label, worst = min(r.without.items(), key=lambda kv: kv[1])
            if worst < thr:
                r.reasons.append(f"without {label} it gains only ΔBIC {worst:.1f} < {thr:g}")
    return r


def _below(x: float, bar: float) -> str:
    """``x`` (below ``bar``) to one decimal, or to as many as show it below the bar (1.996
    against 2 reads 1.996, not 2.0)."""
    for digits in (1, 2, 3):
        if round(x, digits) < bar:
            return f"{x:.{digits}f}"
    return f"{x:.6g}"
