"""The verdict rule as a pure function (pmill_rs.diagnosis.verdict), on hand-made scores: no
simulation. Each test states one clause of the rule: a claim needs ΔBIC ≥ threshold and a
plausible discrepancy left (or EXPLAINED of the excess removed); nothing claimed, the model
fits when the baseline's discrepancy is plausible and the misfit lies outside the catalog
when it is not, with the nearest candidate named; a selected set that leaves an implausible
discrepancy and explains less than EXPLAINED of the excess is refused as a whole; so is a
claim that leaves χ²/dof above the baseline's, or one beside camera tracks that show a force
no catalog effect makes; the verdict never puts "nothing missing" first when outside."""

from __future__ import annotations

import math

import numpy as np
import polars as pl
import pytest

from pmill_rs import diagnosis
from pmill_rs.diagnosis import verdict as v
from pmill_rs.diagnosis.scoring import _Score
from pmill_rs.discrepancy import Fit

N = 40
PRIOR = {"power_input": ("relative", 0.02), "impacts_per_rev": ("relative", 0.02)}
RULE = v.Rule(threshold=10.0, acceptable=2.0, plausible=5.0, estimated=True, prior=dict(PRIOR))


def _fit(power: float, impacts: float = 0.02, chi2_at_prior: float = 40.0) -> Fit:
    """A discrepancy fit with the two observables' scales (relative, prior centre 2 %)."""
    tau = {"power_input": power, "impacts_per_rev": impacts}
    return Fit(1.0, float(N), N, 0, tau, dict(PRIOR), pl.DataFrame(), chi2_at_prior)


def _base(fit: Fit, score: float = 200.0) -> _Score:
    return _Score(None, pl.DataFrame(), score, N, 0, fit, 120.0)  # type: ignore[arg-type]


def _candidate(effect: str, gain: float, fit: Fit, base_score: float = 200.0) -> diagnosis.CandidateResult:
    spec = diagnosis.Spec(effect, "normal_damping", 0.0, 1e9, 1e8, 1e10, True)
    return diagnosis.CandidateResult(
        effect=effect,
        path=spec.path,
        spec=spec,
        signature=np.zeros(N),
        linear_value=1.6e9,
        linear_error=1e8,
        linear_delta_chi2=gain,
        refined=True,
        value=1.6e9,
        error=1e8,
        chi2=60.0,
        dof=N - 1,
        n=N,
        score=base_score - gain,
        base_score=base_score,
        discrepancy=fit,
        parabola_error=True,
    )


def _decide(ranked: list[diagnosis.CandidateResult], base: _Score, rule: v.Rule = RULE) -> v.Verdict:
    """One round without the selection: the best is claimed when it is selectable."""
    best = ranked[0] if ranked else None
    selected = [best] if best is not None and v.selectable(best, base, rule, select=False) else []
    return v.verdict(selected, ranked, base, N, rule)


def test_claims_when_the_gain_beats_the_threshold_and_the_discrepancy_is_plausible() -> None:
    base = _base(_fit(0.5))  # 25 × the prior centre: implausible without the effect
    c = _candidate("wall_damping", 10.0 + math.log(N) + 5.0, _fit(0.03))
    assert c.delta_bic == pytest.approx(15.0)
    out = _decide([c], base)
    assert out.selected == [c] and not out.fits and not out.outside_catalog
    assert out.text.startswith(
        "missing effect: wall_damping with wall_damping.normal_damping = 1.6e+09 ± 1e+08"
    )
    assert "(ΔBIC 15.0 over the model before each; χ²/dof 3 → 1.54)" in out.text
    # Just below the threshold: no claim.
    weak = _candidate("wall_damping", 10.0 + math.log(N) - 0.5, _fit(0.03))
    assert not v.claimable(weak, base, RULE)
    assert _decide([weak], base).selected == []


