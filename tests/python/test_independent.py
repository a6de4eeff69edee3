"""Diagnosis on data another implementation of the same model made (the stand-in for a real
mill): counting rules as part of the observation, ensembles of starts for multistable
fillings, and the model discrepancy estimated from the data.

The independent development sets live in ``../shared/data/independent`` beside the
repository; tests that need them skip when that folder is absent. The held-out measure
of the same methods is ``python benches/diagnose_bench.py --matrix``."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import polars as pl
import pytest

import pmill_rs
from pmill_rs import diagnosis, discrepancy, measurements
from pmill_rs.errors import InvalidParameterError

INDEPENDENT = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "independent"
needs_data = pytest.mark.skipif(
    not (INDEPENDENT / "D0.csv").exists(),
    reason="the independent development data (../shared/data/independent) is not beside this checkout",
)


def _stated(name: str) -> pl.DataFrame:
    """An independent set with the counting rule its README states for the slip factor."""
    t = pl.read_csv(INDEPENDENT / f"{name}.csv", infer_schema=False)
    return t.with_columns(
        pl.when(pl.col("observable") == "slip_factor")
        .then(pl.lit("radial"))
        .otherwise(None)
        .alias("counting_rule")
    )


# ------------------------------------------------------------------ counting rules


def test_counting_rule_is_read_and_checked() -> None:
    t = pl.DataFrame(
        {
            "observable": ["slip_factor", "departure_angle", "power_input"],
            "n_balls": [8, 8, 8],
            "value": [0.5, 40.0, 5.0],
            "sigma": [0.02, 2.0, 0.1],
            "unit": ["-", "deg", "W"],
            "counting_rule": ["radial", "flight", None],
        }
    )
    m = measurements.load(t)
    assert m["counting_rule"].to_list() == ["radial", "flight", None]
    with pytest.raises(InvalidParameterError) as e:
        measurements.load(t.with_columns(pl.Series("counting_rule", ["sideways", None, None])))
    assert e.value.field == "counting_rule" and "radial" in str(e.value)
    # A rule on an observable that counts nothing by departures.
    with pytest.raises(InvalidParameterError) as e:
        measurements.load(t.with_columns(pl.Series("counting_rule", [None, None, "radial"])))
    assert (
        e.value.field == "counting_rule"
        and "power_input" in str(e.value)
        and "no counting rule" in str(e.value)
    )


def test_model_departure_rule_fields_and_errors() -> None:
    m = pmill_rs.Model.paper()
    assert m.departure_rule == "flight" and m.departure_depth == pytest.approx(m.ball_radius) and m.start == 0
    r = m.replace(departure_rule="radial", departure_rearm_angle=0.0)
    assert r.departure_rule == "radial" and r != m and hash(r) != hash(m)
    with pytest.raises(InvalidParameterError) as e:
        m.replace(departure_rule="sideways")
    assert "flight" in str(e.value) and "radial" in str(e.value)
    with pytest.raises(InvalidParameterError) as e:
        m.replace(departure_depth=0.03)
    assert e.value.field == "departure_depth"
    with pytest.raises(InvalidParameterError):
        m.replace(start=-1)


def test_radial_rule_counts_more_departures_than_the_flight_rule() -> None:
    """The radial rule without re-arm counts rebounds at the toe, which the flight rule's
    quarter-turn re-arm does not: the same run, a lower slip factor (MODEL.md: the rule is
    the implementation's choice; the independent code reports f_s about 0.3 lower)."""
    base = pmill_rs.Model.paper(n_balls=9).replace(rpm=250.0)
    flight = pmill_rs.simulate(base, revolutions=6, warmup=3, progress=False).summary
    radial = pmill_rs.simulate(
        base.replace(**measurements.COUNTING_RULES["radial"]), revolutions=6, warmup=3, progress=False
    ).summary
    # The dynamics are the same run: only the observers differ.
    assert radial.power_input == flight.power_input and radial.impacts_per_rev == flight.impacts_per_rev
    assert radial.slip_factor < flight.slip_factor - 0.15


@needs_data
def test_stated_rule_brings_the_slip_factor_of_independent_data_in() -> None:
    meas = (
        _stated("D0")
        .filter(pl.col("observable") == "slip_factor")
        .filter(pl.col("n_balls").cast(pl.Int64) >= 7)
    )
    flight = pmill_rs.compare(
        pmill_rs.Model.paper(), meas.drop("counting_rule"), revolutions=10, progress=False
    )
    radial = pmill_rs.compare(pmill_rs.Model.paper(), meas, revolutions=10, progress=False)
    assert flight.chi2_dof > 20
    assert np.max(np.abs(radial.table["residual"].to_numpy())) < 0.08, radial.table


# ------------------------------------------------------------------ ensembles


def test_starts_differ_and_are_reproducible() -> None:
    m = pmill_rs.Model.paper(n_balls=6)
    s0 = pmill_rs.Simulation(m)
    s1a, s1b = pmill_rs.Simulation(m.replace(start=1)), pmill_rs.Simulation(m.replace(start=1))
    for s in (s0, s1a, s1b):
        s.run(20_000)
    assert s1a.checkpoint() == s1b.checkpoint()
    assert s0.kinetic_energy() != s1a.kinetic_energy()
    # Start 0 is the paper's lattice at rest.
    assert (
        pmill_rs.Simulation(m).kinetic_energy() == 0.0
        and pmill_rs.Simulation(m.replace(start=3)).kinetic_energy() > 0.0
    )


def test_five_balls_at_250_rpm_are_multistable_and_scored_as_a_mixture() -> None:
    """N = 5 at 250 rpm rolls from some starts and tumbles from others (the independent
    code's D0 rolls part of the time); N = 9 tumbles from every start."""
    meas = pl.DataFrame(
        {
            "observable": ["power_input", "impacts_per_rev", "power_input"],
            "n_balls": [5, 5, 9],
            "rpm": [250.0, 250.0, 250.0],
            "value": [1.97, 70.1, 3.55],
            "sigma": [0.06, 3.3, 0.1],
            "unit": ["W", "1/rev", "W"],
        }
    )
    infos = diagnosis.probe_multistable(pmill_rs.Model.paper(), meas, starts=6, revolutions=4, progress=False)
    by = {k[0]: e for k, e in infos.items()}
    assert by[5].multistable, by[5].describe()
    assert not by[9].multistable, by[9].describe()
    fr = [w for w, _, _ in by[5].regimes]
    assert abs(sum(fr) - 1) < 1e-12 and min(fr) > 0
    one = pmill_rs.compare(pmill_rs.Model.paper(), meas, revolutions=8, progress=False)
    ens = pmill_rs.compare(
        pmill_rs.Model.paper(), meas, revolutions=8, progress=False, ensemble={(5, 250.0, 0.5): 6}
    )
    z1 = one.table.filter(pl.col("n_balls") == 5)["z"].abs().max()
    ze = ens.table.filter(pl.col("n_balls") == 5)["z"].abs().max()
    # From one (tumbling) start the rolling-part-of-the-time measurement is a many-σ miss;
    # from the ensemble it is one realisation of the mixture.
    assert z1 > 5 and ze < 3, (z1, ze)
    # N = 9 keeps its single-start prediction.
    assert (
        ens.table.filter(pl.col("n_balls") == 9)["prediction"].to_list()
        == one.table.filter(pl.col("n_balls") == 9)["prediction"].to_list()
    )


def test_ensemble_arguments_are_checked() -> None:
    meas = pl.DataFrame(
        {"observable": ["power_input"], "n_balls": [8], "value": [5.0], "sigma": [0.1], "unit": ["W"]}
    )
    for bad in (0, -2, True, "many"):
        with pytest.raises(InvalidParameterError) as e:
            pmill_rs.compare(pmill_rs.Model.paper(), meas, revolutions=2, ensemble=bad, progress=False)
        assert e.value.field == "ensemble"
    with pytest.raises(InvalidParameterError) as e:
        pmill_rs.compare(
            pmill_rs.Model.paper(), meas, revolutions=2, ensemble={(8, 300.0, 0.5): 0}, progress=False
        )
    assert "ensemble" in e.value.field
    for bad in (0, "x"):
        with pytest.raises(InvalidParameterError):
            pmill_rs.diagnose(pmill_rs.Model.paper(), meas, ensemble=bad, progress=False)
    with pytest.raises(InvalidParameterError) as e:
        pmill_rs.diagnose(pmill_rs.Model.paper(), meas, ensemble_size=0, progress=False)
    assert e.value.field == "ensemble_size"
    with pytest.raises(InvalidParameterError) as e:
        pmill_rs.diagnose(pmill_rs.Model.paper(), meas, discrepancy="guessed", progress=False)
    assert e.value.field == "discrepancy"


# ------------------------------------------------------------------ discrepancy


def _table(obs, y, p, sm, sp=None, rule=None):
    n = len(y)
    return pl.DataFrame(
        {
            "row": list(range(n)),
            "observable": obs,
            "value": y,
            "sigma": sm,
            "prediction": p,
            "prediction_sigma": sp or [0.0] * n,
            "used": [True] * n,
            "counting_rule": rule or [None] * n,
        },
        schema_overrides={"counting_rule": pl.Utf8},
    )


def test_discrepancy_scale_is_estimated_from_the_scatter() -> None:
    """Rows scattered by 5 % around the predictions (measurement σ 1 %): the fitted scale
    comes out near 5 %; exact rows pull it below the prior centre; both are finite and the
    score rises with the scatter."""
    rng = np.random.default_rng(3)
    p = np.linspace(2.0, 10.0, 40)
    y = p * (1 + 0.05 * rng.standard_normal(p.size))
    t = _table(["power_input"] * p.size, y.tolist(), p.tolist(), (0.01 * p).tolist())
    f = discrepancy.fit(t, list(range(p.size)))
    assert 0.035 < f.tau["power_input"] < 0.07, f.tau
    exact = discrepancy.fit(
        _table(["power_input"] * p.size, p.tolist(), p.tolist(), (0.01 * p).tolist()), list(range(p.size))
    )
    assert exact.tau["power_input"] < discrepancy.DISCREPANCY_PRIOR["power_input"][1]
    assert exact.score < f.score
    assert not f.implausible(5.0) and f.implausible(1.5)


def test_an_unstated_counting_rule_widens_the_slip_factor_prior() -> None:
    assert (
        discrepancy.prior_for("slip_factor", rule_stated=False)[1]
        > discrepancy.prior_for("slip_factor", rule_stated=True)[1]
    )
    assert discrepancy.prior_for("power_input", rule_stated=False) == discrepancy.prior_for(
        "power_input", rule_stated=True
    )


def test_a_patterned_misfit_is_not_absorbed_by_the_discrepancy() -> None:
    """An offset of 20 % (an effect) needs a discrepancy scale beyond the plausible."""
    p = np.linspace(2.0, 10.0, 12)
    f = discrepancy.fit(
        _table(["power_input"] * p.size, (1.2 * p).tolist(), p.tolist(), (0.02 * p).tolist()),
        list(range(p.size)),
    )
    assert "power_input" in f.implausible(5.0)


def test_a_row_in_another_regime_does_not_inflate_the_scale() -> None:
    """Eleven rows within 2 % and one at a quarter of its prediction (a charge that rolls
    where the model cascades). Without the regime component the one row drags the fitted
    scale far past the plausible; with ε = 0.05 the scale stays that of the eleven, the row
    gets nearly all of the other regime's share, and the rest none of it. Moving that row
    further off changes the score by little more than its broad component's r²/v_o."""
    p = np.linspace(2.0, 10.0, 12)
    y = p * (1 + 0.02 * np.where(np.arange(12) % 2 == 0, 1.0, -1.0))
    y[5] = 0.25 * p[5]
    t = _table(["impacts_per_rev"] * 12, y.tolist(), p.tolist(), (0.005 * p).tolist())
    rows = list(range(12))
    plain = discrepancy.fit(t, rows)
    mixed = discrepancy.fit(t, rows, regime=0.05)
    assert plain.tau["impacts_per_rev"] > 0.1, plain.tau
    assert mixed.tau["impacts_per_rev"] < 0.03, mixed.tau
    share = mixed.table["regime_share"].to_list()
    assert share[5] > 0.99 and max(share[:5] + share[6:]) < 0.01, share
    assert plain.table["regime_share"].to_list() == [0.0] * 12
    y2 = y.copy()
    y2[5] = 0.05 * p[5]
    further = discrepancy.fit(
        _table(["impacts_per_rev"] * 12, y2.tolist(), p.tolist(), (0.005 * p).tolist()), rows, regime=0.05
    )
    vo = (0.005 * p[5]) ** 2 + (discrepancy.REGIME_MULTIPLE * 0.02 * p[5]) ** 2
    expect = ((y2[5] - p[5]) ** 2 - (y[5] - p[5]) ** 2) / vo
    assert further.score - mixed.score == pytest.approx(expect, rel=1e-3)


def test_the_regime_mixture_in_closed_form_and_off_for_a_patterned_misfit() -> None:
    """The mixed term is −2 ln[(1 − ε) e^(−a/2) + ε e^(−b/2)]; an offset of 20 % in every
    row (an effect, not a regime) is still carried by an implausible scale, not by the
    other regime; drop tests never get the other regime."""
    a, b, eps = np.array([[3.0, 40.0]]), np.array([9.0, 12.0]), 0.05
    got = discrepancy._with_regime(a, b, eps)[0]
    want = [-2 * math.log((1 - eps) * math.exp(-x / 2) + eps * math.exp(-y / 2)) for x, y in zip(a[0], b)]
    assert got.tolist() == pytest.approx(want, rel=1e-14)
    p = np.linspace(2.0, 10.0, 12)
    t = _table(["power_input"] * 12, (1.2 * p).tolist(), p.tolist(), (0.02 * p).tolist())
    f = discrepancy.fit(t, list(range(12)), regime=0.05)
    assert "power_input" in f.implausible(5.0)
    assert max(f.table["regime_share"].to_list()) < 0.5
    d = _table(["restitution"] * 3, [0.3, 0.31, 0.9], [0.3, 0.3, 0.3], [0.003] * 3)
    assert discrepancy.fit(d, [0, 1, 2], regime=0.05).table["regime_share"].to_list() == [0.0] * 3


def test_bad_regime_probability_names_the_field() -> None:
    from pmill_rs.diagnosis.settings import DiagnoseSettings

    assert DiagnoseSettings().regime == discrepancy.REGIME_PRIOR
    assert DiagnoseSettings(regime=0.05).disc.regime == 0.05  # what the scores receive
    for bad in (0.5, -0.1, True, "0.05", math.nan):
        with pytest.raises(InvalidParameterError, match="regime"):
            DiagnoseSettings(regime=bad)


def test_bad_discrepancy_prior() -> None:
    with pytest.raises(InvalidParameterError):
        discrepancy.check_prior({"slip": ("absolute", 0.1)})
    with pytest.raises(InvalidParameterError):
        discrepancy.check_prior({"slip_factor": ("sideways", 0.1)})
    with pytest.raises(InvalidParameterError):
        discrepancy.check_prior({"slip_factor": ("absolute", -0.1)})


# ------------------------------------------------------------------ the independent sets


@needs_data
@pytest.mark.slow
def test_independent_null_set_fits() -> None:
    d = pmill_rs.diagnose(pmill_rs.Model.paper(), _stated("D0"), progress=False)
    assert d.fits and d.claimed == [], d.summary()


@needs_data
@pytest.mark.slow
def test_independent_wall_damping_set_is_claimed() -> None:
    d = pmill_rs.diagnose(pmill_rs.Model.paper(), _stated("D1"), progress=False)
    assert len(d.claimed) == 1 and d.claimed[0].effect == "wall_damping", d.summary()
    assert abs(d.claimed[0].value / 1.3e9 - 1) < 0.15, d.summary()
    assert not d.fits


def test_the_error_is_read_from_the_inliers_plain_score_with_the_mixture() -> None:
    """With the regime mixture on, a value's error comes from the score of the rows the fit
    puts in the model's regime, without the mixture (``scoring.inlier_scores``). Twelve rows
    whose predictions scale with a parameter u; one is at a quarter of its prediction at
    every u (another regime). At each u that score is exactly the plain score of the other
    eleven, with the set fixed at the best evaluation. It is not the twelve's plain score,
    whose scale the other-regime row inflates, nor the mixed score. With the mixture off
    there is no such score: the search's own gives the error."""
    from types import SimpleNamespace

    from pmill_rs._fitting import points_trend_error
    from pmill_rs.diagnosis.scoring import _DiscSettings, inlier_scores

    p0 = np.linspace(2.0, 10.0, 12)
    y = p0 * (1 + 0.01 * np.where(np.arange(12) % 2 == 0, 1.0, -1.0))
    y[5] = 0.25 * p0[5]
    rows = list(range(12))
    prior = discrepancy.DISCREPANCY_PRIOR

    def evaluation(u: float) -> SimpleNamespace:
        p = p0 * (1 + 0.6 * (u - 0.5))
        t = _table(["impacts_per_rev"] * 12, y.tolist(), p.tolist(), (0.005 * p0).tolist())
        f = discrepancy.fit(t, rows, prior=prior, regime=0.05)
        return SimpleNamespace(comp=SimpleNamespace(table=t), table=f.table, fit=f, chi2=f.score)

    us = [round(0.5 + 0.05 * k, 10) for k in range(-8, 9)]
    mixed = {u: evaluation(u) for u in us}
    on = _DiscSettings(True, 1.0, prior, 5.0, regime=0.05)
    off = _DiscSettings(True, 1.0, prior, 5.0, regime=0.0)
    assert inlier_scores(mixed, mixed[0.5], np.array(rows), off) is None
    got = inlier_scores(mixed, mixed[0.5], np.array(rows), on)
    assert got is not None and sorted(got) == us
    eleven = [r for r in rows if r != 5]
    for u in us:
        t = mixed[u].comp.table
        assert got[u] == discrepancy.fit(t, eleven, prior=prior).score
        assert got[u] != discrepancy.fit(t, rows, prior=prior).score
        assert got[u] != mixed[u].chi2
    # The inliers' profile has its minimum at the fit and a finite, convex trend.
    assert min(got, key=got.get) == 0.5
    err = points_trend_error(got, float)
    assert err is not None and 0 < err < 0.5
