"""The diagnosis names the hidden effect, claims nothing on data without one and says so
when the catalog lacks the effect. Small configurations (three fillings, 8 revolutions per
condition) keep the default run short; ``benches/diagnose_bench.py`` runs the full-strength
versions (12 conditions, 20 revolutions)."""

from __future__ import annotations

import math

import numpy as np
import polars as pl
import pytest
from matplotlib.ticker import NullFormatter

import pmill_rs
import small_pair  # the shared small pair case (tests/python/small_pair.py)
from pmill_rs import diagnosis, synthetic
from pmill_rs.diagnosis.report import plot_fits

FILLINGS = (7, 10, 13)
RUN = {"revolutions": 8, "warmup": 3, "top": 2, "grid": 5, "refine": 3, "progress": False}

#: Hidden effects at moderate strength: (parameter, true value).
HIDDEN = {
    "wall_damping": ("normal_damping", 1.4e9),
    "adhesion": ("strength", 3e7),
    "mill_speed_factor": ("factor", 0.88),
    "wall_friction": ("friction", 0.2),
    "hertz": ("modulus", 5e10),
}

SADDLE = {"fx": "-k*mass*y", "fy": "-k*mass*x", "k": 6000.0}

_cache: dict[str, diagnosis.Diagnosis] = {}


def _data(hidden, seed: int, noise: float = 0.03) -> pl.DataFrame:
    return synthetic.measurements(
        hidden=hidden, n_balls=FILLINGS, revolutions=30, noise=noise, seed=seed, progress=False
    )


def _diagnosis(key: str) -> diagnosis.Diagnosis:
    if key not in _cache:
        if key == "none":
            hidden = None
        elif key == "saddle":
            hidden = lambda m: m.with_expression("saddle", **SADDLE)  # noqa: E731
        else:
            p, v = HIDDEN[key]
            hidden = {key: {p: v}}
        meas = _data(hidden, seed=11 + [*HIDDEN, "none", "saddle"].index(key))
        _cache[key] = pmill_rs.diagnose(pmill_rs.Model.paper(), meas, **RUN)
    return _cache[key]


#: The default run diagnoses the wall dashpot (its diagnosis is the report tests' too) and the
#: mill speed; the other three run with ``-m slow`` and at full strength in
#: ``python benches/diagnose_bench.py --sweep --cases adhesion hertz wall_friction``.
SLOW_HIDDEN = ("adhesion", "hertz", "wall_friction")


@pytest.mark.parametrize(
    "effect", [pytest.param(e, marks=pytest.mark.slow) if e in SLOW_HIDDEN else e for e in HIDDEN]
)
def test_hidden_catalog_effect_is_found(effect: str) -> None:
    d = _diagnosis(effect)
    param, truth = HIDDEN[effect]
    # The comparison's own χ²/dof (no discrepancy floor) goes from ≥ 10 to ≤ 2.
    assert d.baseline.chi2_dof >= 10, d.summary()
    assert d.best is not None and d.best.effect == effect, d.summary()
    assert d.best.comparison is not None and d.best.comparison.chi2_dof <= 2, d.summary()
    assert d.rank_of(effect) == 1
    assert abs(d.best.value / truth - 1) < 0.25, d.summary()
    assert math.isfinite(d.best.error) and 0 < d.best.error < d.best.value, d.summary()
    assert d.best.chi2_dof <= 2, d.summary()
    assert d.best.delta_bic >= d.threshold
    assert effect in d.verdict
    assert [c.effect for c in d.claimed] == [effect] and d.claimed[0].value == d.best.value and not d.fits
    assert d.fitted_model.get(f"{effect}.{param}") == pytest.approx(d.best.value)
    # The claim passed the robustness stage: above the score's jitter bar, clear of its null,
    # carried by no single filling; and its (tempered) error covers the truth within 3 σ.
    r = d.best.robustness
    assert r is not None and r.passes and r in d.robustness, d.summary()
    assert d.best.delta_bic >= r.bar and len(r.without) == len(FILLINGS), r.describe()
    assert abs(d.best.value - truth) < 3 * d.best.error, (d.best.value, d.best.error, r.describe())
    assert d.to_dict()["robustness"][0]["effect"] == r.effect


