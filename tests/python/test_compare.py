"""The comparison: predictions with their uncertainty (each distinct condition simulated
once, in parallel, deterministic), residuals and scores, the kinetic law of the reaction
fraction, model-agnostic predictors, worst rows, plots and the report.

Kept fast: three mill conditions of 5-11 balls at 4 recorded revolutions (about a second
of simulation), drop tests freely."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
import pytest
from scipy.stats import chi2 as chi2_dist

import pmill_rs
import pmill_rs.comparison as C
import pmill_rs.predictions as P
from pmill_rs import measurements
from pmill_rs.errors import InvalidParameterError

REVS, WARM = 4, 1
N_BALLS = (5, 8, 11)
MILL_OBS = [
    ("slip_factor", "-"),
    ("power_normal", "W"),
    ("power_tangential", "W"),
    ("power_total", "W"),
    ("power_input", "W"),
    ("impacts_per_rev", "1/rev"),
    ("departure_angle", "deg"),
]


def template() -> pl.DataFrame:
    """A realistic measurement set: every mill observable at three fillings, three
    histogram bins and the reaction fraction, and drop tests at three speeds."""
    rows: list[dict[str, Any]] = []
    for n in N_BALLS:
        for o, u in MILL_OBS:
            rows.append({"observable": o, "n_balls": n, "unit": u})
        for b in (0, 2, 5):
            rows.append({"observable": "impact_histogram", "n_balls": n, "energy_bin_mj": b, "unit": "1/rev"})
        rows.append(
            {
                "observable": "reaction_fraction",
                "n_balls": n,
                "time_s": 10800.0,
                "powder_mass_kg": 0.003,
                "unit": "-",
            }
        )
    for v in (0.5, 1.0, 2.0):
        for o, u in (("restitution", "-"), ("contact_duration", "s"), ("peak_force", "N")):
            rows.append({"observable": o, "impact_speed": v, "unit": u})
    return pl.DataFrame(rows, infer_schema_length=None).with_columns(
        pl.lit(1.0).alias("value"), pl.lit(1.0).alias("sigma")
    )


@pytest.fixture(scope="module")
def model() -> pmill_rs.Model:
    return pmill_rs.Model.paper()


@pytest.fixture(scope="module")
def preds(model: pmill_rs.Model) -> pl.DataFrame:
    return C.predict(model, template(), REVS, WARM)


def synthetic(preds: pl.DataFrame, seed: int, k_true: float = 6e-8, rel: float = 0.03) -> pl.DataFrame:
    """Measurements made from the model's own predictions: stated σ = max(σ_pred, 3 %), and
    noise drawn at sqrt(σ_pred² + σ²). The comparison treats its prediction as one draw of
    the model's sampling distribution (σ_pred) and the measurement as another (σ): data
    that reuse the very same draw must carry both noises for z to be N(0, 1)."""
    rng = np.random.default_rng(seed)
    t = preds
    is_r = (t["observable"] == "reaction_fraction").to_numpy()
    p = t["prediction"].to_numpy().copy()
    ps = t["prediction_sigma"].to_numpy().copy()
    e, se = t["specific_energy"].to_numpy(), t["specific_energy_sigma"].to_numpy()
    p[is_r] = np.exp(-k_true * e[is_r])
    ps[is_r] = k_true * p[is_r] * se[is_r]
    sig = np.maximum(np.maximum(ps, rel * np.abs(p)), 0.05)
    val = p + rng.standard_normal(p.size) * np.sqrt(ps**2 + sig**2)
    return t.select(*measurements.COLUMNS).with_columns(pl.Series("value", val), pl.Series("sigma", sig))


# ----------------------------------------------------------------------------- predictions


def test_predictions_match_the_runs(model: pmill_rs.Model, preds: pl.DataFrame) -> None:
    assert preds.height == template().height
    assert preds["row"].to_list() == list(range(preds.height))
    # One condition against a direct simulation of the same model.
    run = pmill_rs.simulate(
        C.mill_model(model, 8, histogram_bins=7), revolutions=REVS, warmup=WARM, progress=False
    )
    p8 = preds.filter(pl.col("n_balls") == 8)
    for o, _ in MILL_OBS[:-1]:
        r = p8.filter(pl.col("observable") == o).row(0, named=True)
        assert r["prediction"] == getattr(run.summary, o), o
        assert r["prediction_sigma"] == getattr(run.summary, f"{o}_stderr"), o
    h = p8.filter((pl.col("observable") == "impact_histogram") & (pl.col("energy_bin_mj") == 2)).row(
        0, named=True
    )
    count = run.histograms["normal"][2]
    assert h["prediction"] == pytest.approx(count / REVS)
    assert h["prediction_sigma"] == pytest.approx(math.sqrt(max(count, 1)) / REVS)
    d = p8.filter(pl.col("observable") == "departure_angle").row(0, named=True)
    a = run.departures["angle"].to_numpy()
    assert d["prediction"] == pytest.approx(abs(math.degrees(math.atan2(np.sin(a).mean(), np.cos(a).mean()))))
    mu = math.atan2(np.sin(a).mean(), np.cos(a).mean())
    rbar = math.hypot(np.sin(a).mean(), np.cos(a).mean())
    circ_se = math.degrees(math.sqrt((1 - np.cos(2 * (a - mu)).mean()) / (2 * rbar**2) / a.size))
    assert d["prediction_sigma"] >= circ_se * (1 - 1e-9) and math.isfinite(d["prediction_sigma"])
    rf = p8.filter(pl.col("observable") == "reaction_fraction").row(0, named=True)
    assert rf["prediction"] is None
    assert rf["specific_energy"] == pytest.approx(run.summary.power_total * 10800 / 0.003)
    # Drop tests: deterministic, σ = 0.
    dr = preds.filter((pl.col("observable") == "restitution") & (pl.col("impact_speed") == 2.0)).row(
        0, named=True
    )
    assert dr["prediction"] == pytest.approx(pmill_rs.drop_test(model, 2.0).restitution)
    assert dr["prediction_sigma"] == 0.0


def test_each_condition_simulated_once_and_deterministic(model: pmill_rs.Model, preds: pl.DataFrame) -> None:
    C.clear_cache()
    calls: list[Any] = []
    real = P._run_mill

    def counting(m: Any, *a: Any) -> Any:
        calls.append(m.n_balls)
        return real(m, *a)

    P._run_mill = counting  # type: ignore[assignment]
    try:
        one = C.predict(model, template(), REVS, WARM, workers=1)
        again = C.predict(model, template(), REVS, WARM, workers=2)
    finally:
        P._run_mill = real  # type: ignore[assignment]
    assert sorted(calls) == sorted(N_BALLS)  # three conditions, once each; the rerun is cached
    assert one.equals(preds) and again.equals(preds)  # same numbers on 1 or 2 threads


def test_restitution_preset_scales_the_dashpot(model: pmill_rs.Model) -> None:
    m3 = C.mill_model(model, 8, 250.0, 0.3)
    assert m3.n_balls == 8 and m3.rpm == pytest.approx(250.0)
    assert m3.normal_damping == pytest.approx(1800e6)
    assert C.mill_model(model.replace(normal_damping=800e6), 8, 300.0, 0.3).normal_damping == pytest.approx(
        800e6 * 1800 / 700
    )
    assert C.mill_model(model, 8).normal_damping == model.normal_damping


def test_impossible_condition_names_the_rows(model: pmill_rs.Model) -> None:
    df = pl.DataFrame(
        {
            "observable": ["power_total", "slip_factor"],
            "n_balls": [25, 25],
            "value": [1.0, 1.0],
            "sigma": [1.0, 1.0],
            "unit": ["W", "-"],
        }
    )
    with pytest.raises(InvalidParameterError, match=r"rows \[0, 1\].*n_balls"):
        C.predict(model, df, REVS, WARM)


def test_bad_run_arguments(model: pmill_rs.Model) -> None:
    with pytest.raises(InvalidParameterError, match="revolutions"):
        C.predict(model, template(), 1, WARM)
    with pytest.raises(InvalidParameterError, match="workers"):
        C.predict(model, template(), REVS, WARM, workers=0)
    with pytest.raises(InvalidParameterError, match="rate_constant"):
        C.compare(model, template(), revolutions=REVS, warmup=WARM, rate_constant=-1.0)


# ----------------------------------------------------------------------------- scores


def test_same_model_gives_chi2_dof_near_one(model: pmill_rs.Model, preds: pl.DataFrame) -> None:
    meas = synthetic(preds, seed=7)
    comp = pmill_rs.comparison.compare(model, meas, revolutions=REVS, warmup=WARM)
    assert comp.unpredicted.height == 0
    dof = comp.dof
    assert dof == meas.height - 1  # the kinetic rate constant is fitted
    lo, hi = chi2_dist.ppf([0.001, 0.999], dof) / dof
    assert lo < comp.chi2_dof < hi, comp.summary()
    k, sk = comp.fitted["rate_constant"]
    assert k == pytest.approx(6e-8, rel=0.25) and sk > 0
    s = comp.scores
    assert s["observable"].to_list()[-1] == "overall"
    assert s.filter(pl.col("observable") == "overall")["n"][0] == meas.height
    assert comp.chi2 == pytest.approx(float(s["chi2"][:-1].sum()))


def test_residuals_and_z(model: pmill_rs.Model, preds: pl.DataFrame) -> None:
    meas = synthetic(preds, seed=3)
    comp = C.compare(model, meas, revolutions=REVS, warmup=WARM, rate_constant=6e-8)
    assert "rate_constant" not in comp.fitted and comp.dof == meas.height
    t = comp.table
    res = t["value"] - t["prediction"]
    comb = (t["sigma"] ** 2 + t["prediction_sigma"] ** 2).sqrt()
    assert np.allclose(t["residual"].to_numpy(), res.to_numpy())
    assert np.allclose(t["z"].to_numpy(), (res / comb).to_numpy())
    assert set(measurements.CONDITIONS) <= set(t.columns)
    # The fixed rate constant gives the law's prediction.
    r = t.filter(pl.col("observable") == "reaction_fraction").row(0, named=True)
    e = preds.filter(pl.col("row") == r["row"])["specific_energy"][0]
    assert r["prediction"] == pytest.approx(math.exp(-6e-8 * e))


def test_worst_points_at_the_planted_error(model: pmill_rs.Model, preds: pl.DataFrame) -> None:
    meas = synthetic(preds, seed=5)
    target = meas.filter((pl.col("observable") == "power_total") & (pl.col("n_balls") == 8))["row"][0]
    meas = meas.with_columns(
        pl.when(pl.col("row") == target).then(pl.col("value") * 2.0).otherwise(pl.col("value")).alias("value")
    )
    comp = C.compare(model, meas, revolutions=REVS, warmup=WARM)
    w = comp.worst(3)
    assert w["row"][0] == target and w["observable"][0] == "power_total"
    assert "n_balls=8" in w["conditions"][0]
    assert w.height == 3 and abs(w["z"][0]) >= abs(w["z"][1]) >= abs(w["z"][2])
    bc = comp.by_condition("n_balls").filter(pl.col("observable") == "power_total")
    assert bc.sort("chi2", descending=True)["n_balls"][0] == 8


def test_rate_constant_recovered() -> None:
    e = np.array([1e7, 2e7, 3e7, 4e7])
    f = np.exp(-5e-8 * e)
    k, sk = C.fit_rate_constant(f, np.full(4, 0.01), e, np.zeros(4))
    assert k == pytest.approx(5e-8, rel=1e-6)
    assert 0 < sk < 1e-8


# ----------------------------------------------------------------------------- predictors


class Oracle:
    """A model that knows the answers (and says it cannot do drop tests)."""

    name = "oracle"

    def predict(self, meas: pl.DataFrame) -> pl.DataFrame:
        drop = pl.col("observable").is_in(["restitution", "contact_duration", "peak_force"])
        return meas.select(
            "row",
            pl.when(drop).then(None).otherwise(pl.col("value")).alias("prediction"),
            pl.lit(0.0).alias("prediction_sigma"),
            pl.when(drop).then(pl.lit("no contact law")).otherwise(None).alias("note"),
        )


def test_any_predictor_plugs_in(preds: pl.DataFrame) -> None:
    meas = synthetic(preds, seed=1)
    comp = C.compare(Oracle(), meas)
    assert comp.model_name == "oracle"
    assert comp.chi2 == 0.0
    un = comp.unpredicted
    assert un.height == 9 and set(un["note"].to_list()) == {"no contact law"}
    s = comp.score("restitution")
    assert s["n"] == 0 and s["unpredicted"] == 3 and math.isnan(s["chi2_dof"])
    assert comp.table.height == meas.height  # nothing dropped


def test_bad_predictors(preds: pl.DataFrame) -> None:
    meas = synthetic(preds, seed=1)

    class NoRows:
        def predict(self, m: pl.DataFrame) -> pl.DataFrame:
            return m.head(3).select(
                "row", pl.lit(1.0).alias("prediction"), pl.lit(0.0).alias("prediction_sigma")
            )

    class Wrong:
        def predict(self, m: pl.DataFrame) -> Any:
            return [1, 2, 3]

    with pytest.raises(InvalidParameterError, match="no row for these measurement rows"):
        C.compare(NoRows(), meas)
    with pytest.raises(InvalidParameterError, match="DataFrame"):
        C.compare(Wrong(), meas)
    with pytest.raises(InvalidParameterError, match="predict"):
        C.compare(object(), meas)


def test_module_is_callable(model: pmill_rs.Model, preds: pl.DataFrame) -> None:
    meas = synthetic(preds, seed=2)
    a = pmill_rs.compare(model, meas, revolutions=REVS, warmup=WARM)  # type: ignore[operator]
    b = C.compare(model, meas, revolutions=REVS, warmup=WARM)
    assert isinstance(a, C.Comparison) and a.chi2 == b.chi2


def test_information_criteria(model: pmill_rs.Model, preds: pl.DataFrame) -> None:
    comp = C.compare(model, synthetic(preds, seed=4), revolutions=REVS, warmup=WARM, n_fitted=2)
    assert comp.n_parameters == 3  # two model parameters and the rate constant
    assert comp.aic == pytest.approx(comp.chi2 + 6)
    assert comp.bic == pytest.approx(comp.chi2 + 3 * math.log(comp.used.height))
    rows, res, sig = comp.residual_vector()
    assert rows.size == res.size == sig.size == comp.used.height


# ----------------------------------------------------------------------------- output


def test_plots_and_report(tmp_path: Path, model: pmill_rs.Model, preds: pl.DataFrame) -> None:
    from pmill_rs.kinematic import Kinematic

    meas = synthetic(preds, seed=6)
    comp = C.compare(model, meas, revolutions=REVS, warmup=WARM)
    base = C.compare(Kinematic(), meas)
    assert set(comp.condition_axes()) == {"n_balls", "impact_speed", "energy_bin_mj"}
    fig = comp.plot_vs("n_balls", tmp_path / "n.png")
    assert (tmp_path / "n.png").stat().st_size > 1000 and len(fig.axes) == 9
    comp.plot_residuals(tmp_path / "z.png")
    assert (tmp_path / "z.png").exists()
    with pytest.raises(InvalidParameterError, match="condition"):
        comp.plot_vs("colour")
    with pytest.raises(InvalidParameterError, match="varies"):
        C.compare(model, meas.filter(pl.col("observable") == "restitution")).plot_vs("n_balls")
    h = C.history([("kinematic baseline", base), ("PMILL", comp)])
    assert h.filter(pl.col("observable") == "overall")["version"].to_list() == ["kinematic baseline", "PMILL"]
    path = comp.report(tmp_path / "rep", history=h)
    text = path.read_text()
    for part in (
        "## Scores",
        "## Where it fails",
        "## Watch the error fall",
        "figures/vs_n_balls.png",
        "figures/residuals.png",
        "figures/error_history.png",
        "rate_constant",
    ):
        assert part in text, part
    for f in (
        "comparison.csv",
        "scores.csv",
        "history.csv",
        "figures/vs_n_balls.png",
        "figures/vs_impact_speed.png",
        "figures/vs_energy_bin_mj.png",
        "figures/residuals.png",
        "figures/error_history.png",
    ):
        assert (tmp_path / "rep" / f).stat().st_size > 0, f
    back = pl.read_csv(tmp_path / "rep" / "comparison.csv")
    assert back.height == meas.height
    # One HTML page with every figure inside it: no file reference left, each PNG embedded.
    page = (tmp_path / "rep" / "report.html").read_text()
    n_figures = text.count("](figures/")
    assert page.count('src="data:image/png;base64,') == n_figures >= 4
    assert "missing figure" not in page and 'src="figures/' not in page
    assert "<table>" in page and "<h2>Scores</h2>" in page
    assert "χ²/dof" in comp.summary()
