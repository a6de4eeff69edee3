"""Calibration: the paper's own K̂n/Ĉn fit to the drop test, recovering parameters chosen
here (drop-test Ĉn, mill friction, the kinematic hindrance, effect parameters), the
uncertainties, the score history ("watch the error fall") and its report.

The mill fit runs 2 conditions of 5 and 8 balls at 5 recorded revolutions, about 10 s.
Effect tests need ``Model.with_effect``; they are skipped, saying so, on a core without it."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
import pytest

import pmill_rs
import pmill_rs.calibration as cal
import pmill_rs.comparison as C
import pmill_rs.plot
from pmill_rs.errors import InvalidParameterError
from pmill_rs.kinematic import Kinematic


def drop_table(
    model: pmill_rs.Model,
    speeds: tuple[float, ...],
    observables: tuple[str, ...] = ("restitution",),
    rel: float = 0.01,
) -> pl.DataFrame:
    """Drop-test measurements made with ``model`` (exact values, σ = ``rel`` of the value)."""
    rows = []
    for v in speeds:
        d = pmill_rs.drop_test(model, v)
        for o in observables:
            x = getattr(d, o)
            rows.append(
                {
                    "observable": o,
                    "impact_speed": v,
                    "value": x,
                    "sigma": rel * abs(x),
                    "unit": {"restitution": "-", "contact_duration": "s", "peak_force": "N"}[o],
                }
            )
    return pl.DataFrame(rows)


# ----------------------------------------------------------------------------- the paper's fit


def test_paper_calibration_gives_back_the_coefficients() -> None:
    """e = 0.506 and 62.5 µs at 2 m/s on the wall → K̂n = 3250e10 N m^-3, Ĉn = 700e6 N s m^-3,
    from a start a factor 3 and 2 away."""
    start = pmill_rs.Model.paper(normal_stiffness=1e13, normal_damping=3.5e8)
    fit = cal.fit_normal_coefficients(0.506, 62.5e-6, 2.0, model=start)
    assert fit.params["normal_stiffness"] == pytest.approx(3250e10, rel=0.02)
    assert fit.params["normal_damping"] == pytest.approx(700e6, rel=0.02)
    assert fit.model.normal_stiffness == fit.params["normal_stiffness"]
    assert fit.comparison.chi2 < 1e-3  # two data, two parameters: exact
    assert fit.initial.chi2 > 100
    # Uncertainties: the measured ±0.005 in e and ±0.5 µs, propagated.
    assert 0 < fit.errors["normal_stiffness"] < 0.1 * 3250e10
    assert 0 < fit.errors["normal_damping"] < 0.1 * 700e6
    assert fit.covariance.shape == (2, 2)
    d = pmill_rs.drop_test(fit.model, 2.0)
    assert d.restitution == pytest.approx(0.506, abs=1e-3) and d.contact_duration == pytest.approx(
        62.5e-6, rel=2e-3
    )


def test_recover_damping_from_restitution() -> None:
    truth = pmill_rs.Model.paper(normal_damping=1.2e9)
    meas = drop_table(truth, (1.0, 2.0, 4.0), rel=0.005)
    fit = cal.calibrate(pmill_rs.Model.paper(), meas, ["normal_damping"])
    assert fit.method == "grid + bounded Brent"
    assert fit.params["normal_damping"] == pytest.approx(1.2e9, rel=1e-3)
    assert fit.errors["normal_damping"] > 0
    h = fit.history
    assert h.height == fit.n_evaluations and set(h["phase"].unique()) >= {"grid", "refine"}
    assert h["objective"].min() == pytest.approx(fit.comparison.chi2, abs=1e-9)
    assert fit.comparison.n_fitted == 1 and fit.comparison.dof == 2


def test_recover_mill_friction() -> None:
    """A 1-parameter mill fit: friction μ chosen here (0.35), measured slip factor, powers
    and impacts at 8 and 11 balls (both tumbling) with 3 % noise; start from the paper's
    0.65."""
    revs, warm = 5, 2
    base = pmill_rs.Model.paper()
    rows = [
        {"observable": o, "n_balls": n, "unit": u}
        for n in (8, 11)
        for o, u in (
            ("slip_factor", "-"),
            ("power_total", "W"),
            ("power_tangential", "W"),
            ("power_normal", "W"),
            ("impacts_per_rev", "1/rev"),
        )
    ]
    tmpl = pl.DataFrame(rows).with_columns(pl.lit(1.0).alias("value"), pl.lit(1.0).alias("sigma"))
    p = C.predict(base.replace(friction=0.35), tmpl, revs, warm)
    rng = np.random.default_rng(1)
    pv, ps = p["prediction"].to_numpy(), p["prediction_sigma"].to_numpy()
    sig = 0.03 * np.abs(pv) + 1e-3
    meas = tmpl.with_columns(
        pl.Series("value", pv + rng.standard_normal(pv.size) * np.hypot(sig, ps)), pl.Series("sigma", sig)
    )
    fit = cal.calibrate(
        base, meas, ["friction"], bounds={"friction": (0.1, 1.0)}, revolutions=revs, warmup=warm
    )
    mu, err = fit.params["friction"], fit.errors["friction"]
    assert fit.method == "grid + local quadratic"
    assert abs(mu - 0.35) < max(3 * err, 0.04), fit.summary()
    assert fit.comparison.chi2_dof < 3 < fit.initial.chi2_dof
    # The error falls: baseline → the paper's model → calibrated.
    base_cmp = C.compare(Kinematic(), meas)
    hist = C.history(
        [("kinematic", base_cmp), ("PMILL (paper)", fit.initial), ("calibrated μ", fit.comparison)]
    )
    overall = hist.filter(pl.col("observable") == "overall")["chi2_dof"].to_list()
    assert overall[2] < overall[1]
    fig = pmill_rs.plot.error_history(hist, None)
    assert len(fig.axes) == 2


def test_kinematic_hindrance_is_calibratable() -> None:
    """Any model with with_params/get/predict calibrates: Burgio's hindrance factor φ_b."""
    k = Kinematic(hindrance=0.6)
    rows = [
        {
            "observable": "power_total",
            "n_balls": n,
            "value": k.mill(n)["power_total"],
            "sigma": 0.1,
            "unit": "W",
        }
        for n in (4, 8, 12)
    ]
    fit = cal.calibrate(Kinematic(), pl.DataFrame(rows), ["hindrance"], bounds={"hindrance": (0.1, 1.0)})
    assert fit.params["hindrance"] == pytest.approx(0.6, rel=1e-4)
    assert fit.model.hindrance == pytest.approx(0.6, rel=1e-4)


