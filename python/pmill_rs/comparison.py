"""Compare a model with measurements: predictions with their uncertainty, residuals,
scores, where the model fails, plots and a report.

>>> import pmill_rs.comparison                                          # doctest: +SKIP
>>> comp = pmill_rs.compare(pmill_rs.Model.paper(), "mill.csv")     # doctest: +SKIP
>>> comp.scores; comp.worst(5); comp.report("out/")                 # doctest: +SKIP

``pmill_rs.compare`` is :func:`compare` (with camera tracks, ``tracks=``, merged into the
table first); this module holds it with its results and tools. The layers below it:

- :mod:`pmill_rs.observables`: the run record, the departure angle, ensemble regimes;
- :mod:`pmill_rs.predictions`: running the mills (:func:`predict`, :class:`DEM`) and the
  kinetic law (:func:`fit_rate_constant`);
- :mod:`pmill_rs.plot`: the figures and the report (:meth:`Comparison.report`).

Their names stay importable from here.

Predictions (:func:`predict`, :class:`DEM`)
    Every distinct mill condition (``n_balls``, ``rpm``, ``restitution_preset``) of the
    measurement table is simulated once, and every distinct drop test (``impact_speed``,
    ``surface``) is run once; the rows share them. Mill conditions run in parallel threads
    (the engine releases the GIL). Each prediction carries its simulation uncertainty:

    - slip factor, powers, impacts per revolution: the run's batch-means standard error
      over revolutions (``Run.summary`` ``<name>_stderr``);
    - ``impact_histogram``: Poisson, sqrt(max(count, 1)) / revolutions (a bin the run never
      filled still carries one count's uncertainty; impacts come in bursts, so this is a
      lower bound);
    - ``departure_angle``: the larger of the circular standard error of the mean direction
      over the departures, sqrt(δ/n) with δ = (1 - ρ₂) / (2 R̄²) (R̄ the mean resultant
      length, ρ₂ the mean of cos 2(θ - θ̄)), and the batch-means standard error over
      revolutions (when at least 4 revolutions have departures), since departures of one
      revolution are correlated;
    - drop tests: 0 (the drop test is deterministic).

    The DEM is deterministic: the same model and conditions always give the same numbers,
    so repeated evaluations are identical (the common random numbers of calibration). Runs
    are cached by (model, conditions, revolutions, warm-up).

The kinetic law for ``reaction_fraction``
    The paper's Fig 1 measures the remaining Ni fraction f_Ni after milling; the paper
    links it to the dissipated energy. The comparison uses first-order kinetics in the
    energy dissipated per kilogram of powder,

        f = exp(-k E),   E = P_total x t / m_powder   (J/kg),

    with P_total the predicted ``power_total`` (W) at the row's mill condition, t =
    ``time_s`` and m_powder = ``powder_mass_kg``. The rate constant k (kg/J) belongs to the
    chemistry, not to the DEM model: it is fitted by least squares over the
    ``reaction_fraction`` rows (one degree of freedom less), unless ``rate_constant`` is
    given. Its value and standard error are in ``Comparison.fitted``. The prediction's σ
    is the simulation uncertainty of P_total propagated through the law, k f σ_E.

Scores
    residual = value - prediction; z = residual / sqrt(σ_pred² + σ²). Per observable and
    overall: χ² = Σ z², dof = rows - fitted parameters, χ²/dof, its p-value, and the
    normalised RMSE, sqrt(mean(residual²)) / sqrt(mean(value²)) (by the RMS of σ instead
    if every value is 0; overall: the RMS over rows of residual / that observable's
    scale). Rows a model cannot predict (e.g. a
    drop test for the kinematic baseline, a departure angle of a charge that never
    tumbles) are kept in the table with a ``note`` and left out of the scores.

Models
    :func:`compare` accepts a :class:`pmill_rs.Model` (simulated by :class:`DEM`) or any
    object with a ``predict(measurements) -> DataFrame`` method returning, for every
    ``row`` of the validated table, ``prediction`` and ``prediction_sigma`` (null where it
    cannot predict, optionally with a ``note``), and for ``reaction_fraction`` rows
    either a prediction or ``specific_energy`` / ``specific_energy_sigma`` (J/kg) for the
    kinetic law. :class:`pmill_rs.kinematic.Kinematic` is such a model.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
import polars as pl

from . import _core, _exact
from . import measurements as _meas
from . import plot as _plot
from .errors import invalid
from .measurements import CONDITIONS, OBSERVABLES
from .observables import (  # noqa: F401  (re-exported: their home was this module)
    KINEMATIC_OBSERVABLES,
    EnsembleInfo,
    MillRun,
    _circular_mean,
    departure_angle,
    ensemble_info,
    regimes_of,
)
from .options import RunOptions, takes_run_options
from .predictions import (  # noqa: F401  (re-exported: their home was this module)
    _CACHE,
    _CACHE_LOCK,
    _CACHE_SIZE,
    DEM,
    ENSEMBLE_FRACTION,
    PAPER_DAMPING_RATIO,
    PREDICTION_COLUMNS,
    Ensemble,
    MillKey,
    Predictor,
    _cache_key,
    _check_ensemble,
    _combine,
    _drop_key,
    _mill_key,
    _mill_variants,
    _row_keys,
    _run_many,
    _run_mill,
    _run_mills,
    clear_cache,
    fit_rate_constant,
    member_revolutions,
    mill_model,
    predict,
    predict_many,
)

__all__ = [
    "compare",
    "predict",
    "predict_many",
    "DEM",
    "Comparison",
    "Predictor",
    "history",
    "mill_model",
    "PAPER_DAMPING_RATIO",
    "PREDICTION_COLUMNS",
    "clear_cache",
    "EnsembleInfo",
    "ensemble_info",
    "member_revolutions",
]


#: Columns of ``Comparison.table`` after the conditions.
RESULT_COLUMNS = (
    "unit",
    "value",
    "sigma",
    "prediction",
    "prediction_sigma",
    "residual",
    "combined_sigma",
    "z",
    "used",
    "note",
)


def _rms(x: np.ndarray) -> float:
    return math.sqrt(_exact.sum_sq(x) / x.size) if x.size else math.nan


@dataclass(eq=False)
class Comparison:
    """The result of :func:`compare` (all quantities in each row's unit, SI)."""

    model_name: str
    """Which model made the predictions."""
    table: pl.DataFrame = field(repr=False)
    """One row per measurement: ``row``, ``observable``, the conditions, ``unit``,
    ``value``, ``sigma``, ``prediction``, ``prediction_sigma``, ``residual`` (value -
    prediction), ``combined_sigma``, ``z``, ``used`` (in the scores) and ``note``."""
    fitted: dict[str, tuple[float, float]]
    """Parameters of the comparison fitted here, name -> (value, standard error):
    ``rate_constant`` (kg/J) of the kinetic law when fitted."""
    n_fitted: int
    """Model parameters fitted to these measurements elsewhere (e.g. by calibration),
    subtracted from the degrees of freedom."""
    predictions: pl.DataFrame = field(repr=False)
    """The predictor's raw output."""
    wall_time_s: float = 0.0
    """Wall time of the predictions (s)."""

    # ----------------------------------------------------------------- scores

    @property
    def used(self) -> pl.DataFrame:
        """The rows in the scores."""
        return self.table.filter(pl.col("used"))

    @property
    def unpredicted(self) -> pl.DataFrame:
        """The rows the model could not predict, with the reason in ``note``."""
        return self.table.filter(~pl.col("used"))

    def _n_params(self, observable: str | None) -> int:
        nuis = sum(1 for name in self.fitted if observable in (None, "reaction_fraction"))
        return nuis + (self.n_fitted if observable is None else 0)

    @property
    def scores(self) -> pl.DataFrame:
        """Per observable, then ``overall``: ``n`` (rows scored), ``unpredicted``, ``dof``,
        ``chi2``, ``chi2_dof``, ``p_value`` (of χ² at dof), ``nrmse``. Per-observable dof
        subtract only the kinetic rate constant (from ``reaction_fraction``); the overall
        dof also subtract ``n_fitted``."""
        # χ² survival function (what scipy.stats.chi2.sf calls, not its import time); lazy:
        # scipy costs ~0.5 s at import.
        from scipy.special import chdtrc

        rows = []
        t = self.table
        names = [o for o in OBSERVABLES if o in set(t["observable"].to_list())]
        scaled: list[np.ndarray] = []
        for name in names + [None]:
            sub = t if name is None else t.filter(pl.col("observable") == name)
            u = sub.filter(pl.col("used"))
            z = u["z"].to_numpy()
            n = int(u.height)
            dof = n - self._n_params(name)
            chi2 = _exact.sum_sq(z)
            if name is not None:
                res, val = u["residual"].to_numpy(), u["value"].to_numpy()
                # Normalised by the RMS of the measured values; by the RMS of their σ
                # when every value is 0 (e.g. a slip factor of 0 throughout).
                scale = _rms(val)
                if not scale > 0:
                    scale = _rms(u["sigma"].to_numpy())
                nrmse = _rms(res) / scale if scale > 0 else math.nan
                if scale > 0:
                    scaled.append(res / scale)
            else:
                nrmse = _rms(np.concatenate(scaled)) if scaled else math.nan
            rows.append(
                {
                    "observable": name if name is not None else "overall",
                    "n": n,
                    "unpredicted": int(sub.height - n),
                    "dof": dof,
                    "chi2": chi2,
                    "chi2_dof": chi2 / dof if dof > 0 else math.nan,
                    "p_value": float(chdtrc(dof, chi2)) if dof > 0 else math.nan,
                    "nrmse": nrmse,
                }
            )
        return pl.DataFrame(
            rows,
            schema={
                "observable": pl.Utf8,
                "n": pl.Int64,
                "unpredicted": pl.Int64,
                "dof": pl.Int64,
                "chi2": pl.Float64,
                "chi2_dof": pl.Float64,
                "p_value": pl.Float64,
                "nrmse": pl.Float64,
            },
        )

    def score(self, observable: str = "overall") -> dict[str, Any]:
        """One row of :attr:`scores` as a dict."""
        s = self.scores.filter(pl.col("observable") == observable)
        if s.height == 0:
            have = ", ".join(self.scores["observable"].to_list())
            raise KeyError(f"no observable {observable!r} in this comparison (have: {have})")
        return s.row(0, named=True)

    @property
    def chi2(self) -> float:
        """Overall χ² = Σ z² over the scored rows."""
        return _exact.sum_sq(self.used["z"].to_numpy())

    @property
    def dof(self) -> int:
        """Overall degrees of freedom: scored rows - fitted parameters."""
        return int(self.used.height - self._n_params(None))

    @property
    def chi2_dof(self) -> float:
        """Overall χ²/dof (NaN without degrees of freedom)."""
        return self.chi2 / self.dof if self.dof > 0 else math.nan

    @property
    def nrmse(self) -> float:
        """Overall normalised RMSE (see :attr:`scores`)."""
        return float(self.score()["nrmse"])

    @property
    def n_parameters(self) -> int:
        """Parameters fitted to these data: model parameters plus the comparison's own."""
        return self._n_params(None)

    @property
    def aic(self) -> float:
        """Akaike information criterion χ² + 2 p (p = :attr:`n_parameters`)."""
        return self.chi2 + 2.0 * self.n_parameters

    @property
    def bic(self) -> float:
        """Bayesian information criterion χ² + p ln n (n scored rows)."""
        n = max(self.used.height, 1)
        return self.chi2 + self.n_parameters * math.log(n)

    def residual_vector(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(row ids, residuals, combined σ) of the scored rows, in table order: the pieces
        of χ² for fits and sensitivities."""
        u = self.used
        return u["row"].to_numpy(), u["residual"].to_numpy(), u["combined_sigma"].to_numpy()

    def worst(self, k: int = 10) -> pl.DataFrame:
        """The ``k`` scored rows with the largest |z|: where the model fails, by observable
        and condition (only the conditions that observable uses are shown)."""
        u = self.used.with_columns(pl.col("z").abs().alias("abs_z")).sort("abs_z", descending=True).head(k)
        conds = []
        for r in u.iter_rows(named=True):
            o = OBSERVABLES.get(r["observable"])
            cs = o.conditions if o else ()
            conds.append(", ".join(f"{c}={_fmt(r[c])}" for c in cs if r.get(c) is not None))
        return u.select(
            "row",
            "observable",
            pl.Series("conditions", conds, dtype=pl.Utf8),
            "value",
            "sigma",
            "prediction",
            "prediction_sigma",
            "residual",
            "z",
            "unit",
        )

    def by_condition(self, condition: str) -> pl.DataFrame:
        """χ² and mean z of the scored rows grouped by observable and one condition column:
        a quick look at where along a condition axis the misfit sits."""
        if condition not in CONDITIONS:
            raise invalid("condition", condition, f"must be one of: {', '.join(CONDITIONS)}")
        return (
            self.used.filter(pl.col(condition).is_not_null())
            .group_by("observable", condition, maintain_order=True)
            .agg(
                pl.len().alias("n"),
                (pl.col("z") ** 2).sum().alias("chi2"),
                pl.col("z").mean().alias("mean_z"),
            )
            .sort("observable", condition)
        )

    # ----------------------------------------------------------------- output

    def condition_axes(self) -> list[str]:
        """Condition columns that take at least two values among the scored rows of some
        observable that uses them (the axes :meth:`plot_vs` can draw)."""
        axes = []
        for c in CONDITIONS:
            for name in sorted(set(self.table["observable"].to_list())):
                o = OBSERVABLES[name]
                if c not in o.conditions:
                    continue
                sub = self.table.filter((pl.col("observable") == name) & pl.col(c).is_not_null())
                if sub[c].n_unique() >= 2:
                    axes.append(c)
                    break
        return axes

    def plot_vs(
        self, condition: str, path: str | Path | None = None, *, observables: Sequence[str] | None = None
    ) -> Any:
        """Measured (points, ±σ) and predicted (line, ±σ_pred) against ``condition`` for every
        observable that uses it, one panel each; saved to ``path`` if given. Returns the
        matplotlib Figure."""
        return _plot.measured_vs_predicted(self, condition, path, observables=observables)

    def plot_residuals(self, path: str | Path | None = None) -> Any:
        """z of every scored row, by observable, with the ±1, ±2, ±3 bands."""
        return _plot.residuals(self, path)

    def report(
        self, directory: str | Path, *, history: Any = None, title: str | None = None, worst: int = 10
    ) -> Path:
        """Write ``report.md`` with the scores, the worst rows, the unpredicted rows and the
        figures (``figures/vs_<condition>.png``, ``figures/residuals.png``, and with
        ``history`` — a :func:`history` table or a list of (label, Comparison) — the score
        history table and ``figures/error_history.png``), plus ``comparison.csv`` and
        ``scores.csv``, in ``directory``, and ``report.html``: the same page with the figures
        embedded, to open in a browser or send alone. Returns the path of ``report.md``."""
        return _plot.write_report(self, Path(directory), history=history, title=title, worst=worst)

    def summary(self) -> str:
        """The scores as text."""
        s = self.scores
        lines = [
            f"{self.model_name}: χ²/dof = {self.chi2_dof:.3g} (χ² = {self.chi2:.4g}, dof = {self.dof}), "
            f"NRMSE = {self.nrmse:.3g}"
        ]
        for name, (v, e) in self.fitted.items():
            lines.append(f"  fitted {name} = {v:.4g} ± {e:.2g}")
        w = max(len(o) for o in s["observable"].to_list())
        for r in s.iter_rows(named=True):
            lines.append(
                f"  {r['observable']:<{w}}  n={r['n']:<4d} χ²/dof={_fmt(r['chi2_dof']):>9}  "
                f"NRMSE={_fmt(r['nrmse'])}"
                + (f"  ({r['unpredicted']} unpredicted)" if r["unpredicted"] else "")
            )
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()


def _fmt(x: Any) -> str:
    if x is None:
        return "–"
    if isinstance(x, float):
        if math.isnan(x):
            return "nan"
        return f"{x:.4g}"
    return str(x)


def _predictions_of(
    model: Any, meas: pl.DataFrame, run: RunOptions, ensemble: Any = None
) -> tuple[pl.DataFrame, str]:
    if isinstance(model, _core.Model):
        d = DEM(
            model, run.revolutions, run.warmup, workers=run.workers, progress=run.progress, ensemble=ensemble
        )
        return d.predict(meas), d.name
    if isinstance(model, Predictor):
        name = getattr(model, "name", None) or type(model).__name__
        return model.predict(meas), str(name)
    raise invalid(
        "model",
        type(model).__name__,
        "must be a pmill_rs.Model or an object with a predict(measurements) -> DataFrame method",
    )


def _check_predictions(p: Any, meas: pl.DataFrame, name: str) -> pl.DataFrame:
    if not isinstance(p, pl.DataFrame):
        raise invalid("predictions", type(p).__name__, f"{name}.predict must return a polars DataFrame")
    for c in ("row", "prediction", "prediction_sigma"):
        if c not in p.columns:
            raise invalid(
                "predictions", c, f"{name}.predict must return the column `{c}` (has: {', '.join(p.columns)})"
            )
    cols = ["row", *(c for c in PREDICTION_COLUMNS if c in p.columns)]
    p = p.select(cols)
    for c, dt in PREDICTION_COLUMNS.items():
        if c not in p.columns:
            p = p.with_columns(pl.lit(None, dtype=dt).alias(c))
        else:
            p = p.with_columns(pl.col(c).cast(dt))
    p = p.with_columns(pl.col("row").cast(pl.Int64))
    missing = set(meas["row"].to_list()) - set(p["row"].to_list())
    if missing:
        raise invalid(
            "predictions", sorted(missing)[:10], f"{name}.predict returned no row for these measurement rows"
        )
    if p["row"].n_unique() != p.height:
        raise invalid(
            "predictions", "duplicate rows", f"{name}.predict must return one row per measurement row"
        )
    return p


def _kinetic_law(
    t: pl.DataFrame, rate_constant: float | None
) -> tuple[pl.DataFrame, dict[str, tuple[float, float]]]:
    """The predictions of the ``reaction_fraction`` rows left to the kinetic law,
    f = exp(-k E) with σ = k f σ_E, and k fitted (then in the returned dict, with its
    standard error) unless ``rate_constant`` is given (kg/J)."""
    fitted: dict[str, tuple[float, float]] = {}
    kin = (
        (pl.col("observable") == "reaction_fraction")
        & (pl.col("prediction").is_null() | pl.col("prediction").is_nan())
        & pl.col("specific_energy").is_not_null()
        & pl.col("specific_energy").is_finite()
    )
    rsub = t.filter(kin)
    if rsub.height:
        f, sig = rsub["value"].to_numpy(), rsub["sigma"].to_numpy()
        e, se = (
            rsub["specific_energy"].to_numpy(),
            np.nan_to_num(rsub["specific_energy_sigma"].fill_null(0.0).to_numpy(), nan=0.0),
        )
        if rate_constant is None:
            k, sk = fit_rate_constant(f, sig, e, se)
            fitted["rate_constant"] = (k, sk)
        else:
            k = float(rate_constant)
        kp = _exact.exp(-k * e)
        upd = pl.DataFrame(
            {"row": rsub["row"], "_p": kp, "_ps": k * kp * se},
            schema={"row": pl.Int64, "_p": pl.Float64, "_ps": pl.Float64},
        )
        t = (
            t.join(upd, on="row", how="left", maintain_order="left")
            .with_columns(
                pl.when(pl.col("_p").is_not_null())
                .then(pl.col("_p"))
                .otherwise(pl.col("prediction"))
                .alias("prediction"),
                pl.when(pl.col("_p").is_not_null())
                .then(pl.col("_ps"))
                .otherwise(pl.col("prediction_sigma"))
                .alias("prediction_sigma"),
            )
            .drop("_p", "_ps")
        )
    return t, fitted


@takes_run_options(revolutions=50, warmup=5, workers=2)
def compare(
    model: Any,
    measurements: _meas.Source,
    *,
    run: RunOptions,
    rate_constant: float | None = None,
    n_fitted: int = 0,
    name: str | None = None,
    predictions: pl.DataFrame | None = None,
    ensemble: int | Ensemble | None = None,
) -> Comparison:
    """Compare ``model`` with ``measurements`` and return a :class:`Comparison`.

    ``model``: a :class:`pmill_rs.Model` (simulated with :class:`DEM` for ``run.revolutions``
    recorded vial revolutions after ``run.warmup``, on ``run.workers`` threads, ``run.progress``
    bar on stderr) or any :class:`Predictor` (e.g. :class:`pmill_rs.kinematic.Kinematic`).
    ``measurements``: a path (CSV, Parquet) or DataFrame, validated by
    :func:`pmill_rs.measurements.load`. ``rate_constant`` (kg/J) fixes k of the kinetic law
    of ``reaction_fraction`` (default: fitted). ``n_fitted``: model parameters already
    fitted to these measurements (lowers the dof). ``predictions``: reuse a predictor's
    output instead of predicting again. ``ensemble``: starts per mill condition (see
    :func:`predict_many`; the diagnosis finds where they are needed with
    :func:`pmill_rs.diagnosis.probe_multistable`). Camera tracks: ``pmill_rs.compare(...,
    tracks=...)`` (:func:`pmill_rs.analysis.compare`) merges their rows into the table first.
    """
    if rate_constant is not None and not (
        isinstance(rate_constant, (int, float)) and math.isfinite(rate_constant) and rate_constant >= 0
    ):
        raise invalid("rate_constant", rate_constant, "must be None (fitted) or finite and >= 0 (kg/J)")
    if isinstance(n_fitted, bool) or not isinstance(n_fitted, int) or n_fitted < 0:
        raise invalid("n_fitted", n_fitted, "must be an integer >= 0")
    meas = _meas.load(measurements, model)
    t0 = time.perf_counter()
    if predictions is None:
        raw, default_name = _predictions_of(model, meas, run, ensemble)
    else:
        raw = predictions
        default_name = (
            DEM(model).name
            if isinstance(model, _core.Model)
            else (getattr(model, "name", None) or type(model).__name__)
        )
    wall = time.perf_counter() - t0
    mname = name or default_name
    p = _check_predictions(raw, meas, mname)
    t = meas.join(p, on="row", how="left", maintain_order="left")

    # The kinetic law: reaction rows whose prediction is left to it.
    t, fitted = _kinetic_law(t, rate_constant)
    t = t.with_columns(
        pl.when(pl.col("note").is_null() & (pl.col("prediction").is_null() | pl.col("prediction").is_nan()))
        .then(pl.lit("no prediction"))
        .otherwise(pl.col("note"))
        .alias("note"),
        pl.col("prediction_sigma").fill_nan(None).fill_null(0.0).alias("prediction_sigma"),
    )
    t = t.with_columns(
        (pl.col("value") - pl.col("prediction")).alias("residual"),
        (pl.col("sigma") ** 2 + pl.col("prediction_sigma") ** 2).sqrt().alias("combined_sigma"),
    )
    t = t.with_columns(
        (pl.col("residual") / pl.col("combined_sigma")).alias("z"),
        (pl.col("prediction").is_not_null() & pl.col("prediction").is_finite()).alias("used"),
    )
    base = [c for c in _meas.COLUMNS if c not in ("unit", "value", "sigma")]
    extra = [c for c in meas.columns if c not in _meas.COLUMNS]
    t = t.select(*base, *RESULT_COLUMNS, *extra)
    return Comparison(
        model_name=mname, table=t, fitted=fitted, n_fitted=n_fitted, predictions=p, wall_time_s=wall
    )


# ---------------------------------------------------------------------------------------
# Score history ("watch the error fall")
# ---------------------------------------------------------------------------------------


def history(entries: Iterable[tuple[str, Comparison]]) -> pl.DataFrame:
    """A score history across model versions, e.g. ``[("kinematic", c0), ("PMILL", c1),
    ("+ rolling resistance", c2), ("calibrated", c3)]``: one row per version and observable
    (``overall`` included) with ``step`` (0, 1, ...), ``version``, ``model``,
    ``observable``, ``n``, ``dof``, ``chi2``, ``chi2_dof``, ``nrmse``. Plot it with
    :func:`pmill_rs.plot.error_history`."""
    entries = list(entries)
    for _, comp in entries:
        if not isinstance(comp, Comparison):
            raise invalid("history", type(comp).__name__, "entries must be (label, Comparison) pairs")
    return _plot.score_history(entries)
