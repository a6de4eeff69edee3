"""The robustness stage's parts (pmill_rs.diagnosis.robustness), each against a case with a
known answer: the jitter about a line, the bar and its temper, the profile error of a
parabola, the offsets near a null at the end of its range, the rows of each condition and
"A or B". The stage end to end runs in every diagnosis (test_diagnose: a claimed effect
passes it; test_determinism: its records are in the recorded JSON)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import polars as pl
import pytest

from pmill_rs._fitting import LATTICE, snap
from pmill_rs.diagnosis import rivals
from pmill_rs.diagnosis import robustness as rb
from pmill_rs.diagnosis.candidates import Spec


def test_jitter_is_the_scatter_about_a_line() -> None:
    # On a line: no jitter, whatever the slope (a drop test's deterministic slope).
    assert rb.jitter([(0.0, 5.0), (0.1, 7.0), (0.2, 9.0), (0.3, 11.0)]) == pytest.approx(0.0, abs=1e-12)
    # Residuals +1, -1, -1, +1 about the line 10 + 0 u (its least-squares line): σ = √(4 / 2).
    pts = [(0.0, 11.0), (1.0, 9.0), (2.0, 9.0), (3.0, 11.0)]
    assert rb.jitter(pts) == pytest.approx(math.sqrt(4.0 / 2.0))
    assert rb.jitter([(0.0, 1.0), (1.0, 2.0)]) == 0.0


def test_the_jitter_pools_the_null_and_the_fit() -> None:
    # Null offsets with residuals ±1 about their line (Σr² 4, 2 dof) and a fit whose
    # evaluations lie on a parabola but for +2, -2 at two of them.
    null = rb._line_residuals([(0.0, 11.0), (1.0, 9.0), (2.0, 9.0), (3.0, 11.0)])
    assert null == (pytest.approx(4.0), 2)
    xs = np.linspace(0.3, 0.5, 7)
    s = [400.0 * (x - 0.4) ** 2 + 3.0 for x in xs]
    c = _cand(LINEAR, 0.4, [(float(x), v) for x, v in zip(xs, s)])
    ss0, dof0 = rb.fit_residuals(c, 1.0)
    assert ss0 == pytest.approx(0.0, abs=1e-9) and dof0 == 4
    s[1] += 2.0
    s[5] -= 2.0
    ss, dof = rb.fit_residuals(_cand(LINEAR, 0.4, [(float(x), v) for x, v in zip(xs, s)]), 1.0)
    assert dof == 4 and 0.0 < ss <= 8.0
    # Pooled: Σ Σr² / Σ dof; a part without degrees of freedom adds nothing.
    assert rb.pooled_jitter(null, (ss, dof)) == pytest.approx(math.sqrt((4.0 + ss) / 6.0))
    assert rb.pooled_jitter(null, (0.0, 0)) == pytest.approx(
        rb.jitter([(0.0, 11.0), (1.0, 9.0), (2.0, 9.0), (3.0, 11.0)])
    )
    assert rb.pooled_jitter((0.0, 0)) == 0.0
    # Too few evaluations near the best: no profile, nothing to pool.
    assert rb.fit_residuals(_cand(LINEAR, 0.4, [(0.3, 5.0), (0.4, 3.0)]), 1.0) == (0.0, 0)


def test_the_bar_is_the_threshold_until_the_jitter_needs_more() -> None:
    assert rb.bar(10.0, 1.0) == 10.0 and rb.temper(10.0, 1.0) == 1.0
    # Three standard deviations of a difference of two scores that jitter by σ_J = 5.
    assert rb.bar(10.0, 5.0) == pytest.approx(3 * math.sqrt(2) * 5)
    assert rb.temper(10.0, 5.0) == pytest.approx(3 * math.sqrt(2) * 5 / 10)


def _cand(spec: Spec, value: float, points, error: float = 0.1, linear_error: float = 0.05, **kw):
    return SimpleNamespace(
        effect=spec.effect,
        spec=spec,
        value=value,
        error=error,
        linear_error=linear_error,
        fit_points=points,
        delta_bic=kw.get("delta_bic", 50.0),
        robustness=None,
        alternatives=[],
    )


LINEAR = Spec("viscous_drag", "coefficient", 0.0, 0.05, 0.0, 1.0, False)


def test_profile_error_of_a_parabola_is_its_tempered_half_width() -> None:
    # S = a (x - 0.4)² + 3 on a unit axis: the ΔS = κ half-width is √(κ / a).
    a = 400.0
    xs = np.linspace(0.3, 0.5, 9)
    c = _cand(LINEAR, 0.4, [(float(x), a * (x - 0.4) ** 2 + 3.0) for x in xs])
    err = rb.profile_error(c, sigma_j=1e-9, kappa=1.0)
    assert err == pytest.approx(1 / math.sqrt(a), rel=1e-6)
    err4 = rb.profile_error(c, sigma_j=1e-9, kappa=4.0)
    assert err4 == pytest.approx(2 / math.sqrt(a), rel=1e-6)
    # The jitter adds the vertex's own uncertainty.
    assert rb.profile_error(c, sigma_j=3.0, kappa=1.0) > err
    # A best point at the edge of the evaluations: no profile.
    edge = _cand(LINEAR, 0.3, [(float(x), a * (x - 0.3) ** 2) for x in xs])
    assert rb.profile_error(edge, 1.0, 1.0) is None


def test_an_unresolved_profile_gives_way_to_the_chords_of_the_evaluations() -> None:
    """Evaluations near the best that lie within the jitter of one another give the jitter's
    curvature, and κ / a can exceed the search range (heldout6 r01: ± 9.8 on [0.05, 1.5]).
    Such a profile is not resolved, and the error is read from the chords instead: S = 1000
    (x − 0.4)² + 10 with jitter on the five points near the best, whose own parabola says
    0.139; the evaluations beyond the jitter bound the ΔS = κ half-width √(κ / 1000) within
    5 %. A resolved parabola keeps its own error; a best at an end of the evaluations has no
    chord error (its value is a bound)."""
    a, sigma_j = 1000.0, 2.0
    near = [0.36, 0.38, 0.40, 0.42, 0.44]
    noise = [-1.2, -0.3, 0.3, -0.3, -1.2]
    far = [0.0, 0.1, 0.2, 0.6, 0.7, 0.8, 1.0]
    pts = [(x, a * (x - 0.4) ** 2 + n + 10.0) for x, n in zip(near, noise)]
    pts += [(x, a * (x - 0.4) ** 2 + 10.0) for x in far]
    c = _cand(LINEAR, 0.4, pts)
    kappa = rb.temper(10.0, sigma_j)
    narrow = rb._profile(c, rb.profile_window(sigma_j))
    assert narrow is not None and narrow.us == tuple(near)  # the far points lie beyond the window
    assert not rb.resolved(narrow, sigma_j, kappa)
    old = rb.vertex_error(narrow.a, narrow.b, narrow.xtx_inv * sigma_j**2, kappa)
    assert old > 4 * math.sqrt(kappa / a)
    got = rb.profile_error(c, sigma_j, kappa)
    assert got == rb.chord_error(c, sigma_j, kappa) and got == pytest.approx(math.sqrt(kappa / a), rel=0.05)
    # Each chord: |Δu| √(κ / (ΔS − 2√2 σ_J)) from the best (x = 0.38, S 10.1); the smallest.
    s_b = 1000 * 0.02**2 - 0.3 + 10.0
    chords = [
        abs(x - 0.38) * math.sqrt(kappa / (a * (x - 0.4) ** 2 + 10.0 - s_b - 2 * math.sqrt(2) * sigma_j))
        for x in far
    ]
    assert got == pytest.approx(min(chords), rel=1e-12) and min(chords) == chords[1]  # x = 0.1
    # A clean parabola is resolved and keeps its vertex error.
    clean = _cand(LINEAR, 0.4, [(x, a * (x - 0.4) ** 2 + 10.0) for x in near + far])
    p = rb._profile(clean, rb.profile_window(1e-9))
    assert rb.resolved(p, 1e-9, 1.0) and rb.profile_error(clean, 1e-9, 1.0) == pytest.approx(1 / math.sqrt(a))
    # A best at the end of the evaluations: no chord.
    edge = _cand(LINEAR, 1.0, [(x, 1000 * (1 - x) ** 2) for x in (0.2, 0.5, 0.8, 0.9, 1.0)])
    assert rb.chord_error(edge, sigma_j, kappa) is None


def test_offsets_stay_in_the_range_and_near_the_null() -> None:
    c = _cand(LINEAR, 0.1, [], linear_error=0.5)
    xs = rb._offsets(c)
    # A null at the lower end: three offsets, all inside, the step capped at MAX_OFFSET_U.
    assert len(xs) == len(rb.OFFSETS) and all(0.0 < x <= 3 * snap(rb.MAX_OFFSET_U) + 1e-15 for x in xs)
    # The step is on the lattice of data-dependent points (a last-digit change moves none).
    step = snap(rb.MAX_OFFSET_U)
    assert xs == pytest.approx([step, 2 * step, 3 * step], rel=1e-12) and step * LATTICE == round(
        step * LATTICE
    )
    # A well-determined candidate: a fifth of its screening error, on the lattice.
    small = _cand(LINEAR, 0.1, [], linear_error=0.005)
    assert rb._offsets(small)[0] == pytest.approx(snap(0.001), rel=1e-12)
    # Never below one step of the lattice.
    tiny = _cand(LINEAR, 0.1, [], linear_error=1e-9)
    assert rb._offsets(tiny)[0] == pytest.approx(1 / LATTICE, rel=1e-12)
    # A null inside a log range: on both sides.
    wall = Spec("wall_friction", "friction", 0.65, 0.39, 0.05, 1.5, True)
    xw = rb._offsets(_cand(wall, 0.4, [], linear_error=1.0))
    assert min(xw) < 0.65 < max(xw)


def test_conditions_group_the_mill_rows_and_leave_the_drop_tests_out() -> None:
    t = pl.DataFrame(
        {
            "row": [0, 1, 2, 3, 4],
            "n_balls": [5, 5, 9, None, 9],
            "rpm": [250.0, 250.0, 250.0, None, 300.0],
        }
    )
    g = rb._conditions(SimpleNamespace(table=t), np.array([0, 1, 2, 3, 4]))
    assert g == {"5 balls at 250 rpm": [0, 1], "9 balls at 250 rpm": [2], "9 balls at 300 rpm": [4]}


def test_a_or_b_needs_both_to_pass_and_to_lie_within_the_jitter() -> None:
    lead = _cand(LINEAR, 0.1, [], delta_bic=60.0)
    close = _cand(Spec("floor_friction", "friction", 0.0, 0.6, 0.0, 2.0, False), 0.2, [], delta_bic=57.0)
    far = _cand(Spec("rolling_resistance", "coefficient", 0.0, 0.05, 0.0, 0.2, False), 0.02, [], delta_bic=20)
    rec = {c.effect: rb.Robustness(c.effect, 4.0, 4.0) for c in (lead, close, far)}
    gain = lambda c: c.delta_bic  # noqa: E731
    assert rivals.alternatives(lead, [lead, close, far], rec, gain) == [close]
    rec["floor_friction"].reasons.append("failed")
    assert rivals.alternatives(lead, [lead, close, far], rec, gain) == []


def test_a_third_candidate_within_the_margin_is_tested_too() -> None:
    # Two are tested; a third that gains within the verdict's "not decisively better" margin
    # of the best is tested too (else it could be named beside the claim but never be "A or
    # B" with it); a fourth never.
    from pmill_rs.diagnosis.verdict import NOT_DECISIVELY_BETTER

    def at(gain: float):
        return _cand(LINEAR, 0.1, [], delta_bic=gain)

    gain = lambda c: c.delta_bic  # noqa: E731
    a, b, c, d = at(30.0), at(28.0), at(30.0 - NOT_DECISIVELY_BETTER + 0.1), at(29.0)
    assert rivals.to_test([a, b, c, d], gain) == [a, b, c]
    far = at(30.0 - NOT_DECISIVELY_BETTER)
    assert rivals.to_test([a, b, far, d], gain) == [a, b]
    assert rivals.to_test([a], gain) == [a] and rivals.to_test([], gain) == []
    assert rb.TESTED == 2 and rb.TESTED_NEAR == 3


def test_a_passing_candidate_is_not_claimed_by_elimination() -> None:
    # Rolling resistance gains the most but fails leave-one-condition-out; floor friction,
    # which gains less, passes: the verdict is "floor friction or rolling resistance".
    from pmill_rs.diagnosis.verdict import _describe

    floor = Spec("floor_friction", "friction", 0.0, 0.6, 0.0, 2.0, False)
    roll = Spec("rolling_resistance", "coefficient", 0.0, 0.05, 0.0, 0.2, False)
    better = _cand(roll, 0.197, [], delta_bic=24.0, error=0.03)
    lead = _cand(floor, 1.97, [], delta_bic=15.0, error=0.4)
    worse = _cand(LINEAR, 0.05, [], delta_bic=12.0)
    for c in (better, lead, worse):
        c.path = c.spec.path
        c.robustness = rb.Robustness(c.effect, 1.0, 1.0)
    better.robustness.reasons.append("without 6 balls at 250 rpm it gains only ΔBIC 9.6 < 10")
    worse.robustness.reasons.append("ΔBIC 12.0 < 13.0, the score's jitter bar")
    gain = lambda c: c.delta_bic  # noqa: E731
    tested = [better, lead, worse]
    assert rivals.outranked(lead, tested, gain) == [better]
    # A failed candidate that gains less is no alternative; one that passes is none either.
    assert rivals.outranked(better, [lead, better], gain) == []
    better.robustness.reasons.clear()
    assert rivals.outranked(lead, tested, gain) == []
    better.robustness.reasons.append("without 6 balls at 250 rpm it gains only ΔBIC 9.6 < 10")
    lead.alternatives = [better.effect]
    text = _describe(lead, lead.value, lead.error, tested)
    assert text.startswith(
        "missing effect: floor_friction with floor_friction.friction = 1.97 ± 0.4 (at the end of its search"
        " range, 2: a lower bound, its error the range's) — or rolling_resistance ("
    )
    assert "gains more (ΔBIC 24.0 against 15.0) but is not robust (without 6 balls" in text
    assert text.endswith("the data do not tell them apart")


def test_a_failed_rival_that_gains_nearly_as_much_makes_the_claim_a_or_b() -> None:
    """development2 p05: viscous drag passes at ΔBIC 29.5; rolling resistance gains 25.1 at
    the end of its range but stands 1.4 errors from its null. Within the "A or B" margin,
    max(6, 2√2 σ_J), below the lead, the failed rival is named beside it (near_failed); one
    further below, one that passed (an ordinary alternative) or one that gains more (outranked)
    is not near_failed's."""
    from pmill_rs.diagnosis.verdict import _describe

    roll = Spec("rolling_resistance", "coefficient", 0.0, 0.05, 0.0, 0.4, False)
    floor = Spec("floor_friction", "friction", 0.0, 0.6, 0.0, 2.0, False)
    lead = _cand(LINEAR, 0.388, [], delta_bic=29.5, error=0.072)
    rival = _cand(roll, 0.4, [], delta_bic=25.1, error=0.28)
    far = _cand(floor, 2.0, [], delta_bic=15.9, error=0.003)
    for c in (lead, rival, far):
        c.path = c.spec.path
        c.robustness = rb.Robustness(c.effect, 1.0, 1.0)
    rival.robustness.reasons.append("1.4 errors from its null (< 2)")
    far.robustness.reasons.append("0.1 errors from its null (< 2)")
    robust = {c.effect: c.robustness for c in (lead, rival, far)}
    gain = lambda c: c.delta_bic  # noqa: E731
    tested = [lead, rival, far]
    assert rivals.near_failed(lead, tested, robust, gain) == [rival]
    assert rivals.outranked(lead, tested, gain) == []
    # A jittery lead widens the margin: 2√2 σ_J = 14.1 at σ_J 5 reaches the floor friction too.
    robust[lead.effect] = rb.Robustness(lead.effect, 5.0, 5.0)
    assert rivals.near_failed(lead, tested, robust, gain) == [rival, far]
    robust[lead.effect] = lead.robustness
    # One that passed is an ordinary alternative, not near_failed's.
    rival.robustness.reasons.clear()
    assert rivals.near_failed(lead, tested, robust, gain) == [] and rivals.alternatives(
        lead, tested, robust, gain
    ) == [rival]
    rival.robustness.reasons.append("1.4 errors from its null (< 2)")
    lead.alternatives = [rival.effect]
    text = _describe(lead, lead.value, lead.error, tested)
    assert (
        " — or rolling_resistance (rolling_resistance.coefficient = 0.4 ± 0.28), which gains nearly as much"
        " (ΔBIC 25.1 against 29.5) but is not robust (1.4 errors from its null (< 2)): the data do not tell"
        " them apart" in text
    )