def test_a_close_runner_up_is_named() -> None:
    base = _base(_fit(0.5))
    a = _candidate("wall_damping", 30.0, _fit(0.03))
    b = _candidate("viscous_drag", 30.0 - v.NOT_DECISIVELY_BETTER + 1.0, _fit(0.03))
    out = _decide([a, b], base)
    assert "; not decisively better than viscous_drag (ΔBIC" in out.text
    far = _candidate("viscous_drag", 30.0 - v.NOT_DECISIVELY_BETTER - 1.0, _fit(0.03))
    assert "not decisively" not in _decide([a, far], base).text


def test_the_model_fits_when_nothing_beats_the_threshold_and_the_baseline_is_plausible() -> None:
    base = _base(_fit(0.04))  # 2 × the prior centre: plausible
    c = _candidate("wall_damping", 8.0, _fit(0.03))
    out = _decide([c], base)
    assert out.fits and not out.outside_catalog and out.selected == []
    gain = c.delta_bic
    assert out.text == (
        "the model fits (no missing effect): the misfit is within a plausible model discrepancy; "
        f"the best candidate, wall_damping, gains ΔBIC {gain:.1f} < 10"
    )
    assert _decide([], base).text == (
        "the model fits (no missing effect): the misfit is within a plausible model discrepancy"
    )


def test_outside_the_catalog_when_the_baseline_is_implausible_and_nothing_explains_it() -> None:
    base = _base(_fit(0.5))
    out = _decide([_candidate("wall_damping", 5.0, _fit(0.4))], base)
    assert out.outside_catalog and not out.fits and out.selected == []
    assert out.text == (
        "outside the catalog, nearest: wall_damping (wall_damping.normal_damping = 1.6e+09 ± 1e+08): the"
        " model misses power_input (scale 0.5 > 0.1) by more than implementations differ, and no candidate"
        " improves it by ΔBIC ≥ 10 (see pmill_rs.trajectory)"
    )
    # A candidate that gains enough but leaves the discrepancy implausible (and explains
    # little of the excess) is not claimed either; the verdict names it.
    strong = _candidate("wall_damping", 40.0, _fit(0.4, chi2_at_prior=39.0))
    out = _decide([strong], base)
    assert out.outside_catalog and out.selected == []
    assert out.text.startswith("outside the catalog, nearest: wall_damping (wall_damping.normal_damping")
    assert "; wall_damping gains ΔBIC" in out.text
    assert "but still leaves power_input implausible" in out.text


def test_removing_most_of_the_excess_is_a_claim_even_with_a_scale_left_implausible() -> None:
    base_fit = _fit(0.5, chi2_at_prior=400.0)  # excess 360 over the 40 rows
    c = _candidate("wall_damping", 40.0, _fit(0.2, chi2_at_prior=40.0 + 0.2 * 360.0))  # 80 % explained
    assert v.share(base_fit, c.discrepancy) == pytest.approx(0.8)
    assert v.share(base_fit, c.discrepancy) >= v.EXPLAINED
    out = _decide([c], _base(base_fit))
    assert out.selected == [c]
    assert out.text.endswith(
        "; still beyond a plausible discrepancy: power_input (scale 0.2 > 0.1): a further effect, or one"
        " outside the catalog"
    )


