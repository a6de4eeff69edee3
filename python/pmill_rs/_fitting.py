"""The fitting tools calibrate and diagnose share: a scaled search axis, the error of a
one-parameter fit from the trend of a chaotic score, a least-squares parabola, and the
trust-region refinement that fits a parameter from few simulations.

A mill score (χ², or the discrepancy score S of :mod:`pmill_rs.discrepancy`) is chaotic:
runs at nearly equal parameters differ by more than their batch-means σ, so the score
jitters by a few units between neighbouring evaluations. Every tool here reads the trend
of several evaluations rather than the difference of two.

Evaluations are dicts ``u -> value`` on the unit search axis; ``score(value)`` reads the
number to minimise from a value (default: the value itself).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from . import _exact

__all__ = [
    "Axis",
    "trend_error",
    "vertex_error",
    "points_trend_error",
    "quadratic",
    "surrogate_refine",
    "resolved",
    "MIN_REGION",
    "DIVERGED_PENALTY",
    "LATTICE",
    "snap",
]

#: A score at or above this is a failed evaluation (a diverged run), not a number to fit.
DIVERGED_PENALTY = 1e12

# A row the model stops predicting during a search (a charge that stops tumbling has no
# departure angle) counts in the objective as a miss at this χ² (5 σ), so that losing rows
# never lowers the objective.
MISS_PENALTY = 25.0

Score = Callable[[Any], float]

#: Data-dependent points of a search axis are simulated on this lattice (2⁻¹², far below a
#: fit's error in u): the DEM is chaotic, so a run at u and one at u + 1e-13 differ by the
#: score's jitter, and a point that moved with a last-digit change of the data would move
#: the fit with it. On the lattice such a change moves no simulated point (unless it
#: crosses a half-step: a chance of about |Δu| × 4096).
LATTICE = 4096.0


def snap(u: float) -> float:
    """``u`` on the unit search axis rounded to the nearest point of :data:`LATTICE`."""
    return round(float(u) * LATTICE) / LATTICE


def _plain(v: Any) -> float:
    return float(v)


@dataclass(frozen=True)
class Axis:
    """A search axis: the parameter x on [lower, upper] mapped to u on [0, 1], linearly or
    (``log``) logarithmically, so that one step size suits parameters of any unit."""

    lower: float
    upper: float
    log: bool

    def to_u(self, x: float) -> float:
        if self.log:
            return (math.log(x) - math.log(self.lower)) / (math.log(self.upper) - math.log(self.lower))
        return (x - self.lower) / (self.upper - self.lower)

    def to_x(self, u: float) -> float:
        u = min(max(u, 0.0), 1.0)
        if self.log:
            return math.exp(math.log(self.lower) + u * (math.log(self.upper) - math.log(self.lower)))
        return self.lower + u * (self.upper - self.lower)

    def dx_du(self, u: float) -> float:
        """d(parameter)/d(scaled coordinate) at ``u``."""
        if self.log:
            return self.to_x(u) * (math.log(self.upper) - math.log(self.lower))
        return self.upper - self.lower


def vertex_error(a: float, b: float, cov: np.ndarray, rise: float = 1.0) -> float:
    """The error of the vertex of a fitted parabola a u² + b u + c (a > 0) whose coefficients
    have covariance ``cov``: √(rise / a + var(u₀)) — the half-width where it rises by
    ``rise``, plus the vertex's own variance (delta method on the coefficients)."""
    g = np.array([b / (2 * a * a), -1.0 / (2 * a), 0.0])
    return math.sqrt(rise / a + max(_exact.quad_form(g, cov), 0.0))