def test_a_candidate_that_failed_is_credited_no_probability() -> None:
    # Two refined candidates gain ΔS 60 each; the one that failed the robustness stage
    # enters at the baseline's score, so "nothing missing" outweighs it and no probability
    # says what the verdict refuses.
    from pmill_rs.diagnosis.probabilities import _probabilities

    def cand(effect: str, passes: bool):
        r = rb.Robustness(effect, 2.0, 2.0)
        if not passes:
            r.reasons.append("without 5 balls at 250 rpm it gains only ΔBIC 3")
        return SimpleNamespace(
            effect=effect,
            refined=True,
            score=40.0,
            chi2=40.0,
            delta_chi2=60.0,
            selection_gain=60.0,
            robustness=r,
        )

    base = SimpleNamespace(chi2=100.0)
    good, bad = cand("wall_damping", True), cand("viscous_drag", False)
    p = _probabilities([(base, None, [good, bad], [good, bad])], [], None, 20, 10.0)
    prob = dict(zip(p["set"].to_list(), p["probability"].to_list()))
    src = dict(zip(p["set"].to_list(), p["source"].to_list()))
    assert prob["wall_damping"] > 0.99 and src["viscous_drag"] == "not distinguishable"
    assert prob["viscous_drag"] < prob["nothing missing"] < 0.01
    # The temper κ flattens the weights: ΔBIC / κ is what counts.
    pt = _probabilities([(base, None, [good], [good])], [], None, 20, 10.0, temper=4.0)
    pt_prob = dict(zip(pt["set"].to_list(), pt["probability"].to_list()))
    lw = -0.5 * (40.0 + math.log(20)) / 4.0 - 5.0 - (-0.5 * 100.0 / 4.0)
    assert pt_prob["wall_damping"] == pytest.approx(1 / (1 + math.exp(-lw)), rel=1e-9)