def test_without_select_a_first_effect_that_leaves_a_scale_implausible_leads_to_a_second_round() -> None:
    # A pair in the data: the first alone gains much but leaves power_input implausible. It
    # joins the selection (the next round looks for the second), and alone it is refused.
    base_fit = _fit(0.5, chi2_at_prior=400.0)
    base = _base(base_fit)
    a = _candidate("wall_damping", 40.0, _fit(0.3, chi2_at_prior=300.0))
    assert not v.claimable(a, base, RULE) and v.selectable(a, base, RULE, select=False)
    alone = v.verdict([a], [a], base, N, RULE)
    assert alone.selected == [] and alone.partial == [a] and alone.outside_catalog
    assert "; wall_damping gains ΔBIC 36.3 but still leaves power_input implausible" in alone.text
    # With the second effect found, the pair leaves a plausible discrepancy: both claimed.
    b = _candidate("viscous_drag", 30.0, _fit(0.03, chi2_at_prior=41.0))
    pair = v.verdict([a, b], [a], base, N, RULE, final_fit=b.discrepancy)
    assert pair.selected == [a, b] and not pair.outside_catalog
    assert pair.text.startswith(
        "missing effect: wall_damping with "
    ) and "; missing effect: viscous_drag" in (pair.text)
    # The second member's "A or B" is among the candidates of its own round (pools).
    rival = _candidate("floor_friction", 29.0, _fit(0.03, chi2_at_prior=41.0))
    b.alternatives = ["floor_friction"]
    both = v.verdict([a, b], [a], base, N, RULE, final_fit=b.discrepancy, pools=[[a], [b, rival]])
    assert (
        "; missing effect: viscous_drag with viscous_drag.normal_damping = 1.6e+09 ± 1e+08"
        " — or floor_friction (" in both.text
    )
    assert v.verdict([a, b], [a], base, N, RULE, final_fit=b.discrepancy).text == pair.text  # not in round 0
    # Not robust, a row unpredicted or below the threshold: not selected, with select or without.
    weak = _candidate("wall_damping", 10.0 + math.log(N) - 0.5, _fit(0.3))
    lost = _candidate("wall_damping", 40.0, _fit(0.3))
    lost.n_lost = 1
    for c in (weak, lost):
        assert not v.selectable(c, base, RULE, select=False) and not v.selectable(c, base, RULE, select=True)
    # With fixed floors the single-round rule stays: χ²/dof ≤ acceptable.
    fixed = v.Rule(threshold=10.0, acceptable=2.0, plausible=5.0, estimated=False)
    assert v.selectable(a, base, fixed, select=False) == v.claimable(a, base, fixed)


def test_without_select_a_second_effect_is_claimed_only_when_decisive() -> None:
    # development2: p17's first effect alone kept P 0.072 (its pair is claimed), p22's 0.44
    # beside a wrong adhesion at 0.55 (not claimed).
    assert v.decisive_extension(0.072) and v.decisive_extension(0.0008)
    assert not v.decisive_extension(0.44) and not v.decisive_extension(1.0 - v.DECISIVE)
    assert v.undecided_clause("adhesion", 0.552, 0.4377) == (
        "; a further effect, adhesion, is possible but not decisive (P = 0.55 with it, 0.44 without):"
        " not claimed"
    )


def test_a_second_effect_that_the_first_alone_needs_is_claimed_though_not_decisive() -> None:
    # heldout11 x22: the wall damping alone left impacts per revolution implausible (0.144 >
    # 0.1); the rolling resistance passed its robustness stage and left every scale plausible,
    # its set P 0.83 against 0.15 without it.
    from types import SimpleNamespace

    first = _candidate("wall_damping", 900.0, _fit(0.02, impacts=0.144))
    second = _candidate("rolling_resistance", 36.0, _fit(0.02, impacts=0.05))
    assert v.implausible(first.discrepancy, RULE.plausible) and v.leaves_plausible(second, RULE)
    assert v.completes([first, second], RULE)
    assert v.needed_clause([first, second], RULE, 0.8312, 0.1531) == (
        "; rolling_resistance is claimed although not decisive (P = 0.83 with it, 0.15 without):"
        " without it the model misses impacts_per_rev (scale 0.144 > 0.1) by more than"
        " implementations differ"
    )
    # heldout12 y17: the set without it the more probable (P 0.93 against 0.023).
    assert v.needed_clause([first, second], RULE, 0.023, 0.93).startswith(
        "; rolling_resistance is claimed although the probabilities favour the set without it"
        " (P = 0.023 with it, 0.93 without)"
    )
    # Not when the first alone is plausible, the second leaves a scale implausible, loses a
    # row, failed its robustness stage, with fixed floors, or for a first effect alone.
    plain = _candidate("wall_damping", 900.0, _fit(0.02, impacts=0.05))
    assert not v.completes([plain, second], RULE)
    still = _candidate("rolling_resistance", 36.0, _fit(0.02, impacts=0.12))
    assert not v.completes([first, still], RULE)
    lost = _candidate("rolling_resistance", 36.0, _fit(0.02, impacts=0.05))
    lost.n_lost = 1
    assert not v.completes([first, lost], RULE)
    failed = _candidate("rolling_resistance", 36.0, _fit(0.02, impacts=0.05))
    failed.robustness = SimpleNamespace(passes=False)
    assert not v.completes([first, failed], RULE)
    fixed = v.Rule(threshold=10.0, acceptable=2.0, plausible=5.0, estimated=False)
    assert not v.completes([first, second], fixed) and not v.completes([first], RULE)


