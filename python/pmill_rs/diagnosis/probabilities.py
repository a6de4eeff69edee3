"""Step 7: the probabilities of every candidate set the selection considered (BIC weights
under a prior that charges each member the claim threshold), and the drop tests that
would tell the most probable set from its runner-up."""

from __future__ import annotations

import math
from typing import Any, Sequence, cast

import numpy as np
import polars as pl

from .. import _exact
from .._api import drop_test
from ..params import set_params
from .result import CandidateResult, _JointFit

__all__ = ["SEPARATING_DROPS", "DROP_SIGMA"]


def _probabilities(
    rounds: list[Any],
    selected: list[CandidateResult],
    joint: _JointFit | None,
    n: int,
    threshold: float,
    select: bool = False,
    path: list[CandidateResult] | None = None,
    extra: Sequence[tuple[list[Any], list[CandidateResult]]] = (),
    temper: float = 1.0,
) -> pl.DataFrame:
    """Posterior probabilities of every candidate set the selection considered, as BIC
    weights: P(set) ∝ π(set) exp(−BIC/2), BIC = S + k ln n (S the discrepancy score, or χ²
    with fixed floors; a screened-only candidate by S − its linear Δχ², a first-order
    estimate) and a prior π(set) ∝ exp(−k ``threshold``/2) for a set of k members: each
    member must earn the claim threshold in ΔBIC before its set outweighs the set without
    it. The claim rule and the probabilities then agree (the claimed set is the most
    probable one), and the prior carries what a plain BIC weight would miss: a fit to a
    chaotic simulator gains a few units of score by chance (the jitter σ_S), and with M
    candidates the best of them gains more (the single-effect benchmark matrix set the
    threshold at 10 on held-out data: no false claim on null data). A set reached twice
    (sequential and joint) keeps its lower BIC. With ``select`` a refined set is credited
    its :attr:`CandidateResult.selection_gain`, as the selection is.

    Round r scores its candidates against its own baseline, the model with the first r
    choices of ``path`` (default ``selected``; the whole selection path when the claim was
    cut short), with the discrepancy refitted to it, so its scores sit on a scale of their
    own. A set of round r therefore enters as the score its prefix had when it was chosen
    less the gain measured within round r: every set is the round-0 baseline less a chain
    of within-round gains. ``extra``: further (rounds, path) pairs, the alternative path
    of a near tie in round 0 (it shares round 0), whose sets enter the same way.

    A candidate that failed the robustness stage is credited no gain (source "not
    distinguishable"). ``temper``: κ ≥ 1 of that stage (:func:`~pmill_rs.diagnosis.robustness.temper`):
    weights exp(−BIC / 2κ), the temper of the claim's bar (κ × threshold) and errors (× √κ)."""
    ln_n = math.log(max(n, 1))
    best: dict[frozenset[str], tuple[float, int, str]] = {}

    def put(members: list[str], score: float, source: str) -> None:
        if not math.isfinite(score):
            return
        key = frozenset(members)
        bic = score + len(members) * ln_n
        if key not in best or bic < best[key][0]:
            best[key] = (bic, len(members), source)

    def walk(rounds: list[Any], path: list[CandidateResult]) -> None:
        for r, (base_r, _comp, results_r, _chosen) in enumerate(rounds):
            prefix = [c.effect for c in path[:r]]
            if r == 0:
                put([], base_r.chi2, "fit")
            # Round r re-fits the discrepancy to its own baseline (the prefix), so its scores
            # sit on a scale of their own: each of its sets enters as the prefix's score when
            # it was chosen less the gain measured within the round.
            anchor = best.get(frozenset(prefix))
            offset = (anchor[0] - len(prefix) * ln_n) - base_r.chi2 if anchor is not None and r > 0 else 0.0
            for c in results_r:
                if c.refined and c.robustness is not None and not c.robustness.passes:
                    # Not distinguishable from nothing (the robustness stage): its gain is the
                    # score's chaos, so its set is credited none.
                    put(prefix + [c.effect], offset + base_r.chi2, "not distinguishable")
                elif c.refined:
                    fitted = c.score if math.isfinite(c.score) else c.chi2
                    # The gain not credited to a dip at one evaluation (selection_gain).
                    put(
                        prefix + [c.effect],
                        offset + fitted + (c.delta_chi2 - c.selection_gain if select else 0.0),
                        "fit",
                    )
                else:
                    gain = (
                        c.linear_delta_score if math.isfinite(c.linear_delta_score) else c.linear_delta_chi2
                    )
                    if math.isfinite(gain):
                        put(prefix + [c.effect], offset + base_r.chi2 - max(gain, 0.0), "screened")

    walk(rounds, selected if path is None else path)
    for rounds_x, path_x in extra:
        walk(rounds_x, path_x)
    if joint is not None and joint.accepted:
        put([c.effect for c in selected], joint.score.chi2, "joint")
    items = sorted(best.items(), key=lambda kv: kv[1][0])
    b0 = best.get(frozenset(), (math.nan, 0, ""))[0]
    bics = np.array([v[0] for _, v in items])
    log_prior = np.array([-0.5 * threshold * v[1] for _, v in items])
    lw = -0.5 * bics / max(float(temper), 1.0) + log_prior
    w = _exact.exp(lw - lw.max())
    w = w / _exact.fsum(w.tolist())
    order_idx = np.argsort(-w, kind="stable")
    items = [items[i] for i in order_idx]
    bics, w = bics[order_idx], w[order_idx]
    order = {name: i for i, name in enumerate([c.effect for c in selected])}

    def label(key: frozenset[str]) -> str:
        return "nothing missing" if not key else " + ".join(sorted(key, key=lambda e: (order.get(e, 99), e)))

    return pl.DataFrame(
        {
            "set": [label(k) for k, _ in items],
            "members": [sorted(k) for k, _ in items],
            "k": [v[1] for _, v in items],
            "score": [v[0] - v[1] * ln_n for _, v in items],
            "bic": bics,
            "delta_bic": [b0 - v[0] for _, v in items],
            "probability": w,
            "source": [v[2] for _, v in items],
        },
        schema={
            "set": pl.Utf8,
            "members": pl.List(pl.Utf8),
            "k": pl.Int64,
            "score": pl.Float64,
            "bic": pl.Float64,
            "delta_bic": pl.Float64,
            "probability": pl.Float64,
            "source": pl.Utf8,
        },
    )