def test_the_jackknife_over_conditions_is_the_spread_of_the_left_out_fits() -> None:
    # Three conditions whose rows prefer 0.4, 0.5 and 0.6 with equal weight: the summed
    # score's vertex is their mean, each leave-one-out vertex the mean of the other two, and
    # the jackknife error that of a mean of three values: sd / √3 = 0.1 / √3.
    prefer = {0: 0.4, 1: 0.5, 2: 0.6}
    groups = {"A": [0], "B": [1], "C": [2]}

    def score(comp, rows):
        return SimpleNamespace(chi2=sum(comp[int(r)] for r in rows))

    xs = [0.3 + 0.025 * k for k in range(17)]
    comps = [(x, {r: 400.0 * (x - p) ** 2 for r, p in prefer.items()}) for x in xs]
    c = _cand(LINEAR, 0.5, [(x, sum(cp.values())) for x, cp in comps])
    c.fit_comparisons = comps
    err, theta = rb.jackknife_error(c, groups, np.array([0, 1, 2]), score, window=1e9)
    assert theta == pytest.approx({"A": 0.55, "B": 0.5, "C": 0.45}, rel=1e-9)
    assert err == pytest.approx(0.1 / math.sqrt(3), rel=1e-9)
    # Conditions that agree: no spread.
    same = [(x, {r: 400.0 * (x - 0.5) ** 2 for r in prefer}) for x in xs]
    c.fit_comparisons = same
    assert rb.jackknife_error(c, groups, np.array([0, 1, 2]), score, 1e9)[0] == pytest.approx(0.0, abs=1e-9)
    # Two conditions are too few to say anything.
    assert math.isnan(rb.jackknife_error(c, {"A": [0], "B": [1, 2]}, np.array([0, 1, 2]), score, 1e9)[0])


