"""Forward selection over the catalog and mis-set parameters (opt-in: ``select=True``,
``parameters=True``), the joint refit and the probabilities of the candidate sets. Small
configurations as in ``test_diagnose.py``; the held-out rates belong to a benchmark.

The strict xfail with two hidden effects (3 min, a full forward selection, expected to fail
until the diagnosis issue is fixed) is marked slow: its case, wall damping 1.4e9 +
wall friction 0.3 under ``select=True, parameters=True``, is the first pair of
``python benches/diagnose_bench.py --selection``, and it runs with::

    python -m pytest -m slow tests/python/test_selection.py
"""

from __future__ import annotations

import dataclasses
import math

import polars as pl
import pytest

import pmill_rs
from pmill_rs import diagnosis, synthetic
from pmill_rs.errors import InvalidParameterError

FILLINGS = (7, 10, 13)
RUN = {
    "revolutions": 8,
    "warmup": 3,
    "top": 2,
    "grid": 5,
    "refine": 3,
    "progress": False,
    "select": True,
    "parameters": True,
}


def test_parameter_candidates() -> None:
    m = pmill_rs.Model.paper()
    s = diagnosis.parameter_spec(m, "speed_ratio")
    assert s.kind == "parameter" and s.path == "speed_ratio" and s.null == m.speed_ratio
    assert s.lower < -1.3 < s.upper and s.to_x(s.to_u(-1.3)) == pytest.approx(-1.3)
    assert diagnosis.set_params(m, {s.path: -1.3}).speed_ratio == -1.3
    assert diagnosis.spec_for(m, "mill_speed_factor").kind == "parameter"
    assert diagnosis.spec_for(m, "wall_damping").kind == "effect"
    with pytest.raises(InvalidParameterError):
        diagnosis.parameter_spec(m, "colour")
    meas = pl.DataFrame(
        {"observable": ["power_input"], "n_balls": [8], "value": [5.0], "sigma": [0.1], "unit": ["W"]}
    )
    with pytest.raises(InvalidParameterError) as e:
        pmill_rs.diagnose(m, meas, max_effects=0, progress=False)
    assert e.value.field == "max_effects"


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason=(
        "chaos, not evidence: the same data claimed wall_damping + wall_friction (P = 1.00) before "
        "the score's numerics were made machine-independent (pmill_rs._exact) and wall_damping + a "
        "mis-set ball-ball friction 0.317 (P = 0.99, the wall friction's P 0.003) after, a last-digit "
        "change; the two frictions are a near-degenerate pair on these fillings, which the verdict "
        "should report as 'A or B' (the diagnosis issue). strict: passes again only when that is fixed."
    ),
)
def test_two_hidden_effects_are_both_found() -> None:
    hidden = {"wall_damping": {"normal_damping": 1.4e9}, "wall_friction": {"friction": 0.3}}
    meas = synthetic.measurements(
        hidden=hidden, n_balls=FILLINGS, revolutions=30, noise=0.03, seed=5, progress=False
    )
    d = pmill_rs.diagnose(pmill_rs.Model.paper(), meas, **RUN)
    got = {c.effect: c for c in d.claimed}
    assert set(got) == {"wall_damping", "wall_friction"}, d.summary()
    assert all(c.kind == "effect" for c in d.claimed)
    assert (
        abs(got["wall_damping"].value / 1.4e9 - 1) < 0.25 and abs(got["wall_friction"].value / 0.3 - 1) < 0.25
    ), d.summary()
    # The path: the score falls at each step.
    p = d.path
    assert (
        p["version"].to_list()[:3] == ["baseline", "+ wall_damping", "+ wall_damping + wall_friction"]
        or p["version"][1] == "+ wall_friction"
    ), p
    assert p["score"].to_list() == sorted(p["score"].to_list(), reverse=True)
    assert p["chi2_dof"][0] > 5 * p["chi2_dof"][-1]
    # The probabilities: one row per set, summing to one, the claimed set most probable.
    pr = d.probabilities
    assert pr is not None and pr["probability"].sum() == pytest.approx(1.0)
    assert set(pr["members"][0].to_list()) == {"wall_damping", "wall_friction"}, pr
    assert "nothing missing" in pr["set"].to_list()
    assert d.fitted_model.get("wall_friction.friction") == pytest.approx(got["wall_friction"].value)


def test_null_data_make_nothing_missing_most_probable() -> None:
    meas = synthetic.measurements(
        hidden=None, n_balls=FILLINGS, revolutions=30, noise=0.03, seed=6, progress=False
    )
    d = pmill_rs.diagnose(pmill_rs.Model.paper(), meas, **RUN)
    assert d.claimed == [] and d.fits, d.summary()
    pr = d.probabilities
    assert pr is not None and pr["set"][0] == "nothing missing", pr
    assert pr["probability"].sum() == pytest.approx(1.0)
    assert len(d.path_steps) == 1


def _fitted(
    value: float, gain: float, points: list[tuple[float, float]], parabola: bool = False
) -> diagnosis.CandidateResult:
    import numpy as np

    spec = diagnosis.Spec("rolling_resistance", "mu_r", 0.0, 0.02, 0.0, 0.05, False)
    return diagnosis.CandidateResult(
        effect="rolling_resistance",
        path="rolling_resistance.mu_r",
        spec=spec,
        signature=np.zeros(1),
        linear_value=value,
        linear_error=0.01,
        linear_delta_chi2=gain,
        refined=True,
        value=value,
        error=0.007,
        score=100.0 - gain,
        base_score=100.0,
        chi2=100.0 - gain,
        n=40,
        parabola_error=parabola,
        fit_points=points,
    )