def test_two_parameters_nelder_mead_and_grid() -> None:
    truth = pmill_rs.Model.paper(normal_stiffness=5e13, normal_damping=1e9)
    meas = drop_table(truth, (1.0, 2.0), ("restitution", "contact_duration"), rel=0.002)
    for method in ("nelder-mead", "grid", "powell"):
        fit = cal.calibrate(
            pmill_rs.Model.paper(),
            meas,
            ["normal_stiffness", "normal_damping"],
            method=method,
            max_evaluations=1500,
        )
        assert fit.params["normal_stiffness"] == pytest.approx(5e13, rel=0.01), method
        assert fit.params["normal_damping"] == pytest.approx(1e9, rel=0.01), method


def test_sensitivity_signs() -> None:
    m = pmill_rs.Model.paper()
    meas = drop_table(m, (2.0,), ("restitution", "contact_duration"))
    s = cal.sensitivity(m, meas, ["normal_damping", "normal_stiffness"])
    d = {(r["observable"], r["param"]): r["derivative"] for r in s.table.iter_rows(named=True)}
    assert d[("restitution", "normal_damping")] < 0  # more damping, less rebound
    assert d[("contact_duration", "normal_stiffness")] < 0  # stiffer, shorter contact
    assert s.matrix.shape == (2, 2)