def test_the_last_member_is_cut_or_claimed_by_need_before_and_after_the_probabilities() -> None:
    """Where a two-member selection is cut without ``select`` (k_top None: the whole set the
    most probable; 1: the first alone the more probable)."""
    asked: list[int] = []

    def needed(answer: bool):
        def ask() -> bool:
            asked.append(1)
            return answer

        return ask

    # The whole set decisive: it stands, and need is not asked.
    assert v.last_member_cut(None, 2, 0.01, needed(False)) == (None, "") and not asked
    # The whole set most probable but not decisive: claimed when needed, else cut.
    assert v.last_member_cut(None, 2, 0.15, needed(True)) == (None, "needed")
    assert v.last_member_cut(None, 2, 0.15, needed(False)) == (1, "undecided")
    # heldout12 y17: the first alone the more probable (P 0.93 against 0.023 with the second),
    # the wall damping alone refused: the needed wall friction is claimed; not needed, cut.
    assert v.last_member_cut(1, 2, 0.93, needed(True)) == (None, "needed")
    assert v.last_member_cut(1, 2, 0.93, needed(False)) == (1, "")
    # A cut two short (a three-member path whose first alone is the most probable) stands.
    asked.clear()
    assert v.last_member_cut(1, 3, 0.9, needed(True)) == (1, "") and not asked


def test_a_selected_set_that_leaves_an_implausible_discrepancy_is_refused_as_a_whole() -> None:
    base_fit = _fit(0.5, chi2_at_prior=400.0)
    a = _candidate("wall_damping", 40.0, _fit(0.3, chi2_at_prior=300.0))
    b = _candidate("wall_friction", 20.0, _fit(0.25, chi2_at_prior=250.0))
    left = _fit(0.25, chi2_at_prior=250.0)  # 150 of the excess 360 removed: < EXPLAINED
    assert v.share(base_fit, left) < v.EXPLAINED
    out = v.verdict([a, b], [a], _base(base_fit), N, RULE, select=True, final_fit=left)
    assert out.selected == [] and out.partial == [a, b] and out.outside_catalog
    assert (
        "; the best set found, wall_damping (wall_damping.normal_damping = 1.6e+09) + wall_friction"
        in out.text
    )
    assert ", still leaves power_input implausible: an effect outside the catalog" in out.text
    # The same set removing EXPLAINED of the excess is claimed.
    most = _fit(0.25, chi2_at_prior=40.0 + 0.1 * 360.0)
    kept = v.verdict([a, b], [a], _base(base_fit), N, RULE, select=True, final_fit=most)
    assert kept.selected == [a, b] and kept.partial == []
    assert kept.text.startswith("missing effect: wall_damping with ")