def test_a_dip_at_one_evaluation_earns_no_claim() -> None:
    # A 13-condition run's false second claim: the best of scattered evaluations gained
    # Δχ² 27 at rolling resistance 0.006, its neighbours (the null among them) nothing.
    import math
    from types import SimpleNamespace

    dip = _fitted(0.006, 27.0, [(0.0, 100.0), (0.006, 73.0), (0.012, 101.0), (0.03, 99.0)])
    assert dip.delta_bic == pytest.approx(27.0 - math.log(40))
    assert dip.selection_gain == pytest.approx(0.0)  # the better neighbour is the null itself
    assert dip.selection_delta_bic < 10.0
    # A wide minimum: the better neighbour gains almost as much, and that counts.
    wide = _fitted(0.02, 60.0, [(0.0, 100.0), (0.015, 45.0), (0.02, 40.0), (0.025, 48.0)])
    assert wide.selection_gain == pytest.approx(55.0)
    # A parabola's vertex is credited its whole gain.
    assert _fitted(
        0.006, 27.0, [(0.0, 100.0), (0.006, 73.0), (0.012, 101.0)], parabola=True
    ).selection_gain == pytest.approx(27.0)
    # The probabilities credit what the selection credits: "nothing missing" wins against
    # the dip with select=True, loses to it on the raw Δχ².
    for c, select, top in (
        (dip, True, "nothing missing"),
        (dip, False, "rolling_resistance"),
        (wide, True, "rolling_resistance"),
    ):
        rounds = [(SimpleNamespace(chi2=100.0), None, [c], [c])]
        p = diagnosis._probabilities(rounds, [], None, 40, 10.0, select)
        assert p["set"][0] == top, (c.value, select, p)
        assert p["probability"].sum() == pytest.approx(1.0)


def test_separating_drop_tests_tell_a_global_dashpot_from_a_wall_dashpot() -> None:
    # The held-out pair the mill cannot decide: wall_damping 1.3e9 + a drag against a
    # mis-set global dashpot 1.28e9. On the wall both dashpots are alike; ball on ball
    # only the global one dissipates more.
    m = pmill_rs.Model.paper()
    empty = pl.DataFrame({"observable": [], "sigma": []}, schema={"observable": pl.Utf8, "sigma": pl.Float64})
    t = diagnosis._separating_tests(
        m,
        empty,
        {"normal_damping": 1.28e9},
        {"wall_damping.normal_damping": 1.3e9, "viscous_drag.coefficient": 0.15},
    )
    assert t.height == 12 and t["z"].is_sorted(descending=True)
    top = t.row(0, named=True)
    assert (top["observable"], top["surface"]) == ("restitution", "ball"), t
    assert top["z"] > 3.0 and top["top"] < top["runner_up"]
    wall = t.filter((pl.col("surface") == "wall") & (pl.col("observable") == "restitution"))
    assert (wall["z"] < 1.0).all(), wall
    # The table's own σ is used where it has that observable.
    meas = pl.DataFrame({"observable": ["restitution"], "sigma": [0.05]})
    t5 = diagnosis._separating_tests(
        m, meas, {"normal_damping": 1.28e9}, {"wall_damping.normal_damping": 1.3e9}
    )
    r = t5.filter(
        (pl.col("surface") == "ball")
        & (pl.col("observable") == "restitution")
        & (pl.col("impact_speed") == 2.0)
    ).row(0, named=True)
    assert r["sigma"] == 0.05 and r["z"] == pytest.approx(abs(r["top"] - r["runner_up"]) / 0.05)


def test_a_chosen_set_is_weighed_against_its_extensions_on_the_rounds_own_terms() -> None:
    # Round 2 refits the discrepancy to the model with A and scores A lower (60) than the
    # round-1 fit did (75). B gains 0.5 over that baseline: "A" must come out most probable,
    # not "A + B" at the round's lower scale.
    from types import SimpleNamespace

    a = _fitted(0.02, 25.0, [(0.0, 100.0), (0.015, 78.0), (0.02, 75.0), (0.025, 79.0)], parabola=True)
    a.effect = "rolling_resistance"
    b = _fitted(0.006, 0.5, [(0.0, 60.0), (0.006, 59.5), (0.012, 61.0)], parabola=True)
    b.effect, b.base_score, b.score, b.chi2 = "adhesion", 60.0, 59.5, 59.5
    rounds = [(SimpleNamespace(chi2=100.0), None, [a], [a]), (SimpleNamespace(chi2=60.0), None, [b], [b])]
    p = diagnosis._probabilities(rounds, [a], None, 40, 10.0, True)
    assert p["set"][0] == "rolling_resistance", p
    # Both on round 1's scale: A as fitted (75), A + B as A less B's gain within round 2.
    assert p.filter(p["set"] == "rolling_resistance")["score"][0] == pytest.approx(75.0)
    assert p.filter(p["set"] == "rolling_resistance + adhesion")["score"][0] == pytest.approx(74.5)
    # Cut short to nothing, the path still names round 2's prefix.
    p0 = diagnosis._probabilities(rounds, [], None, 40, 10.0, True, [a])
    assert (
        "rolling_resistance + adhesion" in p0["set"].to_list()
        or "adhesion + rolling_resistance" in p0["set"].to_list()
    )