def test_report_with_calibrated_parameters(tmp_path: Path) -> None:
    meas = drop_table(pmill_rs.Model.paper(normal_damping=1.2e9), (1.0, 2.0, 4.0))
    fit = cal.calibrate(pmill_rs.Model.paper(), meas, ["normal_damping"])
    p = fit.report(tmp_path)
    text = p.read_text()
    assert (
        "## Calibrated parameters" in text and "normal_damping" in text and "## Watch the error fall" in text
    )
    assert (tmp_path / "figures" / "error_history.png").exists()
    assert "normal_damping" in str(fit)


def test_module_is_callable() -> None:
    meas = drop_table(pmill_rs.Model.paper(normal_damping=1.2e9), (2.0,))
    fit = pmill_rs.calibrate(pmill_rs.Model.paper(), meas, params=["normal_damping"])  # type: ignore[operator]
    assert isinstance(fit, cal.Calibration)


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"params": ["stiffness"]}, "must be a model field"),
        ({"params": ["n_balls"]}, "not a continuous parameter"),
        ({"params": []}, "at least one"),
        ({"params": ["friction", "friction"]}, "each parameter once"),
        ({"params": ["friction"], "bounds": {"friction": (1.0, 0.5)}}, "lower < upper"),
        ({"params": ["friction"], "bounds": {"normal_damping": (1.0, 2.0)}}, "not in params"),
        ({"params": ["ball_density"]}, "no default bounds"),
        ({"params": ["friction"], "method": "bfgs"}, "must be one of"),
        (
            {"params": ["friction", "normal_damping", "normal_stiffness"], "method": "grid"},
            "1 or 2 parameters",
        ),
        ({"params": ["friction"], "scale": {"friction": "log"}}, "log scale needs bounds > 0"),
        ({"params": ["friction"], "x0": {"normal_damping": 1.0}}, "not in params"),
    ],
)
def test_bad_calibration_arguments(kwargs: dict[str, Any], fragment: str) -> None:
    meas = drop_table(pmill_rs.Model.paper(), (2.0,))
    with pytest.raises(InvalidParameterError, match=fragment):
        cal.calibrate(pmill_rs.Model.paper(), meas, **kwargs)


class FakeEffectModel:
    """A stand-in with the effect contract (``effects``, ``get``, ``with_params`` by path,
    ``predict``): restitution = e0 − a·adhesion.strength / v, to test path handling without
    the core's effects."""

    name = "fake"

    def __init__(self, effects: dict[str, dict[str, float]] | None = None) -> None:
        self.effects = effects or {}

    def get(self, path: str) -> float:
        name, _, param = path.partition(".")
        return self.effects.get(name, {}).get(param, 0.0)

    def with_params(self, values: dict[str, float]) -> FakeEffectModel:
        eff = {k: dict(v) for k, v in self.effects.items()}
        for path, v in values.items():
            name, _, param = path.partition(".")
            eff.setdefault(name, {})[param] = v
        return FakeEffectModel(eff)

    def predict(self, meas: pl.DataFrame) -> pl.DataFrame:
        s = self.get("adhesion.strength")
        return meas.select(
            "row",
            (0.55 - 1e-9 * s / pl.col("impact_speed")).alias("prediction"),
            pl.lit(0.0).alias("prediction_sigma"),
        )


def test_effect_paths_on_any_model() -> None:
    truth = FakeEffectModel({"adhesion": {"strength": 4e7}})
    meas = pl.DataFrame(
        {
            "observable": ["restitution"] * 3,
            "impact_speed": [0.5, 1.0, 2.0],
            "value": [0.0] * 3,
            "sigma": [0.005] * 3,
            "unit": ["-"] * 3,
        }
    )
    meas = meas.with_columns(truth.predict(measurements_load(meas))["prediction"].alias("value"))
    fit = cal.calibrate(
        FakeEffectModel(), meas, ["adhesion.strength"], bounds={"adhesion.strength": (0.0, 1e8)}
    )
    assert fit.params["adhesion.strength"] == pytest.approx(4e7, rel=1e-4)
    assert fit.model.get("adhesion.strength") == pytest.approx(4e7, rel=1e-4)
    with pytest.raises(InvalidParameterError, match="effect_name.param"):
        cal.calibrate(FakeEffectModel(), meas, ["adhesion."], bounds={"adhesion.": (0.0, 1.0)})