def test_a_condition_that_pulls_off_the_design_moves_the_value_to_its_edge() -> None:
    # One condition prefers 0.9, far outside the evaluations round the fit (0.4–0.6): left
    # out, the others agree on 0.5; kept, the re-fit vertex is clipped to the design's edge.
    groups = {"A": [0], "B": [1], "C": [2], "D": [3]}
    prefer = {0: 0.5, 1: 0.5, 2: 0.5, 3: 0.9}
    weight = {0: 4000.0, 1: 4000.0, 2: 4000.0, 3: 40.0}

    def score(comp, rows):
        return SimpleNamespace(chi2=sum(comp[int(r)] for r in rows))

    xs = [0.4 + 0.025 * k for k in range(9)]
    comps = [(x, {r: weight[r] * (x - p) ** 2 for r, p in prefer.items()}) for x in xs]
    c = _cand(LINEAR, 0.5, [(x, sum(cp.values())) for x, cp in comps])
    c.fit_comparisons = comps
    err, theta = rb.jackknife_error(c, groups, np.array([0, 1, 2, 3]), score, window=1e9)
    assert theta["D"] == pytest.approx(0.5, abs=1e-9)
    assert all(0.4 <= v <= 0.6 for v in theta.values()) and err > 0


def test_an_offset_shared_by_every_condition_moves_the_value_by_the_projection() -> None:
    # Two power rows (relative prior 2 %) and one slip row (absolute 0.03), signature s:
    # a 2 % shift of both powers moves a weighted least-squares fit by Σ s w e / Σ s² w.
    table = pl.DataFrame(
        {
            "row": [0, 1, 2],
            "observable": ["power_input", "power_input", "slip_factor"],
            "prediction": [5.0, 6.0, 0.4],
            "sigma_eff": [0.1, 0.2, 0.02],
        }
    )
    prior = {"power_input": ("relative", 0.02), "slip_factor": ("absolute", 0.03)}
    base = SimpleNamespace(fit=SimpleNamespace(prior=prior), table=table)
    c = SimpleNamespace(signature=np.array([10.0, 12.0, -0.5]), spec=LINEAR)
    w = np.array([1 / 0.1**2, 1 / 0.2**2, 1 / 0.02**2])
    s = c.signature
    denom = float(np.sum(s * s * w))
    d_power = (10.0 * w[0] * 0.02 * 5.0 + 12.0 * w[1] * 0.02 * 6.0) / denom
    d_slip = (-0.5 * w[2] * 0.03) / denom
    got = rb.implementation_error(c, base, np.array([0, 1, 2]))
    assert got == pytest.approx(math.hypot(d_power, d_slip), rel=1e-12)
    # Without an estimated discrepancy (the fixed floors) there is no prior to shift by.
    assert math.isnan(rb.implementation_error(c, SimpleNamespace(fit=None, table=table), np.array([0, 1, 2])))
    # A switch (no null): its signature is per unit of amplitude, not of a parameter.
    switch = SimpleNamespace(
        signature=c.signature, spec=Spec("hertz", "modulus", None, 1e10, 1e9, 1e11, True)
    )
    assert math.isnan(rb.implementation_error(switch, base, np.array([0, 1, 2])))