def test_null_case_claims_nothing() -> None:
    d = _diagnosis("none")
    assert d.best is None, d.summary()
    assert d.fits and d.claimed == [], d.summary()
    assert d.verdict.startswith("the model fits"), d.verdict
    assert d.unexplained["chi2_dof"] < 2


def test_out_of_catalog_effect_is_not_explained_and_regression_finds_it() -> None:
    d = _diagnosis("saddle")
    # The plain χ²/dof: with the estimated discrepancy in, χ²/dof is near 1 by construction,
    # and the failure shows as scales beyond the plausible (not fits).
    assert d.baseline.chi2_dof > 2, d.summary()
    assert d.best is None and d.claimed == [] and not d.fits, d.summary()
    assert d.outside_catalog and "outside the catalog" in d.verdict
    assert d.unexplained["excess"] > 0
    # The trajectory regression recovers the term's form and coefficient.
    traj = synthetic.trajectory(
        hidden=lambda m: m.with_expression("saddle", **SADDLE), n_balls=8, revolutions=2, warmup=1
    )
    reg = pmill_rs.trajectory.regress(traj, pmill_rs.Model.paper(n_balls=8))
    assert set(reg.terms["ax"]) == {"y"} and set(reg.terms["ay"]) == {"x"}, reg.summary()
    assert reg.terms["ax"]["y"][0] == pytest.approx(-SADDLE["k"], rel=0.02)
    assert reg.terms["ay"]["x"][0] == pytest.approx(-SADDLE["k"], rel=0.02)
    # Adding it as an expression effect makes the error fall.
    fixed = reg.add_to(pmill_rs.Model.paper())
    c = pmill_rs.compare(
        fixed, d.measurements, revolutions=RUN["revolutions"], warmup=RUN["warmup"], progress=False
    )
    assert c.chi2 < 0.3 * d.baseline.chi2


def test_ranking_signatures_and_report(tmp_path) -> None:
    d = _diagnosis("wall_damping")
    r = d.ranking
    assert r["rank"].to_list() == list(range(1, len(d.candidates) + 1))
    assert r["effect"][0] == "wall_damping"
    assert {"linear_value", "delta_chi2", "delta_aic", "delta_bic", "fixes", "worsens"} <= set(r.columns)
    c = d.candidate("wall_damping")
    assert c.signature.shape == (d.n,) and math.isfinite(c.linear_value)
    assert "restitution" in d.fixes_worsens(c)[0]
    h = d.history().filter(pl.col("observable") == "overall")
    assert h.height == 3 and h["chi2_dof"][2] < h["chi2_dof"][0] / 5
    p = d.report(tmp_path)
    text = p.read_text()
    assert "Verdict" in text and "wall_damping" in text
    for f in ("signatures.png", "fits.png", "error_history.png"):
        assert (tmp_path / "figures" / f).stat().st_size > 1000
    assert (tmp_path / "recalibrated" / "report.md").exists()
    # The profile's log axes label their decades only (minor labels overlap on a short axis).
    fig = plot_fits(d)
    ax = fig.axes[[c.effect for c in d.ordered() if c.refined].index("wall_damping")]
    assert ax.get_xscale() == "log"
    assert isinstance(ax.xaxis.get_minor_formatter(), NullFormatter)
    assert "wall_damping" in str(d)
    # Each claim in one plain sentence: what, how much (with the unit), how sure, what would
    # change it; no share of an "excess" misfit in what the user reads.
    sentence = next(line for line in text.splitlines() if line.startswith("- wall_damping is missing: "))
    assert "N s m^-3 (ΔBIC " in sentence and ", P = " in sentence, sentence
    assert "would overturn it" in sentence or "more mill conditions" in sentence, sentence
    assert sentence[2:] in str(d)  # the summary says the same
    for shown in (text, str(d)):
        assert "excess" not in shown and "% of the" not in shown