def test_fixed_floors_claim_by_chi2_per_dof() -> None:
    rule = v.Rule(threshold=10.0, acceptable=2.0, estimated=False)
    base = _Score(None, pl.DataFrame(), 60.0, N, 0, None, 60.0)  # type: ignore[arg-type]
    out = _decide([], base, rule)
    assert (
        out.fits
        and out.text
        == "the model fits (no missing effect): χ²/dof = 1.5 and no candidate beats it by ΔBIC ≥ 10"
    )
    bad = _Score(None, pl.DataFrame(), 400.0, N, 0, None, 400.0)  # type: ignore[arg-type]
    out = _decide([], bad, rule)
    assert out.outside_catalog and "(χ²/dof = 10): none improves it by ΔBIC ≥ 10" in out.text


def test_implausible_is_the_fits_own_test() -> None:
    f = _fit(0.5, impacts=0.09)
    assert v.implausible(f, 5.0) == f.implausible(5.0) == {"power_input": (0.5, 5.0 * 0.02)}
    assert not v.implausible(f, 30.0)


def test_settings_are_validated_once_with_the_fields_names() -> None:
    from pmill_rs.diagnosis import DiagnoseSettings
    from pmill_rs.diagnosis.pipeline import _settings
    from pmill_rs.errors import InvalidParameterError

    for bad in ({"top": 0}, {"floor": -1.0}, {"max_effects": 0}, {"refinement": "fast"}, {"plausible": 1.0}):
        with pytest.raises(InvalidParameterError) as e:
            DiagnoseSettings(**bad)  # type: ignore[arg-type]
        assert e.value.field == next(iter(bad))
    with pytest.raises(InvalidParameterError) as e:
        DiagnoseSettings(floors={"slip_factor": (0.0, -0.1)})
    assert e.value.field == "floors['slip_factor']"
    s = DiagnoseSettings(select=True)
    assert (
        s.floors == diagnosis.DEFINITION_FLOORS
        and s.method == "surrogate"
        and s.rule.threshold == v.THRESHOLD
    )
    # Keywords at their defaults keep the settings' fields; others override them.
    defaults = dict(DiagnoseSettings().items())
    defaults["floors"] = None
    assert _settings(s, defaults) is s
    assert _settings(s, {**defaults, "top": 5}) == s.replace(top=5)


def _diagnosis_of(out: v.Verdict, ranked: list[diagnosis.CandidateResult], **fields) -> diagnosis.Diagnosis:
    """A Diagnosis holding a verdict of hand-made scores (only what to_dict reads)."""
    return diagnosis.Diagnosis(
        model=None,
        measurements=pl.DataFrame(),
        baseline=None,  # type: ignore[arg-type]
        baseline_table=pl.DataFrame(),
        baseline_chi2=120.0,
        n=N,
        candidates=ranked,
        floor=0.02,
        floors={},
        threshold=10.0,
        acceptable=2.0,
        best=out.selected[0] if out.selected else None,
        verdict=out.text,
        outside_catalog=out.outside_catalog,
        fits=out.fits,
        **fields,
    )


def test_outside_the_catalog_names_the_nearest_candidate_with_its_fit() -> None:
    base = _base(_fit(0.5))
    a = _candidate("wall_damping", 40.0, _fit(0.4, chi2_at_prior=39.0))
    b = _candidate("viscous_drag", 20.0, _fit(0.45, chi2_at_prior=39.5))
    b.spec = diagnosis.Spec("viscous_drag", "coefficient", 0.0, 0.01, 0.0, 10.0, False)
    b.path, b.value, b.error = b.spec.path, 0.031, 0.004
    out = _decide([a, b], base)
    assert out.outside_catalog and out.selected == []
    near = v.nearest(a, out.partial)
    assert near is a
    assert out.text.startswith(
        "outside the catalog, nearest: wall_damping (wall_damping.normal_damping = 1.6e+09 ± 1e+08): "
    )
    # The Diagnosis carries the name, and to_dict with it.
    d = _diagnosis_of(out, [a, b], nearest=near.effect)
    js = d.to_dict()
    assert js["nearest"] == "wall_damping" and js["outside_catalog"] is True and js["claimed"] == []
    assert js["tracks_terms"] is None
    # A set refused as a whole: its first member is the nearest.
    assert v.nearest(b, [a, b]) is a
    # Nothing refined: no nearest, and the verdict names none.
    screened = _candidate("wall_damping", 40.0, _fit(0.4))
    screened.refined = False
    assert v.nearest(screened) is None
    assert _decide([], base).text.startswith("outside the catalog: the model misses power_input")


