"""Step 3 (and 6) of a round: the full one-parameter fits of the candidates the screening
chose — a grid over the search range and brackets round its best point (``"grid"``), or
a least-squares parabola of the score round the screened estimate (``"surrogate"``)."""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np

from .. import _exact
from .._core import SimulationDiverged
from .._fitting import points_trend_error, quadratic, resolved, surrogate_refine
from .._fitting import snap as _snap
from ..errors import InvalidParameterError
from .candidates import Spec, _spec_model
from .context import _Context
from .result import CandidateResult
from .scoring import _chi2, _Score, inlier_scores

__all__: list[str] = []

#: (u of the fit, its error in u or None, note) of a surrogate fit, by effect.
Fitted = dict[str, tuple[float, float | None, str]]


class _Evaluator:
    """Simulates candidates at points u of their search axes on top of ``current`` and keeps
    every score in ``pts`` (effect -> u -> score); a point already there is not rerun."""

    def __init__(
        self, ctx: _Context, current: Any, chosen: list[CandidateResult], scored: np.ndarray
    ) -> None:
        self.ctx, self.current, self.scored = ctx, current, scored
        self.pts: dict[str, dict[float, _Score]] = {c.effect: {} for c in chosen}

    def __call__(self, batch: list[tuple[CandidateResult, float]]) -> None:
        pts = self.pts
        todo = [(c, u) for c, u in batch if u not in pts[c.effect]]
        if not todo:
            return
        models = [_spec_model(self.current, c.spec, c.spec.to_x(u)) for c, u in todo]
        self.ctx.say(f"  simulating {len(models)} parameter values")
        cs = self.ctx.comparisons(models, n_fitted=1)
        for (c, u), comp in zip(todo, cs):
            pts[c.effect][u] = self.ctx.score(comp, self.scored)


def _surrogate_round(
    chosen: list[CandidateResult],
    pts: dict[str, dict[float, _Score]],
    evaluate: Any,
    base: _Score,
    threshold: float,
    fitted: dict[str, tuple[float, float | None, str]],
) -> None:
    """The surrogate refinement of a round's ``chosen`` candidates (see :func:`diagnose`,
    ``refinement``): every candidate's first design in one pool, then
    :func:`pmill_rs._fitting.surrogate_refine` for those that can still win the round. The baseline is the
    evaluation at a candidate's null value, free. Fills ``fitted`` (effect -> (u, error in
    u or None, note))."""
    start: dict[str, tuple[float, float]] = {}
    batch: list[tuple[CandidateResult, float]] = []
    for c in chosen:
        sp = c.spec
        if sp.null is not None and sp.lower <= sp.null <= sp.upper:
            pts[c.effect][float(sp.to_u(sp.null))] = base
        x = c.linear_value if math.isfinite(c.linear_value) else sp.probe
        # The design's centre and width follow the data: on the lattice (_fitting.snap).
        u_c = _snap(float(np.clip(sp.to_u(min(max(x, sp.lower), sp.upper)), 0.0, 1.0)))
        s_u = c.linear_error / max(sp.dx_du(u_c), 1e-300) if math.isfinite(c.linear_error) else 0.1
        h = _snap(float(np.clip(2.0 * s_u, 0.06, 0.2)))
        start[c.effect] = (u_c, h)
        for o in (-1.0, -1.0 / 3.0, 1.0 / 3.0, 1.0):
            u = _snap(float(np.clip(u_c + o * h, 0.0, 1.0)))
            if all(abs(u - v) > 1e-3 for v in pts[c.effect]) and all(
                abs(u - v) > 1e-3 for cc, v in batch if cc is c
            ):
                batch.append((c, u))
    evaluate(batch)
    best = {c.effect: min(sc.chi2 for sc in pts[c.effect].values()) for c in chosen}
    lead = min(best.values())
    for c in chosen:
        u_c, h = start[c.effect]
        b = best[c.effect]
        u_b = min(pts[c.effect], key=lambda u: pts[c.effect][u].chi2)
        uu = sorted(pts[c.effect])
        # Bracketed: evaluations within two design widths on both sides of the best one (the
        # baseline at a distant null value does not count), or the best at a bound of the
        # search range. A best point at the design's edge may still be falling steeply
        # towards a minimum that wins the round.
        near = [u for u in uu if abs(u - u_b) <= 2.0 * h]
        bracketed = min(near) < u_b < max(near) or u_b <= 1e-9 or u_b >= 1 - 1e-9
        if c is not chosen[0] and bracketed and b > lead + max(2.0 * threshold, 0.1 * b):
            # A clear loser of the round: the parabola through its design, or its best point.
            q = quadratic(pts[c.effect], _chi2)
            err = None
            if q is not None and q[0][0] > 0:
                err = 1.0 / math.sqrt(q[0][0])
            fitted[c.effect] = (
                u_b,
                err,
                f"fitted on its first design only (its best point scores {b - lead:.0f}"
                " above the round's best)",
            )
            continue
        fitted[c.effect] = _surrogate_fit(
            pts[c.effect], lambda us, c=c: evaluate([(c, u) for u in us]), u_c, h
        )