def test_report_says_when_no_drop_test_separates_the_runner_up(tmp_path) -> None:
    # Two sets that differ only in a body force (a drag against a floor friction) predict
    # the same drop tests: the report's section says that none separates them, rather than
    # offering a 0 σ difference as the measurement to make.
    import dataclasses

    m = pmill_rs.Model.paper()
    empty = pl.DataFrame({"observable": [], "sigma": []}, schema={"observable": pl.Utf8, "sigma": pl.Float64})
    same = diagnosis._separating_tests(
        m, empty, {"viscous_drag.coefficient": 0.15}, {"floor_friction.friction": 0.2}
    )
    assert float(same["z"].max()) < 1e-6
    d = dataclasses.replace(_diagnosis("wall_damping"), separating=same)
    text = d.report(tmp_path / "same").read_text()
    assert "None of them separates the two by 3 σ" in text
    apart = diagnosis._separating_tests(
        m, empty, {"normal_damping": 1.28e9}, {"wall_damping.normal_damping": 1.3e9}
    )
    text = dataclasses.replace(d, separating=apart).report(tmp_path / "apart").read_text()
    assert "What would tell the runner-up apart" in text and "None of them separates" not in text


def test_bad_arguments() -> None:
    meas = synthetic.measurement_set(n_balls=(), impact_speeds=(2.0,), surfaces=("wall",))
    with pytest.raises(pmill_rs.InvalidParameterError):
        pmill_rs.diagnose("not a model", meas)
    with pytest.raises(pmill_rs.InvalidParameterError):
        pmill_rs.diagnose(pmill_rs.Model.paper(), meas, floor=-1)
    with pytest.raises(pmill_rs.InvalidParameterError, match="floors"):
        pmill_rs.diagnose(pmill_rs.Model.paper(), meas, floors={"slip": (0.0, 0.1)})
    with pytest.raises(pmill_rs.InvalidParameterError, match="slip_factor"):
        pmill_rs.diagnose(pmill_rs.Model.paper(), meas, floors={"slip_factor": (0.0, -0.1)})
    with pytest.raises(pmill_rs.InvalidParameterError):
        pmill_rs.diagnose(pmill_rs.Model.paper().with_effect("hertz"), meas, candidates=["hertz"])


def test_drop_only_diagnosis_is_fast_and_exact() -> None:
    meas = synthetic.measurements(
        hidden={"wall_damping": {"normal_damping": 2e9}}, n_balls=(), noise=0.02, seed=3
    )
    d = pmill_rs.diagnose(pmill_rs.Model.paper(), meas, progress=False)
    assert d.best is not None and d.best.effect == "wall_damping"
    assert d.best.value == pytest.approx(2e9, rel=0.1)


def test_trend_error_sees_the_curvature_through_chaotic_jitter() -> None:
    """χ² = 20 + ((u − 0.5)/0.05)² with a jitter of ±3 (as chaotic mill observables give):
    a parabola through the densely sampled minimum alone would fit the jitter; the widened
    window recovers the true Δχ² = 1 half-width, 0.05, within the vertex's own scatter."""
    from pmill_rs._fitting import points_trend_error

    rng = np.random.default_rng(7)
    us = np.concatenate([np.linspace(0, 1, 6), np.linspace(0.47, 0.53, 9), [0.6, 0.7, 0.8]])

    class Pt:
        def __init__(self, chi2: float) -> None:
            self.chi2 = chi2

    pts = {float(u): Pt(20 + ((u - 0.5) / 0.05) ** 2 + rng.normal(0, 3)) for u in us}
    err = points_trend_error(pts, lambda p: p.chi2)
    assert err is not None and 0.04 <= err < 0.08
    # Deterministic χ² (drop tests only): the plain Δχ² = 1 half-width.
    exact = {float(u): Pt(5 + ((u - 0.3) / 0.02) ** 2) for u in us}
    assert points_trend_error(exact, lambda p: p.chi2) == pytest.approx(0.02, rel=1e-6)
    # No convex trend: no error claimed.
    assert points_trend_error({float(u): Pt(10 - u) for u in us}, lambda p: p.chi2) is None