def test_the_path_not_taken_after_a_near_tie_enters_the_probabilities() -> None:
    # Round 0: a global dashpot A gains 32, a wall dashpot B 27 (a near tie). On A's path
    # nothing more gains; on B's path a drag C gains 25 more. Without B's path A is the
    # most probable set at P > 0.9 (the held-out claim at 0.93); with it, B + C is.
    from types import SimpleNamespace

    def cand(effect: str, base: float, gain: float):
        c = _fitted(
            0.02,
            gain,
            [(0.0, base), (0.015, base - gain + 1), (0.02, base - gain), (0.025, base - gain + 1)],
            parabola=True,
        )
        c.effect, c.base_score, c.score, c.chi2 = effect, base, base - gain, base - gain
        return c

    a, b = cand("normal_damping", 100.0, 32.0), cand("wall_damping", 100.0, 27.0)
    r0 = (SimpleNamespace(chi2=100.0), None, [a, b], [a, b])
    main = [r0, (SimpleNamespace(chi2=68.0), None, [cand("viscous_drag", 68.0, 1.0)], [])]
    alt = [r0, (SimpleNamespace(chi2=71.0), None, [cand("viscous_drag", 71.0, 25.0)], [])]
    alone = diagnosis._probabilities(main, [a], None, 40, 10.0, True)
    assert alone["set"][0] == "normal_damping" and alone["probability"][0] > 0.9, alone
    both = diagnosis._probabilities(main, [a], None, 40, 10.0, True, None, [(alt, [b])])
    top = both.row(0, named=True)
    assert set(top["members"]) == {"wall_damping", "viscous_drag"}, both
    # On round 0's scale: B's 73 less the drag's 25 within B's round.
    assert top["score"] == pytest.approx(48.0)
    assert both["probability"].sum() == pytest.approx(1.0)
    assert both.filter(pl.col("set") == "normal_damping")["probability"][0] < 0.1
    # The fitted values of the path not taken are there for the separating drop tests.
    values = diagnosis._set_values(main, [a], None, [(alt, [b])])
    assert frozenset({"wall_damping", "viscous_drag"}) in values


def _joint_case(
    curvature: tuple[float, float],
    jitter: float,
    *,
    sequential_factor: float = 1.0,
    vertex_penalty: float = 0.0,
) -> tuple[diagnosis._JointFit, list[diagnosis.CandidateResult]]:
    """:func:`diagnosis._joint_fit` on a score that is a known quadratic in the unit search
    axes of two parameters, S = 50 + ½ Σ c_i (u_i − u*_i)², plus a fixed jitter pattern of
    amplitude ``jitter`` (no simulation: the evaluation reads the parameters back). The
    sequential fits' errors are the quadratic's times ``sequential_factor``; the surrogate's
    vertex (the tenth evaluation) scores ``vertex_penalty`` worse."""
    import math
    from types import SimpleNamespace

    import numpy as np

    from pmill_rs.calibration import get_param

    m = pmill_rs.Model.paper()
    specs = [diagnosis.parameter_spec(m, "ball_density"), diagnosis.parameter_spec(m, "friction")]
    u_star = np.array([0.5, 0.5])
    sel = []
    for sp, c in zip(specs, curvature):
        x = sp.to_x(0.5)
        err_u = sequential_factor * math.sqrt(2.0 / c)  # Δχ² = 1 half-width of ½ c u²
        sel.append(
            diagnosis.CandidateResult(
                effect=sp.effect,
                path=sp.path,
                spec=sp,
                signature=np.zeros(1),
                linear_value=x,
                linear_error=math.nan,
                linear_delta_chi2=0.0,
                value=x,
                error=err_u * sp.dx_du(0.5),
            )
        )
    pattern = iter([0.0, 1.0, -1.0, -1.0, 1.0, 0.5, -0.5, 1.0, -1.0, 0.3])
    calls = iter(range(100))

    def evaluate(models):
        out = []
        for mm in models:
            u = np.array([sp.to_u(get_param(mm, sp.path)) for sp in specs])
            s = (
                50.0
                + 0.5 * float(np.sum(np.array(curvature) * (u - u_star) ** 2))
                + jitter * next(pattern, 0.0)
            )
            s += vertex_penalty if next(calls) == 9 else 0.0
            out.append(SimpleNamespace(chi2=s, fit=None, comp=None))
        return out

    return diagnosis._joint_fit(m, sel, say=lambda *_: None, evaluate=evaluate), sel


def test_joint_errors_come_from_a_resolved_curvature() -> None:
    # Curvatures 2e4 and 5e3 per unit u² with no jitter: the joint errors are the quadratic's
    # own, sqrt(2 / c) in u, mapped to the parameters.
    j, sel = _joint_case((2e4, 5e3), 0.0)
    assert j.accepted and "resolve" not in j.note, j.note
    for c in sel:
        assert j.errors[c.path] == pytest.approx(c.error, rel=0.05), (c.path, j.errors, c.error)


def test_joint_errors_fall_back_when_the_jitter_hides_a_curvature() -> None:
    # One curvature (40 per u²) gives Δχ² ≈ 0.2–0.4 over the design, far below a jitter of 3:
    # 2 H⁻¹ would be noise, so the sequential errors are kept and the note says why.
    j, sel = _joint_case((2e4, 40.0), 3.0)
    assert "does not resolve the curvature" in j.note, j.note
    for c in sel:
        assert j.errors[c.path] == pytest.approx(c.error, rel=1e-9)


def test_a_resolved_curvature_gives_the_errors_when_the_vertex_is_refused() -> None:
    # The one-parameter fits took their best evaluations and came with errors 5× too wide
    # (as a held-out Hertz + wall-friction pair did); the joint design resolves the
    # curvature, its vertex scores worse and is refused: the sequential values stand with
    # the quadratic's errors round them.
    j, sel = _joint_case((2e4, 5e3), 0.0, sequential_factor=5.0, vertex_penalty=100.0)
    assert not j.accepted and j.curvature_resolved, j.note
    for c in sel:
        assert j.values[c.path] == c.value
        assert j.errors[c.path] == pytest.approx(c.error / 5.0, rel=0.05), (c.path, j.errors, c.error)