def test_tracks_with_a_force_the_catalog_lacks_turn_a_claim_into_the_nearest() -> None:
    from pmill_rs import tracks

    base = _base(_fit(0.5))
    c = _candidate("wall_damping", 30.0, _fit(0.03))
    claim = _decide([c], base)
    assert claim.selected == [c]
    # The terms a catalog effect makes leave the claim alone: a linear drag (viscous_drag),
    # a mis-set mill speed's frame terms, the floor friction's u with |u|u bending it.
    for terms in (
        {"u": (-0.55, 0.04)},
        {"e_x": (3.1, 0.2), "r": (-120.0, 9.0), "z×u": (1.2, 0.1)},
        {"u": (-4.4, 0.4), "|u|u": (1.5, 0.25)},
    ):
        assert tracks.uncatalogued(terms) == {}, terms
        assert v.tracks_outside(claim, tracks.uncatalogued(terms), [c]) is claim
    assert tracks.catalog_effects({"u": (-0.55, 0.04)}) == {"u": ("viscous_drag", "floor_friction")}
    # A quadratic drag (|u|u with ξ < 0), an anti-drag or a Magnus force is none of them.
    assert tracks.uncatalogued({"u": (0.5, 0.04)}) == {"u": (0.5, 0.04)}
    assert tracks.uncatalogued({"spin*z×u": (0.03, 0.002)}) == {"spin*z×u": (0.03, 0.002)}
    lacking = tracks.uncatalogued({"|u|u": (-1.52, 0.061), "u": (-0.5, 0.04)})
    assert lacking == {"|u|u": (-1.52, 0.061)}
    out = v.tracks_outside(claim, lacking, [c])
    assert out.outside_catalog and not out.fits and out.selected == [] and out.partial == [c]
    assert v.nearest(c, out.partial) is c
    assert out.text.startswith(
        "outside the catalog: the camera tracks show a force the catalog lacks (|u|u, coefficient -1.52"
        " ± 0.061); nearest: wall_damping (wall_damping.normal_damping = 1.6e+09 ± 1e+08); the mill data"
        " alone would claim: missing effect: wall_damping with "
    )
    # Outside already: the mill data's verdict follows without its head repeated.
    weak = _candidate("wall_damping", 5.0, _fit(0.4))
    outside = v.tracks_outside(_decide([weak], base), lacking, [weak])
    assert outside.outside_catalog and outside.text.count("outside the catalog") == 2
    assert "; the mill data alone are outside the catalog too: the model misses power_input" in outside.text
    d = _diagnosis_of(out, [c], nearest="wall_damping", tracks_terms={"|u|u": (-1.52, 0.061)})
    assert d.tracks_uncatalogued == {"|u|u": (-1.52, 0.061)}
    assert d.to_dict()["tracks_terms"] == {"|u|u": [-1.52, 0.061]} and d.to_dict()["claimed"] == []


def test_outside_the_catalog_never_says_nothing_missing_is_most_probable() -> None:
    top2 = [
        {"set": "nothing missing", "members": [], "k": 0, "probability": 0.98},
        {"set": "wall_damping", "members": ["wall_damping"], "k": 1, "probability": 0.02},
    ]
    assert v.probability_clause(top2) == (
        "; most probable: nothing missing (P = 0.98), runner-up wall_damping (P = 0.02, 49× less probable)"
    )
    assert v.probability_clause(top2, outside=True) == ""
    # A catalog set that leads is weighed within the catalog only.
    lead = [top2[1] | {"probability": 0.9}, top2[0] | {"probability": 0.1}]
    assert v.probability_clause(lead, outside=True) == (
        "; within the catalog, most probable: wall_damping (P = 0.90), runner-up nothing missing"
        " (P = 0.1, 9× less probable)"
    )