def trend_error(u: np.ndarray, chi2: np.ndarray) -> float | None:
    """Uncertainty of a one-parameter fit, in the coordinate ``u``, from the trend of the
    evaluations ``chi2(u)`` round their minimum; None when χ² shows no convex trend.

    Mill observables are chaotic: runs at nearly equal parameters differ by more than
    their batch-means σ, so χ² jitters by a few units from one evaluation to the next, and
    a parabola through a narrow bracket measures that jitter, not the curvature. The window
    of evaluations with χ² ≤ χ²_min + Δ is therefore widened (Δ = 25, 50, ...) until the
    fitted parabola a u² + b u + c rises across it by at least ten times the scatter of the
    evaluations about it. The error is √(1/a + var(u₀)): the Δχ² = 1 half-width of the
    trend plus the vertex's own uncertainty from that scatter (delta method on the
    least-squares coefficients). Deterministic χ² (drop tests only) gives plain 1/√a."""
    u = np.asarray(u, dtype=float)
    chi = np.asarray(chi2, dtype=float)
    ok = np.isfinite(chi) & (chi < DIVERGED_PENALTY)
    order = np.argsort(u[ok])
    uu, chi = u[ok][order], chi[ok][order]
    if uu.size < 5:
        return None
    j = int(np.argmin(chi))
    m = float(chi[j])
    delta = 25.0
    last: float | None = None
    while True:
        sel = chi <= m + delta
        us, cs = uu[sel], chi[sel]
        if us.size >= 5 and us.min() < uu[j] < us.max():
            (a, b, c0), cov = _exact.polyfit(us, cs, 2, cov=True)
            if a > 0:
                err = vertex_error(a, b, cov)
                scatter = math.sqrt(_exact.sum_sq(cs - _exact.polyval((a, b, c0), us)) / cs.size)
                last = err
                if a * (0.5 * (us.max() - us.min())) ** 2 >= 10.0 * scatter:
                    return err
        if sel.all():
            return last
        delta *= 2.0


def resolved(points: dict[float, Any], u0: float, score: Score = _plain) -> bool:
    """Whether the minimum at ``u0`` is resolved: on at least one side its nearest
    evaluation lies within Δχ² = max(25, χ²/10) of it (the tenth, as for a rejected vertex:
    a poor fit's χ² jitters in proportion). When both neighbours are far higher, the
    evaluations are coarser than the width of the minimum and the vertex can be off by
    much more than its error."""
    uu = sorted(points)
    j = uu.index(u0)
    c0 = score(points[u0])
    near = [score(points[uu[k]]) for k in (j - 1, j + 1) if 0 <= k < len(uu)]
    return any(c <= c0 + max(25.0, 0.1 * c0) for c in near)


def points_trend_error(points: dict[float, Any], score: Score = _plain) -> float | None:
    """:func:`trend_error` of the evaluations u -> score."""
    uu = sorted(points)
    return trend_error(np.array(uu), np.array([score(points[u]) for u in uu]))


def quadratic(points: dict[float, Any], score: Score = _plain) -> tuple[np.ndarray, np.ndarray, float] | None:
    """Least-squares parabola S(u) ≈ a u² + b u + c through the evaluations: coefficients,
    their covariance (scaled by the scatter about the parabola) and the scatter σ_S — the
    chaotic jitter of the score between nearby parameter values. None below 4 points."""
    uu = np.array(sorted(points))
    if uu.size < 4:
        return None
    ss = np.array([score(points[u]) for u in uu])
    ok = np.isfinite(ss) & (ss < 1e9)
    if ok.sum() < 4:
        return None
    X = np.column_stack([uu[ok] ** 2, uu[ok], np.ones(int(ok.sum()))])
    coef = _exact.lstsq(X, ss[ok])
    res = ss[ok] - _exact.matvec(X, coef)
    dof = int(ok.sum()) - 3
    sigma = math.sqrt(_exact.sum_sq(res) / dof) if dof > 0 else math.nan
    try:
        cov = _exact.inv(_exact.matmul(X.T, X)) * (sigma**2 if math.isfinite(sigma) else 0.0)
    except np.linalg.LinAlgError:
        return None
    return coef, cov, sigma


#: Smallest half-width of the surrogate's trust region on the unit search axis.
MIN_REGION = 0.015


