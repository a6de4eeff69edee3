"""When does the diagnosis claim? The verdict rule, in one place (ΔBIC = S_before − S_fit − k ln n):

1. Claim the best refined candidate if ΔBIC ≥ ``threshold`` (10), it predicts every row, and
   its discrepancy scales are all plausible (≤ ``plausible`` = 5 × τ0) or it removes ≥ EXPLAINED,
   and it passes the robustness stage (:mod:`pmill_rs.diagnosis.robustness`: ΔBIC above the
   score's jitter bar, 2 errors from its null, no single condition carrying it; :func:`robust`).
2. The forward selection (without ``select`` two rounds at most,
   :data:`~pmill_rs.diagnosis.selection.DEFAULT_ROUNDS`, a later member claimed only when
   decisive, :func:`decisive_extension`, or needed, :func:`completes`; ``max_effects`` with
   it): a round's best joins on ΔBIC ≥ threshold, every row predicted and the robustness
   stage passed; the set as a whole must then pass rule 1.
3. Nothing claimed: the model *fits* if the baseline's scales are plausible, else *outside the catalog*.
4. Fixed floors (``discrepancy="fixed"``): "plausible" is χ²/dof ≤ ``acceptable`` (2).
5. A claim that leaves χ²/dof above the baseline's is none (:func:`worse_than_baseline`).
6. Camera tracks showing a force no catalog effect makes put the verdict outside the catalog,
   a claim becoming the nearest candidate (:func:`tracks_outside`). Outside the catalog the
   verdict names the nearest candidate (:func:`nearest`).

:data:`EXPLAINED` is the share of the baseline's excess misfit (χ² at the prior-centre
discrepancy, above its dof) removed. With ``select`` a round's gain is its
:attr:`~pmill_rs.diagnosis.CandidateResult.selection_gain` (a dip at one evaluation earns
nothing), the claim is the most probable set of the probabilities
(:func:`most_probable_prefix`), and below P = :data:`DECISIVE` it is called not decisive.
Every constant that decides a claim is here; :func:`verdict` is the rule as a pure function
of the scores, :func:`claimable` and :func:`selectable` its per-candidate parts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Iterable

import polars as pl

from .. import measurements as _meas
from ..tracks.weak_form import catalog_effects

if TYPE_CHECKING:  # types only: the rule reads the records, it builds none of them
    from ..comparison import EnsembleInfo
    from ..discrepancy import Fit
    from .result import CandidateResult, _JointFit
    from .scoring import _Score

__all__ = [
    "THRESHOLD",
    "ACCEPTABLE",
    "PLAUSIBLE",
    "EXPLAINED",
    "DECISIVE",
    "ALTERNATIVE_GAP",
    "SEPARATES_Z",
    "NOT_DECISIVELY_BETTER",
    "Rule",
    "Verdict",
    "implausible",
    "claimable",
    "verdict",
    "nearest",
    "decisive_extension",
    "completes",
    "last_member_cut",
    "undecided_clause",
    "needed_clause",
    "worse_than_baseline",
    "tracks_outside",
    "tracks_clause",
]

#: ΔBIC a claim needs by default: "very strong evidence" (Kass & Raftery); the held-out
#: single-effect benchmark matrix made no false claim on null data at 10.
THRESHOLD = 10.0
#: The largest χ²/dof a claim may leave with fixed floors (``discrepancy="fixed"``).
ACCEPTABLE = 2.0
#: A discrepancy scale beyond this multiple of its prior centre τ0 is more than
#: implementations of one model differ by (the log-normal prior's upper 5 % point at w = 1).
PLAUSIBLE = 5.0
#: Share of the baseline's excess misfit (at the prior-centre discrepancy) a candidate must
#: remove to be claimed although some discrepancy scale it leaves is still implausible.
EXPLAINED = 0.75
#: Below this probability of the most probable set the verdict calls it not decisive.
DECISIVE = 0.9
#: Round 0 is a near tie when its runner-up gains within this many claim thresholds of its
#: leader (ΔBIC): the selection is then followed from the runner-up too. At 1, a runner-up
#: e^(−threshold/2) as probable as the leader (0.7 % at 10) still gets its path: a held-out
#: pair (wall_damping + viscous_drag) was claimed as a global dashpot at P 0.93 because
#: the wall dashpot lost round 0 and its extension was never fitted.
ALTERNATIVE_GAP = 1.0
#: A drop test separates two candidate sets when their predictions differ by this many
#: standard uncertainties of the measurement.
SEPARATES_Z = 3.0
#: A single claim is "not decisively better" than a claimable runner-up within this ΔBIC
#: (e^(−3) ≈ 5 % as probable).
NOT_DECISIVELY_BETTER = 6.0


@dataclass(frozen=True)
class Rule:
    """The settings that decide a claim (see the module docstring)."""

    threshold: float = THRESHOLD
    acceptable: float = ACCEPTABLE
    plausible: float = PLAUSIBLE
    estimated: bool = True
    """The discrepancy is estimated (the score S); False: fixed floors (χ²)."""
    prior: dict[str, tuple[str, float]] = field(default_factory=dict)
    """The discrepancy prior the user gave, over the defaults (for the counting-rule hint)."""


@dataclass
class Verdict:
    """The verdict: its text (before the probabilities' clauses), what is claimed."""

    text: str
    fits: bool
    outside_catalog: bool
    selected: list[CandidateResult]
    """What is claimed (empty when nothing is)."""
    partial: list[CandidateResult]
    """A selected set refused as a whole (it leaves an implausible discrepancy; rules 5 and 6:
    χ²/dof above the baseline's, a force in the tracks the catalog lacks)."""


def implausible(fit: Fit, plausible: float) -> dict[str, tuple[float, float]]:
    """Observables whose fitted discrepancy scale τ exceeds ``plausible`` × τ0: name -> (τ,
    bound)."""
    return {o: (t, plausible * t0) for o, (t, t0) in fit.scales().items() if t > plausible * t0}


def share(before: Fit | None, after: Fit | None) -> float:
    """The share of the excess misfit before (χ² at the prior-centre discrepancy, above its
    dof) that is gone after: a yardstick common to both models."""
    if before is None or after is None:
        return math.nan
    excess = before.chi2_at_prior - before.n
    return (before.chi2_at_prior - after.chi2_at_prior) / excess if excess > 0 else math.nan


def leaves_plausible(c: CandidateResult, rule: Rule) -> bool:
    """The candidate's fit leaves every discrepancy scale plausible and predicts every row."""
    return c.discrepancy is not None and not implausible(c.discrepancy, rule.plausible) and c.n_lost == 0


def claimable(c: CandidateResult, base: _Score, rule: Rule) -> bool:
    """Rule 1 for one candidate against the model before it (``base``)."""
    if not c.refined or c.delta_bic < rule.threshold or not robust(c):
        return False
    if not rule.estimated:
        return c.chi2_dof <= rule.acceptable
    # Explains the data better than the discrepancy alone can, and either leaves a
    # plausible discrepancy or removes nearly all (EXPLAINED) of the misfit — the rest
    # then points to a further, smaller effect, which the next round looks for.
    return c.n_lost == 0 and (leaves_plausible(c, rule) or share(base.fit, c.discrepancy) >= EXPLAINED)


def selectable(best: CandidateResult | None, base: _Score, rule: Rule, select: bool) -> bool:
    """Whether a round's best candidate joins the selection. It only has to beat the model
    before it (with ``select``, by its :attr:`~CandidateResult.selection_delta_bic`): with
    two effects in the data neither alone leaves a plausible discrepancy, and whether the
    chosen set as a whole explains the data is judged after the last round (:func:`verdict`,
    rule 1). With fixed floors and without ``select``: :func:`claimable`."""
    if best is None:
        return False
    if not select and not rule.estimated:
        return claimable(best, base, rule)
    # Without ``select`` too (at most DEFAULT_ROUNDS): a round's best that leaves some scale
    # implausible joins, and the next round looks for the second effect; the set is judged
    # as a whole by :func:`verdict`, so that a lone such choice is still refused there.
    gain = best.selection_delta_bic if select else best.delta_bic
    return bool(best.refined and gain >= rule.threshold and best.n_lost == 0 and robust(best))


def robust(c: CandidateResult) -> bool:
    """The candidate passed the robustness stage (:mod:`pmill_rs.diagnosis.robustness`:
    above the score's jitter bar, clear of its null, carried by no single condition), or
    was not tested there (a rule applied to scores alone, as in the tests of this module)."""
    r = getattr(c, "robustness", None)
    return r is None or bool(r.passes)


def near_tie(lead: CandidateResult, second: CandidateResult, rule: Rule) -> bool:
    """Round 0's runner-up gains ΔBIC ≥ threshold itself and lies within
    :data:`ALTERNATIVE_GAP` thresholds of the leader: its path is followed too."""
    gap = lead.selection_delta_bic - second.selection_delta_bic
    return second.selection_delta_bic >= rule.threshold and gap < ALTERNATIVE_GAP * rule.threshold


def most_probable_prefix(top_set: set[str], names: list[str]) -> int | None:
    """The claim is the most probable set: when that (``top_set``, the most probable fitted
    set) is a shorter prefix of the selection ``names``, its length; else None."""
    k_top = len(top_set)
    if top_set != set(names) and top_set == set(names[:k_top]):
        return k_top
    return None


def decisive_extension(p_without: float) -> bool:
    """Without ``select``, a later member is claimed only when the set without it is
    improbable, P < 1 − :data:`DECISIVE`: the default verdict has no "not decisive" for a
    set, so a second effect it names must be decisive (the set with it, or an "A or B" of such
    sets, holds P ≥ DECISIVE against the first alone). On development2 p22 a wrong adhesion
    passed its jitter bar by 0.8 and its set reached P 0.55 against 0.44 without it."""
    return not (p_without >= 1.0 - DECISIVE)


def completes(selected: list[CandidateResult], rule: Rule) -> bool:
    """Without ``select``, a later member that is not decisive by the probabilities
    (:func:`decisive_extension`) is claimed still when the data refuse the set without it and
    accept the set with it: the members before it leave some discrepancy scale implausible
    (more than implementations of one model differ by), and with it every scale is plausible
    and every row predicted. It has passed its own robustness stage (above its jitter bar, 2
    errors from its null, no single condition carrying it) to be selected at all. The
    probabilities weigh only its gain, against the temper of the score's jitter; what the
    set without it leaves is evidence they do not weigh: the first member alone is not a
    model of these data. heldout11 x22 (wall damping 1.8e9 + rolling resistance 0.2):
    the wall damping alone left impacts per revolution at a scale of 0.144 (> 0.1); the
    rolling resistance cleared its bar of 27.1 by 9.2 and its set had P 0.83 against 0.15.
    development2 p22, whose wrong adhesion (P 0.55 against 0.44) made the decisive rule, is
    now named whole by that rule itself (wall damping + rolling resistance, P 1.00)."""
    if not rule.estimated or len(selected) < 2:
        return False
    before, last = selected[-2], selected[-1]
    if before.discrepancy is None or not implausible(before.discrepancy, rule.plausible):
        return False
    return robust(last) and leaves_plausible(last, rule)


def last_member_cut(
    k_top: int | None, n_names: int, p_without: float, needed: Callable[[], bool]
) -> tuple[int | None, str]:
    """Without ``select``: where a selection of ``n_names`` effects is cut, and why. ``k_top``
    is :func:`most_probable_prefix`'s cut (None: the whole set is the most probable),
    ``p_without`` the probability of the set without the last member, ``needed`` whether
    the last member :func:`completes` the set. Returns (the cut, ``"needed"`` / ``"undecided"``
    / ``""``):

    - the whole set most probable but not decisive against the set without the last
      (:func:`decisive_extension`): the last is claimed when needed, else cut ("undecided");
    - the set without the last the most probable (``k_top`` one short): the last is claimed
      still when needed. The probabilities weigh its gain against one temper for all sets,
      the first member's when that is the larger, and the set without it is refused by the
      data (heldout12 y17: a wall friction that passed its own bar of 14.0 by 58, its set at
      P 0.023 under the wall damping's κ 28.2, the wall damping alone leaving four scales
      implausible: "outside the catalog");
    - any other cut, or a decisive whole set, stands."""
    if k_top is None and decisive_extension(p_without):
        return None, ""
    if k_top not in (None, n_names - 1):
        return k_top, ""
    if needed():
        return None, "needed"
    return (n_names - 1, "undecided") if k_top is None else (k_top, "")


def needed_clause(selected: list[CandidateResult], rule: Rule, p_with: float, p_without: float) -> str:
    """The verdict's clause for a later member claimed by :func:`completes`, not by the
    probabilities: why it is claimed although they are not decisive."""
    before = selected[-2].discrepancy
    left = implausible(before, rule.plausible) if before is not None else {}
    # The set without it the more probable (:func:`last_member_cut`): said so, not "not decisive".
    why = "the probabilities favour the set without it" if p_with < p_without else "not decisive"
    return (
        f"; {selected[-1].effect} is claimed although {why} (P = {p_with:.2g} with it,"
        f" {p_without:.2g} without): without it the model misses {_scales_text(left)}"
        " by more than implementations differ"
    )


def undecided_clause(name: str, p_with: float, p_without: float) -> str:
    """The verdict's clause for a later member not claimed by :func:`decisive_extension`."""
    return (
        f"; a further effect, {name}, is possible but not decisive (P = {p_with:.2f} with it,"
        f" {p_without:.2f} without): not claimed"
    )


def nearest(best: CandidateResult | None, partial: Iterable[CandidateResult] = ()) -> CandidateResult | None:
    """The catalog candidate nearest the data when nothing is claimed: the first of a set
    refused as a whole (``partial``), else ``best``, round 0's best refined candidate by ΔBIC;
    None without a refined fit."""
    c = next(iter(partial), best)
    if c is None or not c.refined or not math.isfinite(c.value):
        return None
    return c


def _nearest_text(c: CandidateResult, value: float | None = None, error: float | None = None) -> str:
    v = c.value if value is None else value
    e = c.error if error is None else error
    return f"nearest: {c.effect} ({c.path} = {v:.4g} ± {e:.2g})"


def _outside_head(
    near: CandidateResult | None, values: dict[str, float], errors: dict[str, float] | None = None
) -> str:
    """The head of a verdict outside the catalog, naming the nearest candidate when there is one."""
    if near is None:
        return "outside the catalog"
    return "outside the catalog, " + _nearest_text(near, values.get(near.path), (errors or {}).get(near.path))


def chi2_dof_after(selected: list[CandidateResult], n: int, joint: _JointFit | None) -> float:
    """The χ²/dof the claimed set leaves (Σ z² at the fit's own discrepancy, as the verdict
    states it beside the baseline's): the joint refit's when it was accepted, else the last
    selected's fit (which holds the choices before it)."""
    chi2_end = joint.score.plain_chi2 if joint is not None and joint.accepted else selected[-1].chi2
    return chi2_end / max(n - len(selected), 1)


def _describe(c: CandidateResult, v: float, e: float, ranked: list[CandidateResult] | None = None) -> str:
    if c.spec.kind == "parameter":
        was = c.spec.null if c.spec.null is not None else float("nan")
        text = f"mis-set parameter: {c.path} = {v:.4g} ± {e:.2g} (the model has {was:.4g}; calibrate it)"
    else:
        text = f"missing effect: {c.effect} with {c.path} = {v:.4g} ± {e:.2g}"
    if c.spec.at_range_end(v):
        # The fit stopped at the end of the widest range it may take: the data want at least
        # this much, and the error is the parabola's at the range's end, not the data's.
        text += f" (at the end of its search range, {c.spec.upper:g}: a lower bound, its error the range's)"
    alts = [a for a in (ranked or []) if a.effect in c.alternatives]
    # An alternative that gains more than the claim, or nearly as much, but failed the
    # robustness stage: the claim stands only as "this or that", with the reason the other
    # was not claimed.
    fragile = [a for a in alts if a.robustness is not None and not a.robustness.passes]
    alts = [a for a in alts if a not in fragile]
    if fragile:
        # A failed rival that gains more, or nearly as much (within the jitter margin below
        # the claim: rivals.near_failed).
        text += " — or " + " or ".join(
            f"{a.effect} ({a.path} = {a.value:.4g} ± {a.error:.2g}), which gains"
            f" {'more' if a.delta_bic > c.delta_bic else 'nearly as much'} (ΔBIC {a.delta_bic:.1f}"
            f" against {c.delta_bic:.1f}) but is not robust ({'; '.join(a.robustness.reasons)})"
            for a in fragile
        )
        text += ": the data do not tell them apart"
    if alts:
        text += (
            " — or "
            + " or ".join(
                f"{a.effect} ({a.path} = {a.value:.4g} ± {a.error:.2g}, ΔBIC {a.delta_bic:.1f})" for a in alts
            )
            + f": the data do not tell them apart (ΔBIC {c.delta_bic:.1f} against "
            + ", ".join(f"{a.delta_bic:.1f}" for a in alts)
            + (
                f", within the score's jitter σ_J {c.robustness.jitter:.2g}"
                if c.robustness is not None
                else ""
            )
            + ")"
        )
    return text


def not_robust_text(ranked: list[CandidateResult]) -> str:
    """The candidates that gained ΔBIC ≥ threshold but failed the robustness stage ("" when
    none did): not distinguishable from nothing, with their numbers."""
    failed = [c for c in ranked if getattr(c, "robustness", None) is not None and not c.robustness.passes]
    if not failed:
        return ""
    return "; not distinguishable from nothing: " + "; ".join(
        f"{c.effect} ({c.path} = {c.value:.3g} ± {c.error:.2g}): " + "; ".join(c.robustness.reasons)
        for c in failed
    )


def _scales_text(bad: dict[str, tuple[float, float]]) -> str:
    return ", ".join(f"{o} (scale {t:.3g} > {b:.3g})" for o, (t, b) in bad.items())


def _claim_text(
    selected: list[CandidateResult],
    ranked: list[CandidateResult],
    base: _Score,
    n: int,
    rule: Rule,
    joint: _JointFit | None,
    values: dict[str, float],
    errors: dict[str, float],
    final_fit: Fit | None,
    pools: list[list[CandidateResult]] | None = None,
) -> str:
    # Each member's "or" is among the candidates of its own round (``pools``; round 0's: ``ranked``).
    pool = [pools[k] if pools is not None and k < len(pools) else ranked for k in range(len(selected))]
    text = "; ".join(_describe(c, values[c.path], errors[c.path], pool[k]) for k, c in enumerate(selected))
    text += (
        " (ΔBIC "
        + ", ".join(f"{c.delta_bic:.1f}" for c in selected)
        + " over the model before each; χ²/dof "
        + f"{base.plain_chi2 / n:.3g} → {chi2_dof_after(selected, n, joint):.3g})"
    )
    margin = NOT_DECISIVELY_BETTER
    others = [
        c
        for c in ranked[1:]
        if claimable(c, base, rule)
        and selected[0].delta_bic - c.delta_bic < margin
        and c.effect not in selected[0].alternatives
        and c.robustness is None
    ]
    if others and len(selected) == 1:
        text += "; not decisively better than " + ", ".join(
            f"{c.effect} (ΔBIC {c.delta_bic:.1f})" for c in others
        )
    left = implausible(final_fit, rule.plausible) if (rule.estimated and final_fit is not None) else {}
    if left:
        text += (
            "; still beyond a plausible discrepancy: "
            + _scales_text(left)
            + ": a further effect, or one outside the catalog"
        )
    return text


def _outside_text(
    base: _Score,
    best: CandidateResult | None,
    partial: list[CandidateResult],
    rule: Rule,
    values: dict[str, float],
    final_fit: Fit | None,
    base_bad: dict[str, tuple[float, float]],
) -> str:
    assert base.fit is not None
    what = _scales_text(base_bad)
    hint = ""
    stated = rule.prior
    unstated = [
        o for o in base_bad if o in _meas.RULED and base.fit.prior[o][1] > stated.get(o, ("", 0.0))[1]
    ]
    if unstated:
        hint = (
            "; the rows state no counting_rule: if the measurement counted departures by"
            " another rule, say which (measurements.COUNTING_RULES)"
        )
    head = _outside_head(nearest(best, partial), values)
    misses = f"{head}: the model misses {what} by more than implementations differ"
    if len(partial) > 1:
        return (
            f"{misses}; the best set found, "
            + " + ".join(f"{c.effect} ({c.path} = {values.get(c.path, c.value):.3g})" for c in partial)
            + ", still leaves "
            + ", ".join(implausible(final_fit, rule.plausible) if final_fit is not None else {})
            + " implausible: an effect outside the catalog (see pmill_rs.trajectory)"
            + hint
        )
    # A lone choice refused (the second round found nothing to add to it): said of it alone.
    best = partial[0] if partial else best
    if best is not None and best.delta_bic >= rule.threshold:
        left = implausible(best.discrepancy, rule.plausible) if best.discrepancy is not None else {}
        if not left and best.n_lost == 0:
            # Refused by the robustness stage, not by what it leaves: its reasons follow.
            return f"{misses}; no candidate explains it above the score's own jitter" + hint
        return (
            f"{misses}; {best.effect} gains ΔBIC {best.delta_bic:.1f} but still leaves "
            + (", ".join(left) if left else f"{best.n_lost} rows unpredicted")
            + (" implausible" if left else "")
            + ": an effect outside the catalog (see pmill_rs.trajectory), or several at once"
            + hint
        )
    return (
        f"{misses}, and no candidate improves it by ΔBIC ≥ {rule.threshold:g} (see pmill_rs.trajectory)"
        + hint
    )


def _fixed_text(base: _Score, best: CandidateResult | None, n: int, rule: Rule) -> tuple[str, bool]:
    """The verdict with fixed floors when nothing is claimed: (text, the model fits)."""
    threshold, acceptable = rule.threshold, rule.acceptable
    if base.chi2 / n <= acceptable and (best is None or best.delta_bic < threshold):
        return (
            f"the model fits (no missing effect): χ²/dof = {base.chi2 / n:.3g} and no candidate beats it"
            f" by ΔBIC ≥ {threshold:g}"
        ), True
    head = _outside_head(nearest(best), {})
    if best is not None and best.delta_bic >= threshold:
        return (
            f"{head}: no candidate explains the misfit: {best.effect} improves χ² by {best.delta_chi2:.0f} "
            f"but leaves χ²/dof = {best.chi2_dof:.3g} > {acceptable:g}: an effect outside the catalog "
            "(see pmill_rs.trajectory), or several at once"
        ), False
    return (
        f"{head}: no candidate explains the misfit (χ²/dof = {base.chi2 / n:.3g}): none improves"
        f" it by ΔBIC ≥ {threshold:g}; an effect outside the catalog (see pmill_rs.trajectory)?"
    ), False


def verdict(
    selected: list[CandidateResult],
    ranked: list[CandidateResult],
    base: _Score,
    n: int,
    rule: Rule,
    *,
    select: bool = False,
    joint: _JointFit | None = None,
    values: dict[str, float] | None = None,
    errors: dict[str, float] | None = None,
    final_fit: Fit | None = None,
    pools: list[list[CandidateResult]] | None = None,
) -> Verdict:
    """The verdict from the scores: ``selected``, the selection (the most probable set);
    ``ranked``, round 0's refined candidates best first (ΔBIC); ``base``, the baseline's
    score over ``n`` rows; ``values`` and ``errors`` of the claims (default: the
    candidates' own fits); ``final_fit``, the discrepancy the whole set leaves (default:
    the last selected's, or the baseline's); ``pools``, the refined candidates of the
    round each member was chosen in (its "A or B" is among them; default: ``ranked``).
    Rules 1–4 of the module docstring. ``select`` no longer changes the rule (the set is
    judged as a whole in both modes since the default has a second round); it is kept so
    that callers passing it still work."""
    values = {c.path: c.value for c in selected} if values is None else values
    errors = {c.path: c.error for c in selected} if errors is None else errors
    if final_fit is None:
        final_fit = selected[-1].discrepancy if selected else base.fit
    best = ranked[0] if ranked else None
    partial: list[CandidateResult] = []
    if selected and rule.estimated and final_fit is not None and base.fit is not None:
        # The chosen set must explain the data as a whole: a plausible discrepancy left, or
        # nearly all (EXPLAINED) of the baseline's misfit removed; otherwise nothing is
        # claimed and the verdict says how far the best set got.
        if implausible(final_fit, rule.plausible) and not share(base.fit, final_fit) >= EXPLAINED:
            partial, selected = selected, []
    if selected:
        text = _claim_text(selected, ranked, base, n, rule, joint, values, errors, final_fit, pools)
        return Verdict(text, False, False, selected, partial)
    if not rule.estimated:
        text, fits = _fixed_text(base, best, n, rule)
        return Verdict(text, fits, not fits, selected, partial)
    assert base.fit is not None
    base_bad = implausible(base.fit, rule.plausible)
    shaky = not_robust_text(ranked)
    if not base_bad:
        lead = (
            f"; the best candidate, {best.effect}, gains ΔBIC {best.delta_bic:.1f} < {rule.threshold:g}"
            if best is not None and not shaky
            else ""
        )
        text = (
            "the model fits (no missing effect): the misfit is within a plausible model discrepancy"
            + lead
            + shaky
        )
        return Verdict(text, True, False, selected, partial)
    text = _outside_text(base, best, partial, rule, values, final_fit, base_bad) + shaky
    return Verdict(text, False, True, selected, partial)


def _fits_alone(base: _Score, n: int, rule: Rule) -> bool:
    """Rule 3 (4 with fixed floors) when nothing is claimed: the baseline's discrepancy is
    plausible."""
    if not rule.estimated or base.fit is None:
        return base.chi2 / n <= rule.acceptable
    return not implausible(base.fit, rule.plausible)


def worse_than_baseline(
    v: Verdict,
    ranked: list[CandidateResult],
    base: _Score,
    n: int,
    rule: Rule,
    *,
    joint: _JointFit | None = None,
    values: dict[str, float] | None = None,
    errors: dict[str, float] | None = None,
) -> Verdict:
    """Rule 5: a claim that leaves χ²/dof (:func:`chi2_dof_after`) above the baseline's is
    not a claim — its score gained by shrinking the discrepancy, not by fitting better. The
    set is refused as a whole (:attr:`Verdict.partial`), and the verdict says so beside rule 3's
    (the model fits, or outside the catalog with the nearest candidate). ``v`` itself otherwise."""
    if not v.selected:
        return v
    sel, values, errors = v.selected, values or {}, errors or {}
    before, after = base.plain_chi2 / n, chi2_dof_after(v.selected, n, joint)
    if not after > before:
        return v
    why = (
        " + ".join(f"{c.effect} ({c.path} = {values.get(c.path, c.value):.4g})" for c in sel)
        + f" gains ΔBIC {', '.join(f'{c.delta_bic:.1f}' for c in sel)} but leaves χ²/dof {after:.3g},"
        f" above the {before:.3g} of the model as it is: not a claim"
    )
    if _fits_alone(base, n, rule):
        within = (
            "the misfit is within a plausible model discrepancy"
            if rule.estimated
            else f"χ²/dof = {base.chi2 / n:.3g} ≤ {rule.acceptable:g}"
        )
        return Verdict(f"the model fits (no missing effect): {within}; {why}", True, False, [], list(sel))
    head = _outside_head(nearest(ranked[0] if ranked else None, sel), values, errors)
    if rule.estimated and base.fit is not None:
        bad = _scales_text(implausible(base.fit, rule.plausible))
        miss = f"the model misses {bad} by more than implementations differ"
    else:
        miss = f"χ²/dof = {base.chi2 / n:.3g} > {rule.acceptable:g}"
    return Verdict(f"{head}: {miss}; {why}", False, True, [], list(sel))


def tracks_outside(
    v: Verdict,
    lacking: dict[str, tuple[float, float]],
    ranked: list[CandidateResult],
    *,
    values: dict[str, float] | None = None,
    errors: dict[str, float] | None = None,
) -> Verdict:
    """Rule 6: camera tracks whose regression selects a force no catalog effect makes
    (``lacking``: term -> (coefficient, error), :func:`pmill_rs.tracks.uncatalogued`) put the
    verdict outside the catalog whatever the mill data alone say: a claim is refused as a
    whole and its first member is the nearest candidate; the mill data's own verdict
    follows. ``v`` itself when nothing is lacking."""
    if not lacking:
        return v
    values, errors = values or {}, errors or {}
    refused = list(v.selected or v.partial)
    forces = " and ".join(f"{t}, coefficient {c:.3g} ± {e:.2g}" for t, (c, e) in lacking.items())
    text = f"outside the catalog: the camera tracks show a force the catalog lacks ({forces})"
    near = nearest(ranked[0] if ranked else None, refused)
    if near is not None:
        text += "; " + _nearest_text(near, values.get(near.path), errors.get(near.path))
    # The mill data's own verdict, without repeating its head.
    own = _outside_head(nearest(ranked[0] if ranked else None, v.partial), values) + ": "
    if v.outside_catalog and v.text.startswith(own):
        mill = "are outside the catalog too: " + v.text[len(own) :]
    else:
        mill = ("would claim: " if v.selected else "say: ") + v.text
    return Verdict(f"{text}; the mill data alone {mill}", False, True, [], refused)


def tracks_clause(terms: dict[str, tuple[float, float]] | None, ball_mass: float) -> str:
    """What the camera tracks measured of a force the catalog does make, in the effect's own
    unit ("" without such a term): a linear drag ``u`` (ξ < 0) is a viscous drag of
    c = −ξ m (N s/m) or a floor friction (:data:`pmill_rs.tracks.weak_form.CATALOG_TERMS`).
    The tracks read the force directly, where the mill rows see it only through the charge's
    motion, so they can show a drag the mill rows leave below the claim threshold; the claim
    rule itself reads the mill rows and the drop tests only."""
    if not terms or "u" not in terms or "viscous_drag" not in catalog_effects(terms)["u"]:
        return ""
    xi, err = terms["u"]
    return (
        f"; the camera tracks show a linear drag against the vial air (u: ξ = {xi:.4g} ± {err:.2g} /s),"
        f" which a viscous_drag of coefficient {-xi * ball_mass:.3g} ± {err * ball_mass:.2g} N s/m would"
        " make (or a floor friction)"
    )


#: The probabilities' name of the empty set.
NOTHING_MISSING = "nothing missing"


def probability_clause(top2: list[dict[str, Any]], *, outside: bool = False) -> str:
    """The most probable set and its runner-up (rows of the probabilities). ``outside`` (the
    verdict is outside the catalog): the probabilities weigh the catalog's sets only, as if
    one of them were the answer, so the clause says "within the catalog", and a most probable
    "nothing missing" is left out — the verdict names the nearest candidate instead, and
    "outside the catalog; most probable: nothing missing" would contradict itself."""
    if outside and top2[0]["set"] == NOTHING_MISSING:
        return ""
    ratio = top2[0]["probability"] / max(top2[1]["probability"], 1e-300)
    within = "within the catalog, " if outside else ""
    return (
        f"; {within}most probable: {top2[0]['set']} (P = {top2[0]['probability']:.2f}), runner-up"
        f" {top2[1]['set']} (P = {top2[1]['probability']:.2g}, {ratio:.3g}× less probable)"
    )


def separating_clause(separating: pl.DataFrame, p_top: float) -> str:
    """The drop test that would tell the most probable set from the runner-up: to check a
    decisive claim (P ≥ :data:`DECISIVE`), to decide one that is not; "" when a decisive
    claim has no separating test (beyond :data:`SEPARATES_Z` σ)."""
    t = separating.row(0, named=True)
    decisive = p_top >= DECISIVE
    if t["z"] >= SEPARATES_Z:
        unit, scale = ("µs", 1e6) if t["observable"] == "contact_duration" else ("", 1.0)
        why = "to check it against the runner-up" if decisive else "not decisive: to decide"
        return (
            f"; {why}, a drop test: {t['observable']} on the {t['surface']} at {t['impact_speed']:g} m/s "
            f"is predicted {t['top'] * scale:.3g}{unit} by the first and {t['runner_up'] * scale:.3g}{unit}"
            f" by the second ({t['z']:.0f} σ apart; Diagnosis.separating)"
        )
    if not decisive:
        return (
            f"; not decisive, and no drop test separates the two by {SEPARATES_Z:g} σ: more mill conditions"
            " (other fillings or speeds) would"
        )
    return ""


def multistable_clause(infos: Iterable[EnsembleInfo]) -> str:
    """The conditions whose starts split into regimes ("" when none does)."""
    multi = [e for e in infos if e.multistable]
    return "; multistable: " + "; ".join(e.describe() for e in multi) if multi else ""