def test_definition_floors_widen_only_their_observables() -> None:
    """σ_eff = (σ² + (f·pred)² + a²)^½ with the observable's own (f, a): the slip factor gets
    its absolute 0.1, impacts per revolution 5 %, every other observable the 2 % floor."""
    from types import SimpleNamespace

    t = pl.DataFrame(
        {
            "observable": ["slip_factor", "impacts_per_rev", "power_total"],
            "prediction": [0.5, 400.0, 6.0],
            "combined_sigma": [0.01, 4.0, 0.06],
            "residual": [0.05, 10.0, 0.3],
            "used": [True, True, True],
        }
    )
    out = diagnosis.chi2_table(SimpleNamespace(table=t), 0.02)  # type: ignore[arg-type]
    s = out["sigma_eff"].to_list()
    assert s[0] == pytest.approx(math.hypot(0.01, 0.1))
    assert s[1] == pytest.approx(math.hypot(4.0, 0.05 * 400.0))
    assert s[2] == pytest.approx(math.hypot(0.06, 0.02 * 6.0))
    plain = diagnosis.chi2_table(SimpleNamespace(table=t), 0.0, {})  # type: ignore[arg-type]
    assert plain["z_eff"].to_list() == pytest.approx([5.0, 2.5, 5.0])


def test_an_effect_beyond_its_search_range_is_fitted_on_a_wider_one() -> None:
    """Rolling resistance 0.3 lies beyond the catalog's range [0, 0.2]: the first fit runs to
    the edge (0.185 ± 0.048, its error past the end), so the range is widened to [0, 0.4]
    (0.357 ± 0.078, its error past the end again) and then to the catalog's bound, [0, 0.5],
    and the refit finds the value beyond the old range, with its error covering the truth."""
    meas = _data({"rolling_resistance": {"coefficient": 0.3}}, seed=41)
    d = pmill_rs.diagnose(pmill_rs.Model.paper(), meas, candidates=["rolling_resistance"], **RUN)
    c = d.candidates[0]
    assert c.spec.upper in (pytest.approx(0.4), pytest.approx(0.5)), d.summary()
    assert "widened from [0, 0.2]" in c.note, d.summary()
    assert 0.2 < c.value <= 0.4 and abs(c.value - 0.3) < 2 * c.error, (c.value, c.error)
    # The evaluations of the first fit are kept: points at and below the old edge.
    assert min(x for x, _ in c.fit_points) == 0.0 and any(0.15 < x < 0.2 for x, _ in c.fit_points)
    assert [x.effect for x in d.claimed] == ["rolling_resistance"], d.summary()


def test_the_default_diagnosis_names_both_effects_of_a_pair() -> None:
    """Without ``select`` a second round looks for a second effect on top of the first (the
    fourth held-out matrix named 0 of 10 pairs with one round). The small pair case (a wall
    dashpot and a wall friction hidden in three fillings, :mod:`small_pair`): both are
    claimed near their values, the set is the most probable; ``max_effects=1`` claims the
    dashpot alone and says that a scale is still beyond a plausible discrepancy."""
    meas = small_pair.measurements()
    settings = small_pair.SETTINGS
    d = pmill_rs.diagnose(pmill_rs.Model.paper(), meas, **settings)
    got = {c.effect: c for c in d.claimed}
    assert list(got) == ["wall_damping", "wall_friction"], d.verdict
    assert (
        abs(got["wall_damping"].value / 1.6e9 - 1) < 0.1 and abs(got["wall_friction"].value / 0.3 - 1) < 0.25
    )
    assert len(d.rounds) == 2 and d.joint is not None, d.verdict  # the joint refit ran
    assert set(d.probabilities["members"][0].to_list()) == set(got), d.probabilities
    assert "; missing effect: wall_friction with wall_friction.friction = " in d.verdict
    one = pmill_rs.diagnose(pmill_rs.Model.paper(), meas, max_effects=1, **settings)
    assert [c.effect for c in one.claimed] == ["wall_damping"] and len(one.rounds) == 1, one.verdict
    assert "still beyond a plausible discrepancy" in one.verdict