def _surrogate_fit(
    points: dict[float, _Score], evaluate: Any, u_c: float, h: float
) -> tuple[float, float | None, str]:
    u, err, sigma, note = surrogate_refine(points, evaluate, u_c, h, score=_chi2)
    jitter = f"score jitter σ_S {sigma:.2g} about the parabola" if math.isfinite(sigma) else ""
    return u, err, "; ".join(x for x in (note, jitter) if x)


def refine(
    ctx: _Context,
    current: Any,
    chosen: list[CandidateResult],
    base: _Score,
    scored: np.ndarray,
    carried: dict[str, dict[float, _Score]] | None = None,
) -> dict[str, dict[float, _Score]]:
    """Fit every ``chosen`` candidate (the screening's leader first) on top of ``current``
    by the settings' refinement; fills each candidate's fit in place. ``carried``: scores
    already simulated (effect -> u -> score on the candidate's axis), not rerun. Returns
    every score of the fits (effect -> u -> score)."""
    s = ctx.settings
    t1 = time.perf_counter()
    ev = _Evaluator(ctx, current, chosen, scored)
    for effect, pts in (carried or {}).items():
        if effect in ev.pts:
            ev.pts[effect].update(pts)
    fitted: Fitted = {}
    vertex: dict[str, tuple[float, float] | None] = {c.effect: None for c in chosen}
    gridded: set[str] = set()
    if s.method == "surrogate":
        ctx.say(f"refining {', '.join(c.effect for c in chosen)}: parabola round each screened estimate")
        _surrogate_round(chosen, ev.pts, ev, base, s.threshold, fitted)
    else:
        _grid_round(ctx, ev, chosen, vertex, gridded)
    _finish(ctx, chosen, ev.pts, fitted, vertex, gridded, scored)
    for c in sorted(chosen, key=lambda c: -c.delta_bic):
        z = f", {c.null_z:.1f} errors from its null" if math.isfinite(c.null_z) else ""
        ctx.say(
            f"  fit {c.effect}: {c.path} = {c.value:.4g} ± {c.error:.2g} (ΔBIC {c.delta_bic:.1f}{z})"
            + (f"; {c.note}" if c.note else "")
        )
    ctx.lap("refinement", t1)
    return ev.pts


#: The factor by which such a range is widened (once per round; exact on a linear axis from 0).
WIDEN = 2.0


def at_upper_edge(c: CandidateResult) -> bool:
    """A refined effect that grows from nothing (its null is the lower end of a linear
    search range) whose fit lies at the upper end of the range, or whose error reaches past
    it from the upper half: the data may want more of it than the range holds, and the fit
    (its value, its error, its gain) is then the range's, not the data's. The other
    implementation's rolling resistance 0.3 lies beyond the catalog's 0.2 (with the former
    EPSD2 law this model's own 0.3 first fitted 0.185 ± 0.048); a stand-in for another effect
    also runs to the edge."""
    sp = c.spec
    return (
        c.refined
        and sp.grows_from_nothing
        and math.isfinite(c.value)
        and (
            sp.at_range_end(c.value)
            or (sp.to_u(c.value) >= 0.5 and math.isfinite(c.error) and c.value + c.error > sp.upper)
        )
    )


def _wider(sp: Spec) -> float:
    """The upper end of ``sp``'s widened range: :data:`WIDEN` × its own, at most the largest
    value the catalog accepts for the parameter (:attr:`Spec.catalog_upper`; none for a
    parameter the catalog does not hold but the widening's own)."""
    return min(sp.upper * WIDEN, sp.catalog_upper)