def test_a_candidate_whose_signature_aliases_a_refined_one_is_refined_too() -> None:
    """The screening ranks two effects that move the same rows the same way by its probe's
    curvature, not by the data, so a candidate outside the top few whose whitened signature
    lies within ALIAS_COSINE of a refined one's is refined too. Closest first, at most
    MAX_ALIASES. Either sign counts. Not one that screens below a quarter of the threshold,
    nor one pointing elsewhere. The cosine is whitened by σ_eff: a row with a large σ barely
    counts."""
    from types import SimpleNamespace

    import numpy as np

    from pmill_rs.diagnosis import selection

    sigma = np.array([1.0, 1.0, 1.0, 1.0, 100.0])
    table = pl.DataFrame({"row": [0, 1, 2, 3, 4], "sigma_eff": sigma.tolist()})
    base = SimpleNamespace(table=table)
    scored = np.arange(5)

    def cand(name: str, sig: list[float], lin: float) -> SimpleNamespace:
        return SimpleNamespace(effect=name, signature=np.array(sig), linear_delta_chi2=lin)

    lead = cand("rolling_resistance", [1, 0, 0, 0, 0], 12.0)
    second = cand("viscous_drag", [0, 1, 1, 0, 0], 9.0)
    third = cand("adhesion", [0, 0, 0, 1, 0], 8.0)
    floor = cand("floor_friction", [0, 1, 0.9, 0, 900], 6.0)  # the 900 is at σ 100: 9 in z
    flipped = cand("mill_speed_factor", [-1, -0.1, 0, 0, 0], 5.0)
    weak = cand("hertz", [1, 0, 0, 0, 0], 2.0)  # aliases the leader, but screens below 10/4
    other = cand("wall_friction", [0, 0, 0, 0.3, 100], 5.0)
    order = [lead, second, third, floor, flipped, other, weak]
    chosen = [lead, second, third]
    cos = selection.signature_cosine(floor.signature, second.signature, sigma)
    wa = np.array([0, 1, 0.9, 0, 9.0])
    assert cos == pytest.approx(float(wa @ [0, 1, 1, 0, 0] / np.linalg.norm(wa) / np.sqrt(2)), rel=1e-12)
    assert cos < selection.ALIAS_COSINE  # the large-σ row does count, whitened
    floor.signature = np.array([0, 1, 0.9, 0, 0.0])
    got = selection._aliases(order, chosen, base, scored, 10.0)
    assert [(c.effect, x.effect) for c, x, _ in got] == [
        ("floor_friction", "viscous_drag"),
        ("mill_speed_factor", "rolling_resistance"),
    ]
    assert got[1][2] < 0 and all(abs(c) >= selection.ALIAS_COSINE for _, _, c in got)
    assert abs(got[0][2]) >= abs(got[1][2])
    # Nothing is refined on a round whose leader screens below a quarter of the threshold.
    assert selection._aliases(order, chosen, base, scored, 100.0) == []
    # A candidate with no finite signature is never an alias.
    nan = cand("adhesion2", [math.nan] * 5, 9.0)
    assert selection._aliases([lead, nan], [lead], base, scored, 10.0) == []


def test_a_claim_is_weighed_against_the_full_fits_of_its_challengers() -> None:
    """When a round's best full fit clears the threshold, the unrefined candidates whose
    whitened signature lies within CHALLENGER_COSINE of the leader's (and that screened above
    a quarter of the threshold) are refined too, the closest first, at most MAX_CHALLENGERS,
    and widened at an edge like the others. Nothing more is refined when no full fit clears
    the threshold."""
    from types import SimpleNamespace

    import numpy as np

    from pmill_rs.diagnosis import selection

    sigma = np.ones(4)
    base = SimpleNamespace(table=pl.DataFrame({"row": [0, 1, 2, 3], "sigma_eff": sigma.tolist()}))
    scored = np.arange(4)

    def cand(name: str, sig: list[float], lin: float, gain: float = math.nan) -> SimpleNamespace:
        return SimpleNamespace(
            effect=name,
            signature=np.array(sig, dtype=float),
            linear_delta_chi2=lin,
            delta_bic=gain,
            selection_delta_bic=gain,
            refined=math.isfinite(gain),
        )

    lead = cand("viscous_drag", [1, 1, 0, 0], 20.0, gain=16.9)
    second = cand("adhesion", [0, 0, 1, 0], 12.0, gain=3.0)
    floor = cand("floor_friction", [2, 0, 1, 1], 4.0)  # cosine 0.58 with the lead
    roll = cand("rolling_resistance", [1, 0, 1, 1], 3.0)  # cosine 0.41: not a challenger
    speed = cand("mill_speed_factor", [-1, -1, 0.2, 0], 5.0)  # cosine -0.99: either sign
    faint = cand("hertz", [1, 1, 0, 0], 2.0)  # screens below 10 / 4
    order = [lead, second, speed, floor, roll, faint]
    calls = []

    def fake_refine(ctx, current, chosen, base, scored, carried=None):
        calls.append([c.effect for c in chosen])
        for c in chosen:
            c.refined, c.delta_bic = True, 15.0
        return {c.effect: {0.5: None} for c in chosen}

    widened = []
    said: list[str] = []
    ctx = SimpleNamespace(settings=SimpleNamespace(select=False, threshold=10.0), say=said.append)
    orig = selection.refine, selection.widen_at_edge
    selection.refine = fake_refine
    selection.widen_at_edge = lambda ctx, cur, ch, b, sc, pts: widened.append([c.effect for c in ch])
    try:
        pts: dict = {}
        got = selection._challenge(ctx, None, order, [lead, second], base, scored, pts)
        assert [c.effect for c in got] == ["mill_speed_factor", "floor_friction"]
        assert calls == [["mill_speed_factor", "floor_friction"]] and widened == [calls[0]]
        assert set(pts) == {"mill_speed_factor", "floor_friction"}
        assert (
            "before a claim of viscous_drag" in said[0]
            and "floor_friction (signature cosine +0.58)" in said[0]
        )
        # No full fit clears the threshold: no challenger is refined.
        lead.delta_bic = lead.selection_delta_bic = 9.0
        floor.refined = speed.refined = False
        calls.clear()
        assert selection._challenge(ctx, None, order, [lead, second], base, scored, {}) == [] and calls == []
    finally:
        selection.refine, selection.widen_at_edge = orig
    assert selection.MAX_CHALLENGERS == 2 and selection.CHALLENGER_COSINE < selection.ALIAS_COSINE