def measurements_load(df: pl.DataFrame) -> pl.DataFrame:
    from pmill_rs import measurements

    return measurements.load(df)


# ----------------------------------------------------------------------------- effects


def test_effect_parameter_paths() -> None:
    m = pmill_rs.Model.paper()
    m2 = cal.set_params(m, {"adhesion.strength": 2e7, "friction": 0.5})
    assert "adhesion" in m2.effects and m2.get("adhesion.strength") == pytest.approx(2e7)
    assert cal.get_param(m2, "adhesion.strength") == pytest.approx(2e7)
    assert m2.friction == 0.5 and "adhesion" not in m.effects
    lo, hi = cal.default_bounds(m, "adhesion.strength")
    entry = next(e for e in pmill_rs.effects.catalog() if e.name == "adhesion")
    q = entry.params["strength"]
    assert (lo, hi) == ((q.lower, q.upper) if hasattr(q, "lower") else tuple(q[2:4]))
    with pytest.raises(InvalidParameterError):
        cal.default_bounds(m, "no_such_effect.x")


def test_recover_an_effect_parameter_from_drop_tests() -> None:
    """A ball-wall dashpot different from ball-ball (the wall_damping effect) hidden in wall
    drop tests; the fit adds the effect to the paper's model and recovers its Ĉn."""
    truth = pmill_rs.Model.paper().with_effect("wall_damping", normal_damping=1.5e9)
    meas = drop_table(truth, (1.0, 2.0, 4.0), rel=0.005)
    fit = cal.calibrate(
        pmill_rs.Model.paper(),
        meas,
        ["wall_damping.normal_damping"],
        bounds={"wall_damping.normal_damping": (1e8, 1e10)},
    )
    assert fit.params["wall_damping.normal_damping"] == pytest.approx(1.5e9, rel=0.01)
    assert "wall_damping" in fit.model.effects
    assert fit.comparison.chi2 < 1e-2


def test_comparison_sees_effects_in_the_cache() -> None:
    """Two models that differ only by an effect never share a cached run."""
    m = pmill_rs.Model.paper()
    meas = pl.DataFrame(
        {"observable": ["power_total"], "n_balls": [6], "value": [5.0], "sigma": [0.5], "unit": ["W"]}
    )
    a = C.predict(m, meas, 3, 1)
    drag = m.with_effect("viscous_drag", coefficient=0.5)
    assert C.mill_model(drag, 6, 250.0, 0.3).effects == drag.effects  # conditions keep effects
    b = C.predict(drag, meas, 3, 1)
    assert a["prediction"][0] != b["prediction"][0]
    assert math.isfinite(b["prediction"][0])


def test_noisy_one_parameter_fit_does_not_leave_its_minimum() -> None:
    """Drop tests plus one mill filling, a linear search range 25× the optimum's value: a
    parabola through the grid's wide bracket has its vertex far from the minimum (χ² is far
    from parabolic there). The fit must come back to bracket the best evaluation, not take
    that vertex, and give a finite error from the χ² trend."""
    from pmill_rs import demo

    meas = demo.load().filter(pl.col("impact_speed").is_not_null() | (pl.col("n_balls") == 8))
    truth = demo.DEMO_TRUTH["wall_damping"]["normal_damping"]
    start = pmill_rs.Model.paper().with_effect("wall_damping", normal_damping=truth)
    fit = cal.calibrate(
        start, meas, params=["wall_damping.normal_damping"], revolutions=5, warmup=2, progress=False
    )
    value = fit.params["wall_damping.normal_damping"]
    assert value == pytest.approx(truth, rel=0.05)
    assert fit.comparison.chi2_dof < 2
    err = fit.errors["wall_damping.normal_damping"]
    assert math.isfinite(err) and 0 < err < 0.2 * value