def test_a_value_just_below_a_bar_is_shown_below_it() -> None:
    assert rb._below(1.996, 2.0) == "1.996" and rb._below(0.83, 2.0) == "0.8"
    assert rb._below(1.94, 2.0) == "1.9" and rb._below(1.99999, 2.0) == "1.99999"
    assert rb._below(math.nan, 2.0) == "nan"


def _steady_case(steady_signal: bool):
    """Three conditions of one row each: a jittery 5-ball row (its score jumps by ±60 from one
    small step of the parameter to the next, a start that flips regime) and two steady rows,
    which prefer 0.4 with curvature 100 each (``steady_signal``) or are flat."""
    flip = {0.0: 0.0, 0.01: 60.0, 0.02: -60.0, 0.03: 60.0}

    def row_scores(x: float) -> dict[int, float]:
        jitter = flip.get(round(x, 6), 60.0 * math.cos(40.0 * x))
        steady = 100.0 * (x - 0.4) ** 2 if steady_signal else 5.0
        return {0: 20.0 + jitter, 1: steady, 2: steady}

    t = pl.DataFrame({"row": [0, 1, 2], "n_balls": [5, 9, 13], "rpm": [300.0, 300.0, 300.0]})
    base_comp = SimpleNamespace(table=t, rows=row_scores(0.0))
    ctx = SimpleNamespace(
        settings=SimpleNamespace(threshold=10.0),
        score=lambda comp, rows: SimpleNamespace(chi2=sum(comp.rows[int(r)] for r in rows)),
        ens={(5, 300.0, 0.0): 6},
    )
    xs = [0.3 + 0.025 * k for k in range(9)]
    fit = [(x, SimpleNamespace(rows=row_scores(x))) for x in xs]
    c = _cand(LINEAR, 0.4, [(x, sum(cp.rows.values())) for x, cp in fit])
    c.fit_comparisons = fit
    c.comparison = SimpleNamespace(rows=row_scores(0.4))
    offsets = [(x, SimpleNamespace(rows=row_scores(x))) for x in (0.01, 0.02, 0.03)]
    groups = rb._conditions(base_comp, np.array([0, 1, 2]))
    steady = rb._Steady(offsets, rb._jittery_sets(ctx, groups), groups, base_comp)
    return ctx, c, steady, base_comp