def test_a_later_round_refines_every_candidate_near_its_leader() -> None:
    """After a first choice the screened Δχ² lie close together: a later round refines every
    candidate that screens within LATER_ROUND_SHARE of the leader's and above the round's
    minimum, beyond the top few, in screening order."""
    from types import SimpleNamespace

    from pmill_rs.diagnosis import selection

    def cand(name: str, lin: float) -> SimpleNamespace:
        return SimpleNamespace(effect=name, linear_delta_chi2=lin)

    # development2 p18 on top of wall_damping: the truth (viscous_drag) screened fourth.
    order = [cand(n, x) for n, x in [("rolling", 12.0), ("floor", 10.0), ("wall", 9.0), ("drag", 7.0)]]
    order += [cand("speed", 5.0), cand("adhesion", 3.0)]
    got = selection.later_round_extra(order, order[:3], 5.0)
    assert [c.effect for c in got] == ["drag"]  # 7 ≥ 12/2; 5 < 6
    assert [c.effect for c in selection.later_round_extra(order, order[:1], 5.0)] == ["floor", "wall", "drag"]
    # The round's minimum holds when the leader is weak: 4 × 0.5 = 2 < 5.
    weak = [cand("a", 6.0), cand("b", 4.0)]
    assert selection.later_round_extra(weak, weak[:1], 5.0) == []
    assert selection.LATER_ROUND_SHARE == 0.5


def test_round_0_refines_a_near_tie_at_its_cut() -> None:
    """Round 0 refines its top few and, beyond them, the best candidate that screens within
    ROUND0_TIE_SHARE of the leader's Δχ² and above half the threshold (heldout10 w26: the
    true viscous drag screened fourth, 10.8 beside 12.7, 12.0 and 11.6, and was never fitted)."""
    from types import SimpleNamespace

    from pmill_rs.diagnosis import selection

    def cand(name: str, lin: float) -> SimpleNamespace:
        return SimpleNamespace(effect=name, linear_delta_chi2=lin)

    names = [("wall_damping", 12.70), ("floor", 11.99), ("rolling", 11.57), ("drag", 10.76), ("wall", 7.78)]
    order = [cand(n, x) for n, x in names]
    share = selection.ROUND0_TIE_SHARE
    got = selection.near_leader(order, order[:3], 5.0, share)[: selection.MAX_ROUND0_TIES]
    assert [c.effect for c in got] == ["drag"]  # 10.76 ≥ 0.75 × 12.70 = 9.5; 7.78 is not
    # A clear leader leaves no tie: 12.70 against 8.
    clear = [cand("a", 12.7), cand("b", 9.0), cand("c", 8.5), cand("d", 8.0)]
    assert selection.near_leader(clear, clear[:3], 5.0, share) == []
    # On data the model fits nothing screens above half the threshold: no tie is refined.
    null = [cand("a", 4.0), cand("b", 3.9), cand("c", 3.8), cand("d", 3.7)]
    assert selection.near_leader(null, null[:3], 5.0, share) == []
    assert selection.MAX_ROUND0_TIES == 1 and selection.LATER_ROUND_SHARE < share < 1.0