#: At most this many widenings of one candidate's range in a round. A fit still at the end
#: of a widened range that could grow further is widened again, up to the largest value the
#: catalog accepts: the first widening only showed that the data want more than the range
#: held, not where the score turns (heldout11 x05 and x25: the other implementation's rolling
#: resistance 0.3 fitted this model's 0.4, the end of [0, 0.4], called a lower bound while
#: the catalog accepts 0.5 and the profile beyond 0.4 was never seen).
MAX_WIDENINGS = 3


def widen_at_edge(
    ctx: _Context,
    current: Any,
    chosen: list[CandidateResult],
    base: _Score,
    scored: np.ndarray,
    pts: dict[str, dict[float, _Score]],
) -> list[CandidateResult]:
    """The ``chosen`` candidates fitted at the upper edge of their range (:func:`at_upper_edge`)
    refitted on a range :data:`WIDEN` times as wide (:func:`_widen_once`), again while the
    refit is at the edge of a range that can still grow, at most :data:`MAX_WIDENINGS` times.
    ``pts`` is not changed. Returns those refitted, each once, in their order."""
    done: list[CandidateResult] = []
    todo, own = chosen, dict(pts)
    first = {c.effect: c.spec.upper for c in chosen}
    for _ in range(MAX_WIDENINGS):
        got, own = _widen_once(ctx, current, todo, base, scored, own, first)
        done += [c for c in got if all(c is not d for d in done)]
        todo = [c for c in got if at_upper_edge(c)]
        if not todo:
            break
    return done


def _widen_once(
    ctx: _Context,
    current: Any,
    chosen: list[CandidateResult],
    base: _Score,
    scored: np.ndarray,
    pts: dict[str, dict[float, _Score]],
    first: dict[str, float],
) -> tuple[list[CandidateResult], dict[str, dict[float, _Score]]]:
    """One widening: the ``chosen`` candidates at the upper edge refitted on a range
    :data:`WIDEN` times as wide (at most up to the largest value the catalog accepts: floor
    friction's 2 is both), their evaluations so far carried over (u / WIDEN on the new axis
    is the same parameter value, bit for bit, on a linear axis from 0). ``first``: each
    range's upper end before the round's first widening (the note names the whole widening).
    Returns (those refitted, ``pts`` with their evaluations on their new axes)."""
    wide = {c.effect: _wider(c.spec) for c in chosen if at_upper_edge(c)}
    # Only those at the edge, and only where the range grows: a mis-set parameter's range may
    # lie below 0 (the gearing's [-1.375, -1.125]), so no default may stand in for "not at it".
    edge = [c for c in chosen if c.effect in wide and wide[c.effect] > c.spec.upper]
    for c in chosen:
        if c.effect in wide and c not in edge:
            c.note = (c.note + "; " if c.note else "") + "at the edge of the values the catalog accepts"
    if not edge:
        return [], pts
    ctx.say(
        "  at the edge of the search range: "
        + ", ".join(f"{c.effect} ({c.path} = {c.value:.4g} of {c.spec.upper:g})" for c in edge)
        + " refitted on "
        + ", ".join(f"[0, {wide[c.effect]:g}]" for c in edge)
    )
    carried, kept = {}, {c.effect: (c.spec, c.note) for c in edge}
    for c in edge:
        # u / 2 on a range twice as wide is the same value bit for bit; a range capped by
        # the catalog's bound maps its points to within a rounding of theirs.
        f = wide[c.effect] / c.spec.upper
        c.spec = dataclasses.replace(c.spec, upper=wide[c.effect])
        carried[c.effect] = {u / f: sc for u, sc in pts.get(c.effect, {}).items()}
        c.note = ""
    try:
        fresh = refine(ctx, current, edge, base, scored, carried)
    except (SimulationDiverged, InvalidParameterError) as e:
        # Beyond its catalog range an effect can leave the model's valid physics (adhesion
        # that holds a dropped ball to the wall): the first fits stand (refine fills a
        # candidate's fit only once all its evaluations ran), with the reason noted.
        for c in edge:
            c.spec, c.note = kept[c.effect]
            c.note = (c.note + "; " if c.note else "") + "at the edge of its range; a wider one diverges"
        ctx.say(f"  the wider range diverges ({str(e).split('.')[0]}): the first fits stand")
        return [], pts
    for c in edge:
        c.note = (c.note + "; " if c.note else "") + (
            f"search range widened from [0, {first[c.effect]:g}] to [0, {c.spec.upper:g}]"
            " (the fit was at its edge)"
        )
    return edge, pts | {c.effect: fresh.get(c.effect, carried[c.effect]) for c in edge}