def test_a_claim_that_leaves_a_worse_chi2_per_dof_than_the_baseline_is_not_a_claim() -> None:
    base = _base(_fit(0.5))  # χ²/dof 120 / 40 = 3
    c = _candidate("wall_damping", 10.0 + math.log(N) + 5.0, _fit(0.03))
    c.chi2 = 130.0  # 130 / 39 = 3.33 > 3: the score gained, the fit did not
    claim = _decide([c], base)
    assert claim.selected == [c]
    out = v.worse_than_baseline(claim, [c], base, N, RULE)
    assert out.selected == [] and out.partial == [c] and out.outside_catalog and not out.fits
    assert out.text == (
        "outside the catalog, nearest: wall_damping (wall_damping.normal_damping = 1.6e+09 ± 1e+08): the"
        " model misses power_input (scale 0.5 > 0.1) by more than implementations differ; wall_damping"
        " (wall_damping.normal_damping = 1.6e+09) gains ΔBIC 15.0 but leaves χ²/dof 3.33, above the 3 of"
        " the model as it is: not a claim"
    )
    # The baseline's discrepancy plausible: the model fits, and the verdict says why no claim.
    plausible = _base(_fit(0.04))
    fits = v.worse_than_baseline(_decide([c], plausible), [c], plausible, N, RULE)
    assert fits.fits and not fits.outside_catalog and fits.selected == []
    assert fits.text.startswith("the model fits (no missing effect): the misfit is within a plausible")
    assert "above the 3 of the model as it is: not a claim" in fits.text
    # A claim that lowers χ²/dof stands.
    c.chi2 = 60.0
    assert v.worse_than_baseline(claim, [c], base, N, RULE) is claim


def test_tracks_clause_states_a_catalog_drag_in_the_effects_unit() -> None:
    from pmill_rs.diagnosis.verdict import tracks_clause

    m = 8.0e-3  # kg
    text = tracks_clause({"u": (-12.5, 0.02)}, m)
    # c = −ξ m: 12.5 /s × 8 g = 0.1 N s/m, its error 0.02 × 8 g.
    assert "coefficient 0.1 ± 0.00016 N s/m" in text and "floor friction" in text
    # A positive ξ (an anti-drag) is no catalog drag, and other terms say nothing here.
    assert tracks_clause({"u": (12.5, 0.02)}, m) == ""
    assert tracks_clause({"e_x": (0.3, 0.01)}, m) == "" and tracks_clause(None, m) == ""