def test_a_fit_at_the_upper_edge_of_its_range_is_refitted_on_a_wider_one() -> None:
    """An effect that grows from nothing and is fitted at the upper end of its linear range
    wants more than the range holds (the other implementation's rolling resistance 0.3 lies
    beyond the catalog's 0.2): its range is widened WIDEN-fold and it is refitted, its
    evaluations carried over as the same parameter values, bit for bit. A log axis, a null
    inside the range, a mis-set parameter or a fit inside the range is left alone."""
    from types import SimpleNamespace

    from pmill_rs.diagnosis import refinement as rf
    from pmill_rs.diagnosis.candidates import Spec

    roll = Spec("rolling_resistance", "coefficient", 0.0, 0.05, 0.0, 0.2, False)

    def cand(spec: Spec, value: float, refined: bool = True, error: float = 0.01) -> SimpleNamespace:
        return SimpleNamespace(
            effect=spec.effect, path=spec.path, spec=spec, value=value, error=error, refined=refined, note=""
        )

    assert rf.at_upper_edge(cand(roll, 0.19)) and rf.at_upper_edge(cand(roll, 0.2))
    assert not rf.at_upper_edge(cand(roll, 0.18))  # u = 0.9 < EDGE_U, its error inside the range
    # ... but an error that reaches past the end from the upper half cuts the profile.
    assert rf.at_upper_edge(cand(roll, 0.185, error=0.048))
    assert rf.at_upper_edge(cand(roll, 0.12, error=math.inf)) is False  # not a finite error
    assert not rf.at_upper_edge(cand(roll, 0.09, error=0.5))  # the lower half: a flat profile
    assert not rf.at_upper_edge(cand(roll, 0.2, refined=False))
    assert not rf.at_upper_edge(cand(roll, math.nan))
    wall = Spec("wall_friction", "friction", 0.65, 0.39, 0.05, 1.5, True)
    assert not rf.at_upper_edge(cand(wall, 1.5))  # a log axis, its null inside the range
    gear = Spec("speed_ratio", "speed_ratio", -1.25, -1.275, -1.375, -1.125, False, kind="parameter")
    assert not rf.at_upper_edge(cand(gear, -1.125))
    # The carried evaluations: u / WIDEN on the wide axis is the same value, bit for bit.
    wide = Spec("rolling_resistance", "coefficient", 0.0, 0.05, 0.0, 0.2 * rf.WIDEN, False)
    for u in (0.0, 0.25, 1.0 / 3.0, 0.5875, 0.95, 1.0, 0.123456789):
        assert wide.to_x(u / rf.WIDEN) == roll.to_x(u), u

    # widen_at_edge refits only the edge candidates, on the wide range, with their points.
    calls = []

    def fake_refine(ctx, current, chosen, base, scored, carried=None):
        calls.append(([c.effect for c in chosen], {k: sorted(v) for k, v in (carried or {}).items()}))
        for c in chosen:
            c.value = 0.3
        return {}

    said = []
    ctx = SimpleNamespace(say=said.append)
    at_edge, inside = cand(roll, 0.2), cand(wall, 1.0)
    orig = rf.refine
    rf.refine = fake_refine
    try:
        got = rf.widen_at_edge(
            ctx, None, [at_edge, inside], None, None, {"rolling_resistance": {0.5: 1, 1.0: 2}}
        )
    finally:
        rf.refine = orig
    assert got == [at_edge] and calls == [(["rolling_resistance"], {"rolling_resistance": [0.25, 0.5]})]
    assert at_edge.spec.upper == 0.4 and inside.spec is wall and at_edge.value == 0.3
    assert "widened from [0, 0.2]" in at_edge.note and "rolling_resistance" in said[0]
    # A mis-set parameter whose range lies below 0 (the gearing) is never widened, nor does it
    # break the widening of the others (select mode with parameters raised KeyError here).
    at_edge2 = cand(roll, 0.2)
    rf.refine = fake_refine
    try:
        got = rf.widen_at_edge(ctx, None, [cand(gear, -1.125), at_edge2], None, None, {})
    finally:
        rf.refine = orig
    assert got == [at_edge2]
    assert rf.widen_at_edge(ctx, None, [cand(gear, -1.2)], None, None, {}) == []
    # Not past the values the catalog accepts: floor friction's range ends at its bound, 2.
    floor = cand(Spec("floor_friction", "friction", 0.0, 0.6, 0.0, 2.0, False), 1.99)
    assert rf.at_upper_edge(floor) and rf._wider(floor.spec) == 2.0
    assert rf.widen_at_edge(ctx, None, [floor], None, None, {}) == []
    assert floor.spec.upper == 2.0 and "the values the catalog accepts" in floor.note
    # A range capped by the bound: viscous drag's 0.3 widens to 0.6 (its bound is 10).
    assert rf._wider(Spec("viscous_drag", "coefficient", 0.0, 0.05, 0.0, 0.3, False)) == 0.6
    assert rf._wider(Spec("rolling_resistance", "coefficient", 0.0, 0.05, 0.0, 0.3, False)) == 0.5

    # A wider range that diverges (adhesion holding a dropped ball) leaves the first fits.
    def diverging(ctx, current, chosen, base, scored, carried=None):
        raise pmill_rs.SimulationDiverged("simulation diverged at step 7. more")

    back = cand(roll, 0.2)
    rf.refine = diverging
    try:
        assert rf.widen_at_edge(ctx, None, [back], None, None, {}) == []
    finally:
        rf.refine = orig
    assert back.spec is roll and back.value == 0.2 and "a wider one diverges" in back.note

    # A refit still at the end of its widened range is widened again, up to the catalog's
    # bound (rolling resistance: 0.2 -> 0.4 -> 0.5), each time with the points it has on its
    # new axis; it stops there, at the values the catalog accepts.
    steps = []

    def to_edge(ctx, current, chosen, base, scored, carried=None):
        steps.append((chosen[0].spec.upper, sorted(carried["rolling_resistance"])))
        for c in chosen:
            c.value = c.spec.upper
        return {"rolling_resistance": {u: 0 for u in carried["rolling_resistance"]} | {0.75: 0}}

    far = cand(roll, 0.2)
    rf.refine = to_edge
    try:
        assert rf.widen_at_edge(ctx, None, [far], None, None, {"rolling_resistance": {1.0: 0}}) == [far]
    finally:
        rf.refine = orig
    assert [u for u, _ in steps] == [0.4, 0.5] and far.spec.upper == 0.5
    assert steps[0][1] == [0.5] and steps[1][1] == pytest.approx([0.4, 0.6])
    assert "widened from [0, 0.2] to [0, 0.5]" in far.note and "the values the catalog accepts" in far.note