def _grid_round(
    ctx: _Context,
    evaluate: _Evaluator,
    chosen: list[CandidateResult],
    vertex: dict[str, tuple[float, float] | None],
    gridded: set[str],
) -> None:
    """The grid over each candidate's search range, in one pool, then up to three rounds of
    brackets round the best point; fills ``vertex`` (effect -> (u, error in u) of the
    parabola through the bracket, or None) and ``gridded`` (fitted on the grid only)."""
    say, grid, refine, threshold = ctx.say, ctx.settings.grid, ctx.settings.refine, ctx.settings.threshold
    pts = evaluate.pts
    leader = chosen[0]
    # The screening's leader gets the full grid; a runner-up, refined as a guard against a
    # linearisation that misranks, a coarser one (two points fewer): if it is in truth the
    # better candidate, its coarse grid beats the leader's and its bracket rounds follow.
    runner_grid = max(3, grid - 2)
    say(
        f"refining {', '.join(c.effect for c in chosen)}: grid of {grid} points"
        + (f" ({runner_grid} for the runners-up)" if len(chosen) > 1 else "")
    )
    batch: list[tuple[CandidateResult, float]] = []
    for c in chosen:
        batch += [(c, float(u)) for u in np.linspace(0.0, 1.0, grid if c is leader else runner_grid)]
        # A null value inside the range needs no point of its own: the grid brackets it.
        if math.isfinite(c.linear_value) and c.spec.lower < c.linear_value < c.spec.upper:
            batch.append((c, _snap(float(c.spec.to_u(c.linear_value)))))
    evaluate(batch)
    brackets: dict[str, tuple[float, float]] = {}
    # A runner-up whose best grid point scores far above the best grid point of any
    # candidate, at a resolved minimum (a neighbour close to it: no deep, narrow dip can
    # hide between the points), cannot win the round or be claimed: its bracket rounds
    # are skipped and its fit is the grid's (trend error). The margin is twice the claim
    # threshold, or a tenth of its score where a poor fit's score jitters more.
    best_grid = {c.effect: min(sc.chi2 for sc in pts[c.effect].values()) for c in chosen}
    lead_grid = min(best_grid.values())
    gridded.clear()
    for c in chosen:
        b = best_grid[c.effect]
        u_b = min(pts[c.effect], key=lambda u: pts[c.effect][u].chi2)
        if b > lead_grid + max(2.0 * threshold, 0.1 * b) and resolved(pts[c.effect], u_b, _chi2):
            gridded.add(c.effect)
            c.note = (
                c.note + "; " if c.note else ""
            ) + f"fitted on the grid only (its best point scores {b - lead_grid:.0f} above the round's best)"
    if gridded:
        say("not refined past the grid: " + ", ".join(sorted(gridded)))
    active = [c for c in chosen if c.effect not in gridded]
    for c in chosen:
        vertex[c.effect] = None
    for round_ in range(3):
        # Bracket the best point so far between its neighbours, sample it evenly, take the
        # vertex of a parabola through the bracket (the trend's minimum, not a noise dip).
        # A vertex clearly worse than the best evaluation means χ² is not parabolic there
        # (e.g. a regime change of the charge), and a vertex whose nearest evaluations both lie
        # far above it is not resolved: up to two more rounds bracket the best evaluation.
        batch = []
        for c in active:
            uu = sorted(pts[c.effect])
            j = int(np.argmin([pts[c.effect][u].chi2 for u in uu]))
            lo, hi = uu[max(j - 1, 0)], uu[min(j + 1, len(uu) - 1)]
            brackets[c.effect] = (lo, hi)
            batch += [(c, float(u)) for u in np.linspace(lo, hi, refine + 2)[1:-1]]
        say(f"refining (round {round_ + 1}): {refine} points in each bracket")
        evaluate(batch)
        batch = []
        for c in active:
            lo, hi = brackets[c.effect]
            sub = [(u, sc.chi2) for u, sc in pts[c.effect].items() if lo - 1e-12 <= u <= hi + 1e-12]
            v = None
            if len(sub) >= 3:
                a2, b2, _ = _exact.polyfit([p[0] for p in sub], [p[1] for p in sub], 2)
                if a2 > 0:
                    v = (_snap(float(np.clip(-b2 / (2 * a2), lo, hi))), 1.0 / math.sqrt(a2))
            vertex[c.effect] = v
            if v is not None:
                batch.append((c, v[0]))
        evaluate(batch)
        again = []
        for c in active:
            v = vertex[c.effect]
            best_eval = min(sc.chi2 for sc in pts[c.effect].values())
            if v is None or pts[c.effect][v[0]].chi2 > best_eval + max(4.0, 0.1 * best_eval):
                vertex[c.effect] = None
                again.append(c)
            elif not resolved(pts[c.effect], v[0], _chi2):
                again.append(c)  # a steep minimum: bracket it again, more finely
        active = again
        if not active:
            break


