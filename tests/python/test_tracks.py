"""Camera tracks as measurements: weak-form regression, kinematics and counting rules on
tracks (``pmill_rs.tracks``). Seeds here (7, 8, 9) are not the benchmark's (11, 22, ...)."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import polars as pl
import pytest

import pmill_rs
from pmill_rs import _core, synthetic, tracks

D0_TRACKS = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "independent" / "D0_traj.parquet"


def three_fillings(hidden=None, noise=20e-6, seed=7, spin=True, **fields) -> pl.DataFrame:
    """0.2 s at 10 kHz of N = 5, 8 and 11 balls (48 000 rows), as a camera gives them."""
    parts = []
    for n in (5, 8, 11):
        m = pmill_rs.Model.paper(n_balls=n).replace(**fields) if fields else pmill_rs.Model.paper(n_balls=n)
        t = synthetic.trajectory(
            m,
            hidden,
            revolutions=0.2 / m.revolution_period,
            warmup=3,
            position_noise=noise,
            seed=seed * 100 + n,
            spin=spin,
        )
        parts.append(t.with_columns(pl.lit(n).alias("n_balls")))
    return pl.concat(parts)


def force(fx: str, fy: str, c: float):
    return lambda m: m.with_expression("hidden", fx=fx, fy=fy, c=c)


# The same tracks and fits serve several tests (both are deterministic: fixed seeds, and
# the regression's bags from its own ``seed``): each is made once per session.
@functools.cache
def forced_tracks(fx: str, fy: str, c: float) -> pl.DataFrame:
    """:func:`three_fillings` with the missing force (fx, fy, c), 20 µm noise, seed 9."""
    return three_fillings(force(fx, fy, c), seed=9)


@functools.cache
def forced_fit(fx: str, fy: str, c: float, model: pmill_rs.Model) -> tracks.TrackRegression:
    return tracks.regress(forced_tracks(fx, fy, c), model)


@functools.cache
def ratio_tracks(ratio: float) -> pl.DataFrame:
    """:func:`three_fillings` of a mill with the speed ratio ``ratio``, seed 7."""
    return three_fillings(None, seed=7, speed_ratio=ratio)


@pytest.fixture(scope="module")
def model() -> pmill_rs.Model:
    return pmill_rs.Model.paper()


@pytest.fixture(scope="module")
def null_tracks() -> pl.DataFrame:
    return three_fillings(None, seed=8)


@pytest.fixture(scope="module")
def null_fit(model, null_tracks) -> tracks.TrackRegression:
    return tracks.regress(null_tracks, model)


def test_weak_form_is_exact_on_a_noise_free_free_flight(model) -> None:
    # No noise, no missing force: every row's left-hand side is the quadrature error of
    # the weak form alone (the pseudo-forces enter exactly by parts).
    rows = tracks.weak_rows(three_fillings(None, noise=0.0, spin=False), model)
    assert rows.n_windows > 300
    assert np.sqrt(np.mean(rows.lhs**2)) < 0.02, "m/s², against a centrifugal RMS of ~90"
    assert rows.model_scale == pytest.approx(92, rel=0.1)


def test_pointwise_residual_is_noise_bound_where_the_weak_one_is_not(model, null_tracks, null_fit) -> None:
    weak = null_fit
    point = tracks.pointwise_baseline(null_tracks, model)
    assert point.rms_before > 100 * weak.rms_before
    assert weak.rms_before < 3.0


def test_no_term_on_null_tracks(model, null_fit) -> None:
    fit = null_fit
    assert not fit.found, fit.summary()
    assert fit.table["inclusion"].max() < 0.5
    assert fit.add_to(model) is model


@pytest.mark.skipif(not D0_TRACKS.exists(), reason="independent development data not present")
def test_no_term_on_the_independent_tracks(model) -> None:
    t = pl.read_parquet(D0_TRACKS)  # N = 6 and 10 at 250 rpm: the condition columns pick the models
    fit = tracks.regress(t, model)
    assert not fit.found, fit.summary()
    assert fit.table["inclusion"].max() < 0.5


@pytest.mark.parametrize(
    ("fx", "fy", "c", "term", "sign"),
    [
        ("-c*mass*ux", "-c*mass*uy", 3.0, "u", -1.0),  # linear drag relative to the vial air
        ("-c*mass*sqrt(ux^2+uy^2)*ux", "-c*mass*sqrt(ux^2+uy^2)*uy", 1.5, "|u|u", -1.0),  # quadratic drag
        ("-c*mass*spin*uy", "c*mass*spin*ux", 0.03, "spin*z×u", 1.0),  # Magnus-like
        ("-c*mass*y", "-c*mass*x", 300.0, "saddle", -1.0),  # position-dependent
    ],
)
def test_finds_the_missing_force_through_20um_noise(model, fx, fy, c, term, sign) -> None:
    fit = forced_fit(fx, fy, c, model)
    assert set(fit.terms) == {term}, fit.summary()
    value, err = fit.terms[term]
    assert value == pytest.approx(sign * c, rel=0.10), fit.summary()
    assert 0 < err < 0.1 * c
    assert fit.inclusion(term) >= 0.9
    assert fit.rms_after < fit.rms_before


def test_quadratic_drag_through_50um_noise(model) -> None:
    tr = three_fillings(
        force("-c*mass*sqrt(ux^2+uy^2)*ux", "-c*mass*sqrt(ux^2+uy^2)*uy", 1.5), noise=50e-6, seed=9
    )
    fit = tracks.regress(tr, model)
    assert set(fit.terms) == {"|u|u"}, fit.summary()
    assert fit.terms["|u|u"][0] == pytest.approx(-1.5, rel=0.25)


def test_the_found_law_added_in_one_call_leaves_nothing_to_find(model) -> None:
    tr = forced_tracks("-c*mass*ux", "-c*mass*uy", 3.0)
    fit = forced_fit("-c*mass*ux", "-c*mass*uy", 3.0, model)
    better = fit.add_to(model)
    assert "found" in better.expressions
    again = tracks.regress(tr, better)
    assert not again.found, again.summary()
    # The error falls on the tracks: the residual against the new model is the noise.
    assert again.rms_before == pytest.approx(fit.rms_after, rel=0.05)
    assert again.rms_before < 0.6 * fit.rms_before


def test_spin_terms_need_a_spin_column(model) -> None:
    tr = three_fillings(None, seed=8, spin=False)
    fit = tracks.regress(tr, model)
    assert "spin*z×u" not in fit.table["term"].to_list()
    k = tracks.kinematics(tr, model)
    assert k.speed_ratio is None and k.wall_speed is None
    assert "needs a spin column" in k.summary()


@pytest.mark.parametrize("ratio", [-1.30, -1.22])
def test_speed_ratio_read_from_the_tracks(model, ratio) -> None:
    tr = ratio_tracks(ratio)
    kin = tracks.kinematics(tr, model)  # the model still has the nominal -1.25
    assert kin.model_speed_ratio == -1.25
    k, dk = kin.speed_ratio
    assert k == pytest.approx(ratio, rel=0.005), kin.summary()
    # The error holds the estimator's systematic 0.25 % of the wall speed (0.0056 in k).
    assert dk < 0.008
    assert abs(k - ratio) < 2 * dk
    om, dom = kin.arm_speed
    assert om == pytest.approx(model.arm_speed, rel=0.002)
    assert kin.slip_speed is not None and kin.slip_speed.height > 1000


def test_the_weak_form_reads_the_engines_frame_terms() -> None:
    # The estimator integrates the frame map by parts; the map must be the engine's own
    # free-flight acceleration (here with the mill at 0.9 of its speed), at any state.
    m = pmill_rs.Model.paper().with_effect("mill_speed_factor", factor=0.9)
    a0, jr, jv = (np.asarray(a) for a in _core.frame_map(m))
    rng = np.random.default_rng(3)
    r, v = rng.normal(0, 0.02, (50, 2)), rng.normal(0, 1.5, (50, 2))
    ax, ay = pmill_rs.trajectory.model_acceleration(m, r[:, 0], r[:, 1], v[:, 0], v[:, 1], np.full(50, 10.0))
    mapped = a0 + r @ jr.T + v @ jv.T
    assert np.abs(mapped - np.column_stack([ax, ay])).max() < 1e-9 * np.abs(mapped).max()
    w = 0.9 * m.arm_speed
    assert jr[0][0] == pytest.approx(w * w) and jv[0][1] == pytest.approx(2 * w)


def test_arm_speed_of_a_mill_running_slow(model) -> None:
    # Tracks of a mill at 0.95 of its nominal speed, read against the nominal model: the
    # centrifugal part scales as Ω², the Coriolis part as Ω, and the fit finds 0.95 Ω₀.
    tr = three_fillings(lambda m: m.with_effect("mill_speed_factor", factor=0.95), seed=9)
    om, dom = tracks.arm_speed(tr, model)
    assert om == pytest.approx(0.95 * model.arm_speed, rel=0.002)
    assert dom < 0.002 * om and abs(om - 0.95 * model.arm_speed) < 4 * dom + 1e-3 * om


def test_arm_speed_refuses_tracks_of_several_speeds(model) -> None:
    parts = []
    for rpm in (250.0, 300.0):
        m = pmill_rs.Model.paper(rpm=rpm)
        t = synthetic.trajectory(m, revolutions=0.05 / m.revolution_period, warmup=1, seed=1)
        parts.append(t.with_columns(pl.lit(rpm).alias("rpm")))
    with pytest.raises(pmill_rs.PmillError, match="one mill speed"):
        tracks.arm_speed(pl.concat(parts), model)


def test_a_charge_sliding_on_the_wall_does_not_show_the_wall_speed(model) -> None:
    # With a wall μ of 0.3 the charges of 8 and 11 balls slide on the wall: nothing is
    # carried without slip, and the densest wall-contact estimate is some slipping ball's
    # speed (k = 0.39 and −0.09 at 6 and 10 balls before the sticking test). Those
    # conditions are left out; 5 balls still stick at times and read the true ratio.
    tr = three_fillings({"wall_friction": {"friction": 0.3}}, seed=7)
    kin = tracks.kinematics(tr, model)
    assert {c["n_balls"] for c in kin.not_sticking} == {8, 11}, kin.summary()
    assert kin.speed_ratio is not None and abs(kin.speed_ratio[0] + 1.25) < 2 * kin.speed_ratio[1], (
        kin.summary()
    )
    assert "left out of the wall speed" in kin.summary()
    only_sliding = tr.filter(pl.col("n_balls") != 5)
    kin = tracks.kinematics(only_sliding, model)
    assert kin.wall_speed is None and kin.speed_ratio is None, kin.summary()
    assert "no ball is carried without slip" in kin.summary()
    obs = tracks.observables(only_sliding, model)
    assert set(obs["observable"]) == {"arm_speed"}


def test_departures_on_tracks_agree_with_the_simulation_s_radial_counter() -> None:
    # The same rule on the simulation's own tracks (10 kHz, no noise) and in the engine's
    # per-step counter: equal but for a departure armed before the tracks begin.
    for n in (8, 11):
        m = pmill_rs.Model.paper(n_balls=n).replace(departure_rule="radial", departure_rearm_angle=0.0)
        sim = _core.Simulation(m)
        sim.run(sim.steps_for_revolutions(3))
        sim.reset_observers()
        sim.set_trajectory_sampling(100)
        sim.run(sim.steps_for_revolutions(3))
        tr = pl.DataFrame(sim.drain_trajectory()).select("time", "ball", "x", "y")
        engine = pl.DataFrame(sim.departures()).height
        deps, impacts = tracks.departures(tr, m)
        assert engine - n <= deps.height <= engine, (engine, deps.height)
        assert engine > 5
        assert impacts.height >= deps.height - n
        kin = tracks.kinematics(tr, m)
        assert kin.slip_factor[0] == pytest.approx(1 - deps.height / (n * 3), abs=0.02)


def test_bad_tracks_get_clear_errors(model, null_tracks) -> None:
    one = null_tracks.filter(pl.col("n_balls") == 5).drop("n_balls")
    shuffled = pl.concat([one.slice(10, 5), one.slice(0, 10), one.slice(15)])
    with pytest.raises(ValueError, match="times must increase"):
        tracks.regress(shuffled, model)
    with pytest.raises(ValueError, match="duplicate"):
        tracks.regress(pl.concat([one, one.slice(0, 1)]), model)
    with pytest.raises(ValueError, match="NaN"):
        tracks.regress(
            one.with_columns(
                pl.when(pl.col("time") == pl.col("time").max())
                .then(float("nan"))
                .otherwise(pl.col("x"))
                .alias("x")
            ),
            model,
        )
    slow = one.filter((pl.col("time") * 1e4).round().cast(pl.Int64) % 10 == 0)  # 1 kHz
    with pytest.raises(ValueError, match="too low a frame rate"):
        tracks.regress(slow, model)
    with pytest.raises(ValueError, match="`x` is missing"):
        tracks.regress(one.drop("x"), model)
    with pytest.raises(ValueError, match="window"):
        tracks.regress(one, model, window=-1.0)
    with pytest.raises(ValueError, match="bags"):
        tracks.regress(one, model, bags=0)


def test_track_speeds_join_the_comparison_and_pin_the_speed_ratio(model) -> None:
    tr = ratio_tracks(-1.30)
    obs = tracks.observables(tr, model)
    assert set(obs["observable"]) == {"arm_speed", "wall_speed"} and obs.height == 6
    meas = synthetic.measurements(
        hidden=None, n_balls=(5, 8), revolutions=6, noise=0.03, seed=3, progress=False
    )
    nominal = pmill_rs.compare(model, meas, tracks=tr, revolutions=4, warmup=2)
    speeds = nominal.table.filter(pl.col("observable") == "wall_speed")
    assert speeds.height == 3
    # The model states the speeds exactly: (k − 1) Ω at the nominal k = −1.25.
    assert speeds["prediction"].to_numpy() == pytest.approx((-1.25 - 1.0) * model.arm_speed)
    assert speeds["value"].to_numpy() == pytest.approx((-1.30 - 1.0) * model.arm_speed, rel=0.005)
    right = pmill_rs.compare(model.replace(speed_ratio=-1.30), meas, tracks=tr, revolutions=4, warmup=2)
    assert right.chi2 < 0.5 * nominal.chi2

    def speeds_chi2(c):
        return float((c.table.filter(pl.col("observable") == "wall_speed")["z"] ** 2).sum())

    # The wall-speed rows alone: each misses by 1.57 rad/s (8.7 σ) at the nominal ratio.
    assert speeds_chi2(nominal) > 100 and speeds_chi2(right) < 12, (speeds_chi2(nominal), speeds_chi2(right))
    with pytest.raises(ValueError, match="tracks"):
        pmill_rs.compare(model, meas, tracks=tr.drop("x"), revolutions=4, warmup=2)


def test_the_found_law_lowers_the_error_on_the_tables_too(model) -> None:
    # A drag relative to the vial air that the model lacks shows in the tables (it
    # dissipates power); found on the tracks and added in one call, the tables' χ² falls.
    drag = force("-c*mass*ux", "-c*mass*uy", 15.0)
    fit = tracks.regress(three_fillings(drag, seed=9), model)
    assert set(fit.terms) == {"u"}, fit.summary()
    meas = synthetic.measurements(
        hidden=drag,
        n_balls=(5, 8, 11),
        mill_observables=("power_total", "power_input", "impacts_per_rev"),
        drop_observables=(),
        revolutions=8,
        noise=0.01,
        seed=4,
        progress=False,
    )
    before = pmill_rs.compare(model, meas, revolutions=6, warmup=2)
    after = pmill_rs.compare(fit.add_to(model), meas, revolutions=6, warmup=2)
    assert after.chi2 < 0.5 * before.chi2, (before.chi2, after.chi2)


def test_a_found_magnus_law_is_evaluated_with_the_tracks_spin(model) -> None:
    # The law found goes back into the weak form through the model's expression effect,
    # evaluated with the tracks' own spin: nothing is left to find.
    tr = forced_tracks("-c*mass*spin*uy", "c*mass*spin*ux", 0.03)
    fit = forced_fit("-c*mass*spin*uy", "c*mass*spin*ux", 0.03, model)
    assert set(fit.terms) == {"spin*z×u"}
    again = tracks.regress(tr, fit.add_to(model))
    assert not again.found, again.summary()


def test_diagnose_with_tracks_of_a_force_the_catalog_lacks_claims_nothing(model, monkeypatch) -> None:
    # Drop tests with a hidden wall dashpot, beside tracks of 8 balls with a quadratic drag
    # (no catalog effect makes it). The mill data alone would claim the wall dashpot; with
    # the tracks the verdict is outside the catalog, the dashpot only the nearest candidate,
    # and the tracks' regression is run once (its fit also reads the speeds).
    from pmill_rs.diagnosis import pipeline
    from pmill_rs.tracks import measured

    calls = []

    def counted(*a, **kw):
        calls.append(1)
        return tracks.regress(*a, **kw)

    monkeypatch.setattr(pipeline, "regress", counted)
    monkeypatch.setattr(measured, "regress", counted)
    m8 = pmill_rs.Model.paper(n_balls=8)
    qdrag = force("-c*mass*sqrt(ux^2+uy^2)*ux", "-c*mass*sqrt(ux^2+uy^2)*uy", 1.5)
    tr = synthetic.trajectory(
        m8, qdrag, revolutions=0.2 / m8.revolution_period, warmup=3, position_noise=20e-6, seed=908, spin=True
    ).with_columns(pl.lit(8).alias("n_balls"))
    meas = synthetic.measurements(
        hidden={"wall_damping": {"normal_damping": 2e9}}, n_balls=(), noise=0.02, seed=3
    )
    d = pmill_rs.diagnose(
        model,
        meas,
        tracks=tr,
        candidates=["wall_damping", "viscous_drag"],
        ensemble=None,
        revolutions=2,
        warmup=1,
        progress=False,
    )
    assert len(calls) == 1
    assert set(d.tracks_terms) == {"|u|u"}, d.tracks_terms
    c, e = d.tracks_terms["|u|u"]
    assert c == pytest.approx(-1.5, rel=0.1) and 0 < e < 0.1
    assert d.tracks_uncatalogued == d.tracks_terms
    assert d.claimed == [] and d.best is None and d.outside_catalog and not d.fits, d.verdict
    assert d.nearest == "wall_damping"
    assert d.verdict.startswith(
        f"outside the catalog: the camera tracks show a force the catalog lacks (|u|u, coefficient {c:.3g}"
        f" ± {e:.2g}); nearest: wall_damping (wall_damping.normal_damping = "
    ), d.verdict
    assert "the mill data alone would claim: missing effect: wall_damping" in d.verdict
    assert "most probable: nothing missing" not in d.verdict
    js = d.to_dict()
    assert js["nearest"] == "wall_damping" and js["claimed"] == [] and js["outside_catalog"]
    assert js["tracks_terms"] == {"|u|u": [c, e]}
    assert "no catalog effect makes it" in d.summary()