def test_a_later_round_probes_only_what_could_matter_on_top_of_the_choice() -> None:
    """Without ``select`` a later round keeps round 0's signature for a candidate near
    nothing in round 0 whose round-0 signature projected on the residuals the choice leaves
    is near nothing too (both below REUSE_BELOW × threshold): no probe for it, its screening
    that projection. Every other candidate is probed on top of the choice, in one pool; with
    no round 0 to reuse (or another probe value there) every candidate is probed."""
    from types import SimpleNamespace

    import numpy as np

    from pmill_rs.diagnosis import screening
    from pmill_rs.diagnosis.candidates import spec_for

    model = pmill_rs.Model.paper()
    rows = [0, 1, 2, 3]
    residual = [1.0, 2.0, 0.0, 0.0]  # what the choice so far leaves
    table = pl.DataFrame(
        {"row": rows, "residual": residual, "sigma_eff": [1.0] * 4, "prediction": [10.0, 10.0, 10.0, 10.0]}
    )
    base = SimpleNamespace(table=table, plain_chi2=5.0, chi2=5.0, fit=None)
    # Each probe moves the rows by its effect's own pattern (per unit of its parameter).
    # (Scaled so that every linear offset lies within its search range: a gain is what a
    # physical value removes, and rolling resistance's range ends at 0.2.)
    moves = {
        "rolling_resistance": [5.0, 10.0, 0.0, 0.0],
        "floor_friction": [0.0, 0.0, 0.0, 3.0],
        "viscous_drag": [0.0] * 4,
    }
    calls: list[list[str]] = []

    def comparisons(models: list) -> list:
        calls.append([next(iter(m.effects)) for m in models])
        out = []
        for m in models:
            ((name, params),) = m.effects.items()
            x = next(iter(params.values()))
            out.append(
                SimpleNamespace(
                    table=pl.DataFrame({"row": rows, "prediction": [10.0 + x * d for d in moves[name]]})
                )
            )
        return out

    said: list[str] = []
    ctx = SimpleNamespace(
        settings=SimpleNamespace(select=False, threshold=10.0),
        disc=SimpleNamespace(estimated=True),
        say=said.append,
        lap=lambda *a: None,
        score=lambda comp, scored: base,
        comparisons=comparisons,
    )
    specs = [spec_for(model, e) for e in ("viscous_drag", "rolling_resistance", "floor_friction")]

    def round0(sp, sig: list[float], lin: float) -> SimpleNamespace:
        return SimpleNamespace(spec=sp, signature=np.array(sig), linear_delta_chi2=lin, probe=sp.probe)

    reuse = {
        "viscous_drag": round0(specs[0], [0.0, 0.0, 7.0, 0.0], 1.0),  # near nothing in both: kept
        "rolling_resistance": round0(specs[1], [10.0, 20.0, 0.0, 0.0], 1.0),  # projects 5 now: probed
        "floor_friction": round0(specs[2], [0.0, 0.0, 0.0, 0.0], 8.0),  # screened 8 in round 0: probed
    }
    scored = np.array(rows)
    current_comp = SimpleNamespace(used=None)
    got = screening.screen(ctx, model, specs, "with wall_damping", scored, current_comp, reuse)
    assert got[1] is current_comp and calls == [["rolling_resistance", "floor_friction"]]
    res = {c.effect: c for c in got[3]}
    assert res["viscous_drag"].signature is reuse["viscous_drag"].signature
    assert res["viscous_drag"].linear_delta_chi2 == 0.0  # its signature misses the residual rows
    # The probed ones read their own probes: the rolling resistance's signature is its move.
    assert res["rolling_resistance"].signature.tolist() == pytest.approx([5.0, 10.0, 0.0, 0.0])
    assert res["rolling_resistance"].linear_delta_chi2 == pytest.approx(5.0)
    assert res["floor_friction"].linear_delta_chi2 == 0.0
    assert "2 model variants; viscous_drag by their round-0 signatures" in said[0]
    # Without round 0's screening, or with another probe value there, everything is probed.
    calls.clear()
    screening.screen(ctx, model, specs, "with wall_damping", scored, current_comp, None)
    assert calls == [["viscous_drag", "rolling_resistance", "floor_friction"]]
    other = dataclasses.replace(specs[0], probe=2 * specs[0].probe)
    assert not screening.reusable(reuse, other, scored) and screening.reusable(reuse, specs[0], scored)
    assert not screening.reusable(reuse, specs[0], np.arange(3))  # other scored rows
    assert screening.REUSE_BELOW == 0.25