def test_a_claim_the_steady_conditions_carry_above_their_own_jitter_stands_without_the_jittery_one() -> None:
    ctx, c, steady, base_comp = _steady_case(steady_signal=True)
    scored = np.array([0, 1, 2])
    # Every condition together: the flipping row sets σ_J ≈ 60 and a bar of about 350.
    null_pts = [(0.0, ctx.score(base_comp, scored).chi2)] + [
        (x, ctx.score(cp, scored).chi2) for x, cp in steady.offsets
    ]
    assert rb.bar(10.0, rb.jitter([(LINEAR.to_u(x), s) for x, s in null_pts])) > 200.0
    found = rb.steady_bar(ctx, c, steady, scored)
    assert found is not None
    label, gain, need, sigma = found
    # Without the 5-ball row: the steady rows' 2 × 16 at the null, 0 at the fit, less ln 2.
    assert label == "5 balls at 300 rpm"
    assert gain == pytest.approx(32.0 - math.log(2.0))
    # Their own jitter is only the parabola's curvature about a line over the offsets.
    assert 0.0 < sigma < 0.1 and need == 10.0


def test_a_claim_the_steady_conditions_carry_reads_its_error_from_them() -> None:
    # The steady rows' profile is 2 × 100 (x − 0.4)²: its ΔS = κ half-width is √(κ / 200).
    # Read on every row, the flipping row's ±60 swings give the profile their own curvature.
    ctx, c, steady, _ = _steady_case(steady_signal=True)
    scored = np.array([0, 1, 2])
    label, _, _, sigma = rb.steady_bar(ctx, c, steady, scored)
    keep = rb.steady_rows(steady, label, scored)
    assert keep.tolist() == [1, 2]
    kappa = rb.temper(10.0, sigma)
    on_steady = rb.profile_error(rb._on_rows(ctx, c, keep), sigma, kappa)
    assert on_steady == pytest.approx(math.sqrt(kappa / 200.0), rel=0.05)
    on_all = rb.profile_error(c, 60.0, kappa)
    assert on_all is None or on_all != pytest.approx(on_steady, rel=0.5)
    # The candidate itself keeps the points of every row.
    assert c.fit_points and not getattr(c, "error_points", None)