#: Drop tests :func:`_separating_tests` tries: surfaces × impact speeds (m/s).
SEPARATING_DROPS: tuple[tuple[str, float], ...] = tuple(
    (surf, v) for surf in ("wall", "ball") for v in (0.5, 2.0, 4.0)
)
#: Standard uncertainty assumed for a drop test the table lacks (the independent data's).
DROP_SIGMA: dict[str, float] = {"restitution": 0.01, "contact_duration": 1e-6}


def _top_fitted_set(probabilities: pl.DataFrame) -> set[str]:
    """The members of the most probable set that was fitted (not only screened)."""
    fitted = probabilities.filter(pl.col("source") != "screened")
    return set(fitted["members"][0].to_list()) if fitted.height else set()


def _set_values(
    rounds: list[Any],
    path_selected: list[CandidateResult],
    joint: _JointFit | None,
    extra: Sequence[tuple[list[Any], list[CandidateResult]]] = (),
) -> dict[frozenset[str], dict[str, float]]:
    """The fitted parameter values of every fitted candidate set (as in :func:`_probabilities`):
    the chosen prefix at its sequential values plus the round's candidate; the joint refit's
    values for the whole selected set; ``extra`` as there."""
    out: dict[frozenset[str], dict[str, float]] = {frozenset(): {}}
    for rounds_x, path_x in [(rounds, path_selected), *extra]:
        for r, (_base, _comp, results_r, _chosen) in enumerate(rounds_x):
            prefix = {c.path: c.value for c in path_x[:r]}
            names = [c.effect for c in path_x[:r]]
            for c in results_r:
                if c.refined and math.isfinite(c.value):
                    out.setdefault(frozenset(names + [c.effect]), {**prefix, c.path: c.value})
    if joint is not None and joint.accepted:
        out[frozenset(c.effect for c in path_selected[: len(joint.paths)])] = dict(joint.values)
    return out


def _separating_tests(
    model: Any, meas: pl.DataFrame, a: dict[str, float], b: dict[str, float]
) -> pl.DataFrame:
    """Drop tests that would tell two fitted candidate sets apart: each set's prediction of
    restitution and contact duration on the wall and on a ball at 0.5, 2 and 4 m/s, and the
    difference in standard uncertainties of such a measurement (the table's median σ of that
    observable, else :data:`DROP_SIGMA`), largest first. Drop tests cost milliseconds, and
    two sets that the mill cannot tell apart often differ there: a global dashpot against a
    wall dashpot plus a drag differ in the ball-on-ball restitution."""
    ma, mb = set_params(model, a), set_params(model, b)
    sig = {}
    for o, default in DROP_SIGMA.items():
        rows = (
            meas.filter(pl.col("observable") == o)["sigma"]
            if "observable" in meas.columns
            else pl.Series([], dtype=pl.Float64)
        )
        sig[o] = float(cast(float, rows.median())) if rows.len() else default
    recs = []
    for surface, v in SEPARATING_DROPS:
        da, db = drop_test(ma, v, surface), drop_test(mb, v, surface)
        for o in DROP_SIGMA:
            xa, xb = float(getattr(da, o)), float(getattr(db, o))
            recs.append(
                {
                    "observable": o,
                    "surface": surface,
                    "impact_speed": v,
                    "top": xa,
                    "runner_up": xb,
                    "sigma": sig[o],
                    "z": abs(xa - xb) / sig[o],
                }
            )
    return pl.DataFrame(recs).sort("z", descending=True)