def test_round_0_screens_an_effect_that_grows_from_nothing_by_the_better_of_two_probes() -> None:
    """A strong effect's signature can change shape between its null and its value, so the
    small probe alone may miss it (development2 p05: a rolling resistance 0.3 screened 1.3 at
    0.05 and 11.1 at 0.1). When no candidate screens above SECOND_PROBE_BELOW × threshold at
    its probe, round 0 probes each effect that grows from nothing at SECOND_PROBE_SHARE of its
    range too, and screens it by the secant that fits better (its value, error and signature
    that secant's, its ``probe`` the value read); an effect with a null inside its range (the
    wall friction) is probed once. A round 0 whose leader screens above the threshold probes
    nothing more. A later round probes each at the value round 0 read."""
    from types import SimpleNamespace

    import numpy as np

    from pmill_rs.diagnosis import screening
    from pmill_rs.diagnosis.candidates import spec_for

    model = pmill_rs.Model.paper()
    rows = [0, 1, 2]
    table = pl.DataFrame(
        {"row": rows, "residual": [0.0, 0.0, 2.0], "sigma_eff": [1.0] * 3, "prediction": [10.0] * 3}
    )
    base = SimpleNamespace(table=table, plain_chi2=4.0, chi2=4.0, fit=None)
    roll, wall = spec_for(model, "rolling_resistance"), spec_for(model, "wall_friction")
    second = screening.SECOND_PROBE_SHARE * roll.upper
    calls: list[list[tuple[str, float]]] = []

    def predictions(name: str, x: float) -> list[float]:
        if name == "rolling_resistance":  # moves row 0 up to the probe, row 2 beyond it
            return [10.0 + x, 10.0, 10.0 + 20.0 * max(x - roll.probe, 0.0)]
        return [10.0, 10.0 + (x - wall.null), 10.0]

    def comparisons(models: list) -> list:
        out, call = [], []
        for m in models:
            if not m.effects:
                out.append(SimpleNamespace(table=pl.DataFrame({"row": rows, "prediction": [10.0] * 3})))
                call.append(("baseline", math.nan))
                continue
            ((name, params),) = m.effects.items()
            x = params.get("coefficient", params.get("friction"))
            call.append((name, x))
            out.append(SimpleNamespace(table=pl.DataFrame({"row": rows, "prediction": predictions(name, x)})))
        calls.append(call)
        return out

    ctx = SimpleNamespace(
        settings=SimpleNamespace(select=False, threshold=10.0),
        disc=SimpleNamespace(estimated=True),
        say=lambda *a: None,
        lap=lambda *a: None,
        score=lambda comp, scored: base,
        comparisons=comparisons,
    )
    got = screening.screen(ctx, model, [roll, wall], "baseline", np.array(rows), None)
    assert [x for _, x in calls[0][1:]] == [roll.probe, wall.probe] and calls[1] == [
        ("rolling_resistance", second)
    ]
    res = {c.effect: c for c in got[3]}
    r = res["rolling_resistance"]
    # The first secant moves row 0 only (Δχ² 0); the second, per unit, (1, 0, 20 (x − probe) / x).
    s2 = 20.0 * (second - roll.probe) / second
    assert r.signature.tolist() == pytest.approx([1.0, 0.0, s2])
    assert r.probe == second and r.linear_delta_chi2 == pytest.approx((2 * s2) ** 2 / (1 + s2**2))
    assert res["wall_friction"].probe == wall.probe and res["wall_friction"].linear_delta_chi2 == 0.0
    assert screening.second_probe(roll) == second and screening.second_probe(wall) is None
    assert screening.probe_value(roll, {"rolling_resistance": r}, later=True) == second
    assert screening.probe_value(roll, None, later=True) == roll.probe == screening.probe_value(roll)
    # A leader above the threshold at its probe (the wall friction moving the residual row):
    # no second probe.
    calls.clear()
    base.table = table.with_columns(pl.Series("residual", [0.0, 20.0, 0.0]))
    got = screening.screen(ctx, model, [roll, wall], "baseline", np.array(rows), None)
    assert len(calls) == 1 and {c.effect: c.probe for c in got[3]}["rolling_resistance"] == roll.probe


def test_a_later_round_probes_twice_only_when_the_choice_still_leaves_a_scale_implausible() -> None:
    """heldout9 v22: a rolling resistance 0.2 beside a wall damping screened 7 at its probe on
    top of the choice and 13 at SECOND_PROBE_SHARE of its range. A later round whose baseline
    (the choice so far) still leaves some discrepancy scale implausible probes each effect
    that grows from nothing a second time when no candidate reaches the gate; one whose
    choice leaves every scale plausible probes once."""
    from types import SimpleNamespace

    import numpy as np

    from pmill_rs.diagnosis import screening
    from pmill_rs.diagnosis.candidates import spec_for

    model = pmill_rs.Model.paper()
    rows = [0, 1, 2]
    table = pl.DataFrame(
        {"row": rows, "residual": [0.0, 0.0, 2.0], "sigma_eff": [1.0] * 3, "prediction": [10.0] * 3}
    )
    left = {"impacts_per_rev": (0.139, 0.1)}
    fit = SimpleNamespace(implausible=lambda plausible: dict(left) if plausible == 5.0 else {})
    base = SimpleNamespace(table=table, plain_chi2=4.0, chi2=4.0, fit=fit)
    roll, wall = spec_for(model, "rolling_resistance"), spec_for(model, "wall_friction")
    calls: list[list[tuple[str, float]]] = []

    def comparisons(models: list) -> list:
        out, call = [], []
        for m in models:
            ((name, params),) = m.effects.items()
            x = params.get("coefficient", params.get("friction"))
            call.append((name, x))
            moved = (
                [10.0 + x, 10.0, 10.0 + 20.0 * max(x - roll.probe, 0.0)]
                if name == "rolling_resistance"
                else [10.0] * 3
            )
            out.append(SimpleNamespace(table=pl.DataFrame({"row": rows, "prediction": moved})))
        calls.append(call)
        return out

    said: list[str] = []
    ctx = SimpleNamespace(
        settings=SimpleNamespace(select=False, threshold=10.0, plausible=5.0),
        disc=SimpleNamespace(estimated=True),
        say=said.append,
        lap=lambda *a: None,
        score=lambda comp, scored: base,
        comparisons=comparisons,
    )
    current_comp = SimpleNamespace(used=None)
    got = screening.screen(ctx, model, [roll, wall], "with wall_damping", np.array(rows), current_comp, None)
    second = screening.SECOND_PROBE_SHARE * roll.upper
    assert calls == [
        [("rolling_resistance", roll.probe), ("wall_friction", wall.probe)],
        [("rolling_resistance", second)],
    ]
    assert "still leaves impacts_per_rev implausible" in said[-1]
    assert {c.effect: c.probe for c in got[3]}["rolling_resistance"] == second
    assert screening.still_missing(ctx, base) == left
    # Every scale plausible after the choice: one probe each, as before.
    calls.clear()
    left.clear()
    got = screening.screen(ctx, model, [roll, wall], "with wall_damping", np.array(rows), current_comp, None)
    assert len(calls) == 1 and {c.effect: c.probe for c in got[3]}["rolling_resistance"] == roll.probe
    # Without an estimated discrepancy (fixed floors) there is no scale to judge.
    assert screening.still_missing(ctx, SimpleNamespace(fit=None)) == {}