def test_the_plain_sentence_of_an_a_or_b_names_both() -> None:
    from types import SimpleNamespace

    from pmill_rs.diagnosis.report import claim_sentences

    claim = SimpleNamespace(effect="viscous_drag", path="viscous_drag.coefficient", value=0.3, error=0.065)
    claim.kind = "effect"
    fit = SimpleNamespace(
        effect="viscous_drag", delta_bic=24.4, spec=None, alternatives=["rolling_resistance"]
    )
    d = SimpleNamespace(
        selected=[fit],
        claimed=[claim],
        probabilities=None,
        separating=None,
        alternatives=["rolling_resistance"],
    )
    (s,) = claim_sentences(d)
    assert s.startswith(
        "viscous_drag or rolling_resistance is missing (the data do not tell them apart):"
        " viscous_drag.coefficient = 0.3 ± 0.065 N s/m (ΔBIC 24.4 over the model before it)"
    ), s
    # A pair whose second member is "A or B" in its own round: its sentence names both, the
    # first member's does not.
    first = SimpleNamespace(effect="wall_damping", path="wall_damping.normal_damping", value=1.4e9, error=4e7)
    first.kind = "effect"
    first_fit = SimpleNamespace(effect="wall_damping", delta_bic=744.9, spec=None, alternatives=[])
    pair = SimpleNamespace(
        selected=[first_fit, fit],
        claimed=[first, claim],
        probabilities=None,
        separating=None,
        alternatives=["rolling_resistance"],
    )
    a, b = claim_sentences(pair)
    assert a.startswith("wall_damping is missing: ") and " or " not in a.split(":")[0], a
    assert b.startswith("viscous_drag or rolling_resistance is missing (the data do not tell them apart)"), b
    fit.alternatives = d.alternatives = []
    (s,) = claim_sentences(d)
    assert s.startswith("viscous_drag is missing: viscous_drag.coefficient = 0.3"), s
    # At the end of its (widened) search range the sentence says it is a lower bound.
    from pmill_rs.diagnosis.candidates import Spec

    fit.spec = Spec("viscous_drag", "coefficient", 0.0, 0.05, 0.0, 0.3, False)
    (s,) = claim_sentences(d)
    assert "N s/m, at the end of its search range (at least this much; the error is the range's)" in s, s


def test_a_claim_at_the_end_of_its_search_range_is_called_a_lower_bound() -> None:
    # The held-out pair j20 (drag 0.2 + rolling resistance 0.25) was claimed as rolling
    # resistance 0.4 ± 0.009: the end of its widened range, its error the parabola's there.
    from types import SimpleNamespace

    from pmill_rs.diagnosis.candidates import Spec

    roll = Spec("rolling_resistance", "coefficient", 0.0, 0.05, 0.0, 0.4, False)
    c = SimpleNamespace(effect="rolling_resistance", path="rolling_resistance.coefficient", spec=roll)
    c.alternatives = []
    text = v._describe(c, 0.4, 0.009)
    assert text.endswith(
        "= 0.4 ± 0.009 (at the end of its search range, 0.4: a lower bound, its error the range's)"
    )
    assert "lower bound" not in v._describe(c, 0.3, 0.02)
    # Not a mis-set parameter, nor a log axis whose null lies inside the range.
    wall = Spec("wall_friction", "friction", 0.65, 0.39, 0.05, 1.5, True)
    w = SimpleNamespace(effect="wall_friction", path="wall_friction.friction", spec=wall, alternatives=[])
    assert "lower bound" not in v._describe(w, 1.5, 0.1)


def test_the_plain_sentence_names_a_partner_that_widens_the_error() -> None:
    from types import SimpleNamespace

    from pmill_rs.diagnosis.partners import PartnerShare
    from pmill_rs.diagnosis.report import claim_sentences

    claim = SimpleNamespace(effect="wall_friction", path="wall_friction.friction", value=0.367, error=0.05)
    claim.kind = "effect"
    fit = SimpleNamespace(effect="wall_friction", delta_bic=120.0, spec=None, alternatives=[])
    share = PartnerShare(
        "wall_friction.friction",
        0.011,
        0.05,
        {"rolling_resistance": 0.45, "viscous_drag": 0.05},
        {"rolling_resistance": -0.06, "viscous_drag": 0.001},
    )
    d = SimpleNamespace(
        selected=[fit],
        claimed=[claim],
        probabilities=None,
        separating=None,
        alternatives=[],
        partners=[share],
    )
    (s,) = claim_sentences(d)
    assert (
        "= 0.367 ± 0.05, its error including what rolling_resistance (P = 0.45, which would move it by"
        " -0.06) beside it would change (± 0.011 with nothing beside it)"
    ) in s, s
    assert "viscous_drag" not in s  # below the weight a partner is named at
    share.weights["rolling_resistance"] = 0.1
    (s,) = claim_sentences(d)
    assert "beside it" not in s, s