def _finish(
    ctx: _Context,
    chosen: list[CandidateResult],
    pts: dict[str, dict[float, _Score]],
    fitted: Fitted,
    vertex: dict[str, tuple[float, float] | None],
    gridded: set[str],
    scored: np.ndarray,
) -> None:
    """Each candidate's fit from its evaluations: the value, its error, the score and
    discrepancy at it, and the notes on how it was found."""
    estimated, n = ctx.disc.estimated, int(scored.size)
    for c in chosen:
        cand_pts = pts[c.effect]
        if c.effect in fitted:
            u0, err_u, why = fitted[c.effect]
            # Without a parabola at the fit, the trend of all its evaluations (widened
            # until it rises well above their scatter) gives the error.
            trend = err_u if err_u is not None else points_trend_error(cand_pts, _chi2)
            c.parabola_error = err_u is not None
            if why:
                c.note = (c.note + "; " if c.note else "") + why
        else:
            v = vertex[c.effect]
            trend = points_trend_error(cand_pts, _chi2)
            if v is not None:
                u0 = v[0]
            else:
                u0 = min(cand_pts, key=lambda u: cand_pts[u].chi2)
                if c.effect not in gridded:
                    c.note = (
                        c.note + "; " if c.note else ""
                    ) + "χ² not parabolic in the bracket: best evaluation taken"
        sc = cand_pts[u0]
        inliers = inlier_scores(cand_pts, sc, scored, ctx.disc)
        if inliers is not None:
            # The mixture's score saturates far from the fit: the error is read from the
            # inliers' plain score (a parabola of the surrogate's design included).
            trend = points_trend_error(inliers, float) or trend
        c.value = c.spec.to_x(u0)
        if trend is not None:
            c.error = trend * c.spec.dx_du(u0)
        else:
            # No convex trend at all: the spacing of the evaluations round the best one is
            # the most that can be said.
            uu = sorted(cand_pts)
            j = uu.index(u0)
            half = 0.5 * (uu[min(j + 1, len(uu) - 1)] - uu[max(j - 1, 0)])
            c.error = half * c.spec.dx_du(u0)
            c.note = (
                c.note + "; " if c.note else ""
            ) + "no convex χ² trend: error = half the spacing of the evaluations"
        c.refined = True
        c.chi2 = sc.plain_chi2
        c.score = sc.chi2 if estimated else math.nan
        c.discrepancy = sc.fit
        c.dof = max(n - 1, 1)
        c.n_lost = sc.lost
        c.comparison = sc.comp
        c.table = sc.table
        c.fit_points = [(c.spec.to_x(u), s_.chi2) for u, s_ in cand_pts.items()]
        c.error_points = [(c.spec.to_x(u), inliers[u]) for u in cand_pts] if inliers is not None else []
        c.fit_comparisons = [(c.spec.to_x(u), s_.comp) for u, s_ in cand_pts.items()]
        if sc.lost:
            c.note = (c.note + "; " if c.note else "") + f"{sc.lost} rows unpredicted at the fit"
        if min(abs(u0), abs(1 - u0)) < 1e-3:
            c.note = (c.note + "; " if c.note else "") + "at the edge of the search range"