def test_without_signal_in_the_steady_conditions_the_jittery_one_cannot_claim() -> None:
    # The same flipping row, the steady rows flat: whatever the full score gained came from the
    # flips, and without them nothing is left to claim.
    ctx, c, steady, base_comp = _steady_case(steady_signal=False)
    assert rb.steady_bar(ctx, c, steady, np.array([0, 1, 2])) is None


def test_the_sets_left_out_are_each_condition_and_the_multistable_ones_together() -> None:
    groups = {"5 balls at 300 rpm": [0], "6 balls at 300 rpm": [1], "9 balls at 300 rpm": [2]}
    ctx = SimpleNamespace(ens={(5, 300.0, 0.0): 6, (6, 300.0, 0.0): 6})
    sets = rb._jittery_sets(ctx, groups)
    assert [name for name, _ in sets] == [
        "5 balls at 300 rpm",
        "6 balls at 300 rpm",
        "9 balls at 300 rpm",
        "5 balls at 300 rpm and 6 balls at 300 rpm",
    ]
    # Every condition multistable: leaving them all out leaves nothing, so no such set.
    ctx_all = SimpleNamespace(ens={(5, 300.0, 0.0): 6, (6, 300.0, 0.0): 6, (9, 300.0, 0.0): 6})
    assert len(rb._jittery_sets(ctx_all, groups)) == 3
    assert rb._jittery_sets(ctx, {"5 balls at 300 rpm": [0]}) == []
