"""Steps 1–5 as rounds: each round screens the remaining candidates on top of the model so
far, refines the best few, and the forward selection adds the best while it beats the
model before it (:func:`pmill_rs.diagnosis.verdict.selectable`); a near tie in round 0 is
followed from its runner-up too (the alternative path), and the path that holds the most
probable set is the selection."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import polars as pl

from .. import _exact
from ..comparison import Comparison
from ..errors import InvalidParameterError, invalid
from ..params import set_params
from . import camera as _camera
from . import rivals as _rivals
from . import robustness as _robust
from . import verdict as _verdict
from .candidates import Spec, _respec, _spec_model
from .context import _Context
from .probabilities import _probabilities, _top_fitted_set
from .refinement import refine, widen_at_edge
from .result import CandidateResult
from .scoring import _Score
from .screening import screen

__all__: list[str] = []

#: One round: (its baseline's score, its baseline's comparison, every candidate screened,
#: the candidates refined).
Round = tuple[_Score, Comparison, list[CandidateResult], list[CandidateResult]]


@dataclass
class Path:
    """One path of the forward selection: its rounds and its choices, in order."""

    rounds: list[Round] = field(default_factory=list)
    selected: list[CandidateResult] = field(default_factory=list)


def one_round(
    ctx: _Context,
    current: Any,
    round_specs: list[Spec],
    label: str,
    scored: np.ndarray | None,
    min_lead: float | None,
    current_comp: Comparison | None = None,
    reuse: dict[str, CandidateResult] | None = None,
) -> tuple[_Score, Comparison, np.ndarray, list[CandidateResult], list[CandidateResult]]:
    """Screen ``round_specs`` on top of ``current`` and refine the best few: (the round's
    baseline score and comparison, the scored rows, every candidate, those refined).
    ``min_lead``: in a later round, the screened Δχ² below which none is refined.
    ``reuse``: round 0's screening, whose signatures a later round projects on its own
    residuals (:func:`~pmill_rs.diagnosis.screening.screen`)."""
    say, top, threshold = ctx.say, ctx.settings.top, ctx.settings.threshold
    base, base_comp, scored, results = screen(ctx, current, round_specs, label, scored, current_comp, reuse)
    order = sorted(results, key=lambda c: -c.linear_delta_chi2)
    say("screening: " + ", ".join(f"{c.effect} {c.linear_delta_chi2:.0f}" for c in order))
    # 3. refinement of the best few: a grid for all of them in one pool, then the brackets.
    # Candidates whose screened Δχ² is below a tenth of the leader's (and below the claim
    # threshold) cannot win after a full fit unless the linearisation fails badly: only
    # the leader is refined then, which keeps the cost down.
    lead = max(order[0].linear_delta_chi2, 0.0)
    # Below a quarter of the threshold a runner-up is not refined either: on data the model
    # fits, every screened Δχ² is of the order of the jitter and refining all of them would
    # only spend simulations.
    floor = max(min(0.1 * lead, threshold), threshold / 4)
    chosen = [c for c in order[: min(top, len(order))] if c is order[0] or c.linear_delta_chi2 >= floor]
    if min_lead is not None and lead < min_lead:
        # A later round of the selection: nothing screened comes near the threshold.
        say(f"{label}: no candidate screens above Δχ² {min_lead:g}: none refined")
        return base, base_comp, scored, results, []
    if min_lead is not None:
        # Once a later round refines at all, the candidates near its leader down to half the
        # threshold are refined with it (development2 p18's truth screened 7 beside 12).
        chosen += later_round_extra(order, chosen, threshold / 2)
    else:
        # Round 0 cuts at the top few, and a near tie at the cut is the probes' curvature, not
        # the data (heldout10 w26: the true drag screened 10.8, fourth, beside 12.7, 12.0, 11.6).
        chosen += near_leader(order, chosen, threshold / 2, ROUND0_TIE_SHARE)[:MAX_ROUND0_TIES]
    aliases = _aliases(order, chosen, base, scored, threshold)
    if aliases:
        say(
            "  refining "
            + ", ".join(f"{c.effect} (signature cosine {cos:+.2f} with {x.effect})" for c, x, cos in aliases)
            + " too: the screening cannot tell them apart"
        )
        chosen = chosen + [c for c, _, _ in aliases]
    pts = refine(ctx, current, chosen, base, scored)
    # A leader whose linear estimate misled (its full fit gains nothing) left the others
    # unrefined below a tenth of its screened Δχ²: when no refined candidate reaches the
    # threshold, the next of the top few that screened above a quarter of it are refined too.
    skipped = [
        c
        for c in order[: min(top, len(order))]
        if all(c is not x for x in chosen) and c.linear_delta_chi2 >= threshold / 4
    ]
    if skipped and not any(c.delta_bic >= threshold for c in chosen):
        say(
            f"  {', '.join(c.effect for c in chosen)} gain below the threshold after the full fit:"
            f" refining {', '.join(c.effect for c in skipped)} too"
        )
        pts |= refine(ctx, current, skipped, base, scored)
        chosen = chosen + skipped
    widen_at_edge(ctx, current, chosen, base, scored, pts)
    chosen = chosen + _challenge(ctx, current, order, chosen, base, scored, pts)
    return base, base_comp, scored, results, chosen


def later_round_extra(
    order: list[CandidateResult], chosen: list[CandidateResult], min_lead: float
) -> list[CandidateResult]:
    """In a later round of the selection that refines, the candidates beyond ``chosen`` that
    are refined too: every one that screens within :data:`LATER_ROUND_SHARE` of the leader's
    Δχ² and above ``min_lead``, in screening order. What is left after a first choice is small and
    the screened Δχ² lie close together (development2 p18: 12, 10, 9 and 7, the truth
    fourth), so the top few alone may leave the truth unfitted."""
    return near_leader(order, chosen, min_lead, LATER_ROUND_SHARE)


def near_leader(
    order: list[CandidateResult], chosen: list[CandidateResult], min_lead: float, share: float
) -> list[CandidateResult]:
    """The candidates beyond ``chosen`` that screen within ``share`` of the leader's Δχ² and
    above ``min_lead``, in screening order."""
    lead = max(order[0].linear_delta_chi2, 0.0) if order else 0.0
    bar = max(share * lead, min_lead)
    return [c for c in order if c.linear_delta_chi2 >= bar and all(c is not x for x in chosen)]


def _challenge(
    ctx: _Context,
    current: Any,
    order: list[CandidateResult],
    chosen: list[CandidateResult],
    base: _Score,
    scored: np.ndarray,
    pts: dict[str, dict[float, _Score]],
) -> list[CandidateResult]:
    """Before a claim, its challengers (:data:`CHALLENGER_COSINE`): when the round's best
    full fit clears the threshold, the unrefined candidates whose signature lies near its
    own are refined too (and widened at an edge), so that the claim is weighed against
    their full fits, not against their screened estimates. Returns those refined."""
    gain = _gain(ctx.settings.select)
    threshold = ctx.settings.threshold
    fitted = [c for c in chosen if c.refined and math.isfinite(gain(c))]
    if not fitted:
        return []
    lead = max(fitted, key=gain)
    if gain(lead) < threshold:
        return []
    rivals = _aliases(order, chosen, base, scored, threshold, [lead], CHALLENGER_COSINE, MAX_CHALLENGERS)
    if not rivals:
        return []
    ctx.say(
        f"  before a claim of {lead.effect}: refining "
        + ", ".join(f"{c.effect} (signature cosine {cos:+.2f})" for c, _, cos in rivals)
        + ", its challengers"
    )
    more = [c for c, _, _ in rivals]
    pts |= refine(ctx, current, more, base, scored)
    widen_at_edge(ctx, current, more, base, scored, pts)
    return more


#: A candidate outside the round's top few is refined too when its signature, whitened by
#: the rows' σ_eff, points within this cosine of a refined one's (either sign): the
#: screening's linear Δχ² then ranks two effects that move the same rows the same way by the
#: probe's curvature, not by the data, and only full fits can tell them apart — or say "A or
#: B". On the development scan floor friction's signature lies at 0.90–0.93 to viscous
#: drag's (both slow the charge's sliding layer), at 0.56–0.78 to rolling resistance's and
#: the mill speed's; adhesion's at 0.72–0.84 to wall friction's.
ALIAS_COSINE = 0.85
#: In a later round of the selection every candidate that screens above this share of the
#: leader's Δχ² (and above half the threshold) is refined.
LATER_ROUND_SHARE = 0.5
#: At most this many such aliases are refined in a round (the closest first).
MAX_ALIASES = 2
#: Round 0 refines beyond its top few a candidate that screens within this share of the
#: leader's Δχ² (and above half the threshold): a near tie at the cut. At most
#: :data:`MAX_ROUND0_TIES` of them, the best screened first.
ROUND0_TIE_SHARE = 0.75
MAX_ROUND0_TIES = 1
#: A claim's challengers: when a round's best full fit clears the threshold, an unrefined
#: candidate that screened above a quarter of it and whose whitened signature lies within
#: this cosine of the leader's (either sign) is refined too. The screening ranks such a
#: candidate by its probe's curvature as much as by the data, and a claim is only as good
#: as the full fits it was weighed against. On the development scan viscous drag, floor
#: friction and rolling resistance, which all slow the sliding layer, lie at 0.56–0.93 to
#: one another; the alias rule (:data:`ALIAS_COSINE`) joins only the closest pair.
CHALLENGER_COSINE = 0.5
#: At most this many challengers are refined (the closest first).
MAX_CHALLENGERS = 2


def signature_cosine(a: np.ndarray, b: np.ndarray, sigma: np.ndarray) -> float:
    """The cosine of two signatures whitened by ``sigma`` (rows where either is not finite
    left out; nan when either is all zero there), from exact sums."""
    ok = np.isfinite(a) & np.isfinite(b) & np.isfinite(sigma) & (sigma > 0)
    wa, wb = (a[ok] / sigma[ok]).tolist(), (b[ok] / sigma[ok]).tolist()
    aa = _exact.fsum([x * x for x in wa])
    bb = _exact.fsum([x * x for x in wb])
    if not (aa > 0 and bb > 0):
        return math.nan
    return _exact.fsum([x * y for x, y in zip(wa, wb)]) / math.sqrt(aa * bb)


def _aliases(
    order: list[CandidateResult],
    chosen: list[CandidateResult],
    base: _Score,
    scored: np.ndarray,
    threshold: float,
    against: list[CandidateResult] | None = None,
    cosine: float = ALIAS_COSINE,
    limit: int = MAX_ALIASES,
) -> list[tuple[CandidateResult, CandidateResult, float]]:
    """The unrefined candidates that screen above a quarter of the threshold and whose
    signature is within ``cosine`` of one of ``against``'s (default: the ``chosen``):
    (candidate, the one it is closest to, their cosine), the closest first, at most
    ``limit``."""
    if order[0].linear_delta_chi2 < threshold / 4:
        return []
    bt = base.table.filter(pl.col("row").is_in(scored.tolist()))
    sigma = bt["sigma_eff"].to_numpy().astype(float)
    found = []
    for c in order:
        if (
            any(c is x for x in chosen)
            or c.linear_delta_chi2 < threshold / 4
            or c.signature.size != sigma.size
        ):
            continue
        near = [
            (x, signature_cosine(c.signature, x.signature, sigma))
            for x in (chosen if against is None else against)
            if x.signature.size == sigma.size
        ]
        near = [(x, cos) for x, cos in near if math.isfinite(cos)]
        if near:
            x, cos = max(near, key=lambda p: abs(p[1]))
            if abs(cos) >= cosine:
                found.append((c, x, cos))
    found.sort(key=lambda p: (-abs(p[2]), p[0].effect))
    return found[:limit]


def _round_specs(ctx: _Context, current: Any, remaining: list[Spec], label: str) -> list[Spec]:
    """The remaining candidates respecified for the model so far, less those that cannot
    join it."""
    out = []
    for sp in remaining:
        sp = _respec(current, sp)
        try:
            _spec_model(current, sp, sp.probe)
        except InvalidParameterError as e:
            # A candidate that cannot join what was chosen (wall_damping sets the volume
            # law's dashpot, which a chosen Hertz law does not have): not a candidate now.
            ctx.say(f"{label}: {sp.effect} cannot be combined with the model so far ({e.expected or e})")
            continue
        out.append(sp)
    return out


def forward(
    ctx: _Context, path: Path, current: Any, remaining: list[Spec], scored_rows: np.ndarray | None, first: int
) -> np.ndarray | None:
    """The forward selection from round ``first`` on, ``path.selected`` chosen so far (set
    in ``current``): appends to ``path``; returns the scored rows."""
    s = ctx.settings
    select, rule, threshold = s.select, s.rule, s.threshold
    rounds, selected = path.rounds, path.selected
    for step in range(first, s.max_effects if select else min(s.max_effects, DEFAULT_ROUNDS)):
        label = "baseline" if step == 0 else "with " + " + ".join(c.effect for c in selected)
        round_specs = _round_specs(ctx, current, remaining, label)
        if not round_specs:
            if step == 0:
                raise invalid(
                    "candidates", [sp.effect for sp in remaining], "none of them can be added to this model"
                )
            break
        # A later round refines only what screens above half the threshold (with ``select``)
        # or the whole threshold (without it: DEFAULT_LATER_LEAD).
        min_lead = None if step == 0 else threshold * (0.5 if select else DEFAULT_LATER_LEAD)
        current_comp = selected[-1].comparison if selected else None
        # Without ``select`` a later round screens with round 0's signatures
        # (:data:`REUSE_SIGNATURES`); what it refines is simulated on top of the choice.
        reuse = {c.effect: c for c in rounds[0][2]} if step > 0 and not select and REUSE_SIGNATURES else None
        base_r, comp_r, scored_rows, results_r, chosen_r = one_round(
            ctx, current, round_specs, label, scored_rows, min_lead, current_comp, reuse
        )
        rounds.append((base_r, comp_r, results_r, chosen_r))
        gain = _gain(select)
        ref_r = sorted(chosen_r, key=lambda c: -gain(c))
        ref_r = _robust_order(ctx, current, ref_r, base_r, comp_r, scored_rows, select, later=step > 0)
        if not _verdict.selectable(ref_r[0] if ref_r else None, base_r, rule, select):
            c0 = ref_r[0] if ref_r else None
            if c0 is not None and c0.robustness is not None and not c0.robustness.passes:
                ctx.say(f"{label}: {c0.effect} not selected: {'; '.join(c0.robustness.reasons)}")
            elif select and ref_r and ref_r[0].refined and ref_r[0].delta_bic >= threshold:
                c = ref_r[0]
                ctx.say(
                    f"{label}: {c.effect} not selected: its best evaluation, {c.path} = {c.value:.4g}, gains"
                    f" ΔBIC {c.delta_bic:.1f} but its better neighbour only {c.selection_delta_bic:.1f}"
                    " (a dip of the chaotic score, not a minimum)"
                )
            break
        best = ref_r[0]
        selected.append(best)
        ctx.say(f"selected {best.effect}: {best.path} = {best.value:.4g} (ΔBIC {best.delta_bic:.1f})")
        current = set_params(current, {best.path: best.value})
        remaining = [sp for sp in remaining if sp.effect != best.effect]
        if not remaining:
            break
    return scored_rows


#: Without ``select`` the selection runs at most this many rounds (``max_effects`` caps it; 1
#: gives the single-effect diagnosis): a pair of effects is the most that the held-out
#: matrices hold, and with two in the data the first alone leaves some discrepancy scale
#: implausible, which a single round could only call "outside the catalog" (heldout4: 0/10
#: pairs named, three of them outside with one of their truths as the nearest). The second
#: round screens the rest on top of the first choice; it refines only when one screens above
#: the threshold (:data:`DEFAULT_LATER_LEAD`), so a single effect mostly costs one screening
#: more and a null nothing.
DEFAULT_ROUNDS = 2
#: Without ``select`` a later round refines only when a candidate screens above this many
#: claim thresholds (with it, half of one). A refinement costs about as much as round 0's
#: (the own-model benchmark: 126 s for a wall friction that screened 7 and then failed its
#: jitter bar of 296, which made the diagnosis 1.7× as long); the pairs named on development2
#: screened 14 and 12 in their second round.
DEFAULT_LATER_LEAD = 1.0
#: Without ``select`` a later round probes only what could matter on top of the choice: a
#: candidate near nothing in round 0 whose round-0 signature (its predictions' derivative at
#: the baseline) projected on the residuals the choice leaves is near nothing too keeps that
#: projection (:data:`pmill_rs.diagnosis.screening.REUSE_BELOW`). The probes of the second
#: round were 31 s of the own-model benchmark's 220 s (the second round cost 23–29 % in all,
#: above the issue's bound of 20 %). With ``select`` every round probes every candidate on
#: top of the choice (a mis-set parameter can change the others' signatures).
REUSE_SIGNATURES = True


def _gain(select: bool) -> Any:
    return (lambda c: c.selection_delta_bic) if select else (lambda c: c.delta_bic)


def _robust_order(
    ctx: _Context,
    current: Any,
    ref_r: list[CandidateResult],
    base_r: _Score,
    comp_r: Comparison,
    scored_rows: np.ndarray,
    select: bool,
    later: bool = False,
) -> list[CandidateResult]:
    """Step 3b (:mod:`pmill_rs.diagnosis.robustness`): the round's best candidates that the
    rule would select are tested against the score's own jitter and against leaving out any
    one condition (``later``: a later round of the selection). Returns the refined
    candidates re-ordered so that the first is the best that passes (the others after it,
    in their order); when none passes, a candidate that failed comes first marked by its
    record, and the rule refuses it."""
    rule = ctx.settings.rule
    gain = _gain(select)
    tested = [c for c in ref_r if gain(c) >= rule.threshold and _verdict.selectable(c, base_r, rule, select)]
    tested = _rivals.to_test(tested, gain)
    if not tested:
        return ref_r
    robust = _robust.examine(ctx, current, tested, base_r, comp_r, scored_rows, gain)
    for c in tested:
        c.robustness = robust[c.effect]
    _camera_stage(ctx, current, tested)
    passing = [c for c in tested if c.robustness.passes]
    # One temper for the claim and the probabilities: a claim's κ, not that of a candidate
    # it outranks that failed (whose own wide steps may flip multistable rows, κ ≈ 60, and
    # would make "nothing missing" the most probable set beside a claim). When none passes,
    # the most cautious κ of those tested — in round 0 only: in a later round a choice was
    # made already, and a candidate that fails beside it must not temper the probabilities
    # of that choice (the own-model benchmark's mill speed 0.8775 was claimed beside "most
    # probable: nothing missing (P 0.77)" when a failed wall friction's κ 30 tempered them).
    ctx.temper = max([ctx.temper] + [c.robustness.temper for c in (passing or ([] if later else tested))])
    if not passing:
        return ref_r
    lead = passing[0]
    # No claim by elimination: a tested candidate that gains more than the lead but failed
    # the robustness stage is not evidence against the lead, and the lead is none against
    # it either (its own gain is the lower). The verdict is then "lead or it", not the lead.
    fragile = _rivals.outranked(lead, tested, gain)
    # Nor is it claimed alone beside a rival that failed but fits as well within the jitter.
    level = _rivals.near_failed(lead, tested, robust, gain)
    lead.alternatives = (
        [c.effect for c in fragile]
        + [c.effect for c in _rivals.alternatives(lead, tested, robust, gain)]
        + [c.effect for c in level]
    )
    for c in fragile + level:
        how = "more" if c in fragile else "nearly as much"
        ctx.say(
            f"  {c.effect} gains {how} (ΔBIC {gain(c):.1f} against {gain(lead):.1f}) but fails the robustness"
            f" stage ({'; '.join(c.robustness.reasons)}): {lead.effect} is not claimed by elimination"
        )
    if lead.alternatives:
        ctx.say(f"  {lead.effect} or {' or '.join(lead.alternatives)}: the data do not tell them apart")
    return [lead] + [c for c in ref_r if c is not lead]


def _camera_stage(ctx: _Context, current: Any, tested: list[CandidateResult]) -> None:
    """Step 3c (:mod:`pmill_rs.diagnosis.camera`), with camera tracks only: a candidate the
    tracks refute fails the robustness stage, and so does one the tracks measure at its null
    (:func:`~pmill_rs.diagnosis.camera.at_null`)."""
    if ctx.tracks is None or not tested:
        return
    t1 = time.perf_counter()
    tests = _camera.track_tests(ctx.tracks, current, tested)
    for c in tested:
        t = tests.get(c.effect)
        if t is None or c.robustness is None:
            continue
        c.robustness.camera = t
        if t.refuted:
            c.robustness.reasons.append(t.refuted)
        elif math.isfinite(t.value) and c.spec.null is not None and _camera.at_null(t, c, c.spec.null):
            c.robustness.reasons.append(
                f"the camera tracks put it at its null: {t.value:.4g} ± {t.error:.2g} (within 2 errors"
                f" of {c.spec.null:g}, alone or with the mill rows' {c.value:.4g})"
            )
        ctx.say(f"  camera tracks, {c.effect}: " + (t.refuted or _camera.describe(t)))
    ctx.timings["camera"] = ctx.timings.get("camera", 0.0) + time.perf_counter() - t1


def alternative(ctx: _Context, main: Path, specs: list[Spec], scored_rows: np.ndarray | None) -> Path:
    """A second path when round 0 is a near tie (:func:`~pmill_rs.diagnosis.verdict.near_tie`):
    two candidates that explain the same rows (a global dashpot against a wall dashpot) can
    gain within a few units of each other, and the one that loses round 0 by chance may be
    the one whose extension explains the rest. Its path is followed too, so that its sets
    enter the probabilities; otherwise the claim's probability would count only the sets of
    the path that won by chance. Empty when there is no near tie."""
    s = ctx.settings
    alt = Path()
    if not (s.select and main.selected and s.max_effects > 1 and len(specs) > 1):
        return alt
    ranked = sorted(
        (c for c in main.rounds[0][3] if c.refined and c.n_lost == 0), key=lambda c: -c.selection_delta_bic
    )
    if not (len(ranked) > 1 and ranked[0].effect == main.selected[0].effect):
        return alt
    lead, second = ranked[0], ranked[1]
    if not _verdict.near_tie(lead, second, s.rule) or not _verdict.robust(second):
        return alt
    gap = lead.selection_delta_bic - second.selection_delta_bic
    ctx.say(
        f"alternative path: {second.effect} gains ΔBIC {second.selection_delta_bic:.1f}, within {gap:.1f}"
        f" of {lead.effect}: the selection follows it too"
    )
    alt.rounds.append(main.rounds[0])
    alt.selected.append(second)
    ctx.say(
        f"selected {second.effect} (alternative path): {second.path} = {second.value:.4g}"
        f" (ΔBIC {second.delta_bic:.1f})"
    )
    current = set_params(ctx.model, {second.path: second.value})
    forward(ctx, alt, current, [sp for sp in specs if sp.effect != second.effect], scored_rows, 1)
    return alt


def choose_path(ctx: _Context, main: Path, alt: Path, n: int) -> tuple[Path, Path]:
    """(the selection, the other path): the path that holds the most probable fitted set."""
    if not alt.selected:
        return main, alt
    threshold, select = ctx.settings.threshold, ctx.settings.select
    pre = _probabilities(
        main.rounds,
        main.selected,
        None,
        n,
        threshold,
        select,
        main.selected,
        [(alt.rounds, alt.selected)],
        temper=ctx.temper,
    )
    top_pre = _top_fitted_set(pre)

    def leads(names: list[str]) -> bool:
        return bool(top_pre) and top_pre == set(names[: len(top_pre)])

    if leads([c.effect for c in alt.selected]) and not leads([c.effect for c in main.selected]):
        held = " + ".join(c.effect for c in alt.selected[: len(top_pre)])
        ctx.say(f"the alternative path holds the most probable set ({held}): it is the selection")
        return alt, main
    return main, alt