def surrogate_refine(
    points: dict[float, Any], evaluate: Any, u_c: float, h: float, rounds: int = 5, score: Score = _plain
) -> tuple[float, float | None, float, str]:
    """A one-parameter fit from few evaluations, by a trust region round the screening's
    linear estimate ``u_c`` on the unit search axis: four points at ± h and ± h/3, then a
    least-squares parabola through the evaluations within ± 1.5 h of the centre.

    - A convex parabola that explains the local scores (its scatter σ_S at most
      max(3, 5 % of the best score, 15 % of their range): a poor fit's score jitters in
      proportion, as in :func:`resolved`) with its vertex inside the region: the vertex is
      evaluated, and accepted unless it scores worse than the best evaluation by
      max(4, 3 σ_S); otherwise the region halves round the best evaluation.
    - Its vertex outside the region: the region moves there (at most 3 h) at the same size.
    - No such parabola (not convex, or the score is not parabolic at this scale, e.g. a
      regime change of the charge): the region halves round the best evaluation.

    Each move costs two or three evaluations; after ``rounds`` moves, or once the region
    would shrink below ± :data:`MIN_REGION` (the score's jitter, not its trend, decides
    below that), the best evaluation is taken. ``points`` (u -> score) may already hold
    evaluations (the baseline at the null
    value); ``evaluate(us)`` adds evaluations to it. Returns (u of the fit, its error in u or
    None, σ_S of the last parabola, a note). The error is √(1/a + var(u₀)) as in
    :func:`trend_error`: the Δχ² = 1 half-width plus the vertex's own
    uncertainty from the jitter."""

    def design(c: float, w: float, offs: tuple[float, ...]) -> list[float]:
        out: list[float] = []
        for o in offs:
            u = snap(float(np.clip(c + o * w, 0.0, 1.0)))
            if all(abs(u - v) > 1e-4 for v in list(points) + out):
                out.append(u)
        return out

    def region(c: float, w: float) -> dict[float, Any]:
        return {u: sc for u, sc in points.items() if c - 1.5 * w - 1e-12 <= u <= c + 1.5 * w + 1e-12}

    def parabola(local: dict[float, Any]) -> tuple[float, float, float, np.ndarray] | None:
        q = quadratic(local, score)
        if q is None:
            return None
        (a, b, _c0), cov, sigma = q
        ss = [score(sc) for sc in local.values()]
        if not (
            a > 0 and math.isfinite(sigma) and sigma <= max(3.0, 0.05 * min(ss), 0.15 * (max(ss) - min(ss)))
        ):
            return None
        return a, b, sigma, cov

    c, w = float(u_c), float(h)
    evaluate(design(c, w, (-1.0, -1.0 / 3.0, 1.0 / 3.0, 1.0)))
    last_sigma = math.nan
    for _ in range(rounds):
        local = region(c, w)
        u_best = min(local, key=lambda u: score(local[u]))
        fit = parabola(local)
        if fit is not None:
            a, b, sigma, cov = fit
            last_sigma = sigma
            v = float(np.clip(-b / (2 * a), 0.0, 1.0))
            if abs(v - c) <= 1.5 * w + 1e-12:
                evaluate(design(v, 0.0, (0.0,)))
                u_v = min(points, key=lambda u: abs(u - v))
                if score(points[u_v]) <= score(local[u_best]) + max(4.0, 3.0 * sigma):
                    # Refit with the vertex in: the error is that parabola's.
                    fit2 = parabola(region(c, w)) or fit
                    a, b, sigma, cov = fit2
                    err = vertex_error(a, b, cov)
                    return u_v, err, sigma, ""
                if 0.5 * w < MIN_REGION:
                    break
                c, w = u_best, 0.5 * w
                evaluate(design(c, w, (-1.0, 1.0)))
                continue
            c = float(np.clip(v, c - 3.0 * w, c + 3.0 * w))
            evaluate(design(c, w, (-1.0, 0.0, 1.0)))
            continue
        if 0.5 * w < MIN_REGION:
            break
        c, w = u_best, 0.5 * w
        evaluate(design(c, w, (-1.0, 1.0)))
    local = region(c, w)
    u_best = min(local, key=lambda u: score(local[u]))
    return u_best, None, last_sigma, "no parabola explains the score round the fit: best evaluation taken"
