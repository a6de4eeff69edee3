"""Sensitivity of the predictions to model parameters: the Jacobian ∂prediction/∂θ of every
scored row by central differences (:func:`sensitivity`), and the Gauss–Newton covariance
(JᵀJ)⁻¹ of fitted parameters from it, used by :func:`pmill_rs.calibration.calibrate`.

The difference step is relative: 1e-4 of the parameter for drop tests only (smooth), 5 %
with mill observables, where a tiny step would measure the chaos of the ball motion rather
than the trend. All perturbed models are simulated in one pool of threads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
import polars as pl

from . import _core, _exact
from . import measurements as _meas
from .comparison import Comparison, compare
from .errors import invalid
from .measurements import OBSERVABLES
from .options import RunOptions, takes_run_options
from .params import check_path as _check_path
from .params import get_param, set_params
from .predictions import Predictor, predict_many

__all__ = ["sensitivity", "Sensitivity"]


def _has_mill(meas: pl.DataFrame) -> bool:
    return any(OBSERVABLES[o].kind == "mill" for o in meas["observable"].unique().to_list())


# ---------------------------------------------------------------------------------------
# The Jacobian of the predictions
# ---------------------------------------------------------------------------------------


@dataclass(eq=False)
class Sensitivity:
    """How the predictions move with each parameter at ``values``: ``matrix[i, j]`` =
    ∂prediction_i / ∂θ_j (row unit per parameter unit) over the scored rows ``rows`` of
    ``comparison``, by central (or one-sided at a bound) differences with steps ``steps``."""

    params: list[str]
    values: dict[str, float]
    steps: dict[str, float]
    rows: np.ndarray
    matrix: np.ndarray
    comparison: Comparison = field(repr=False)

    @property
    def table(self) -> pl.DataFrame:
        """Long form: ``row``, ``observable``, the conditions, ``param``, ``derivative``,
        ``prediction``, ``combined_sigma`` and ``shift_z`` = derivative × step / combined σ
        (how many σ one step moves the row: the parameter's signature)."""
        u = self.comparison.used
        frames = []
        for j, p in enumerate(self.params):
            frames.append(
                u.select(
                    ["row", "observable", *_meas.CONDITIONS, "prediction", "combined_sigma"]
                ).with_columns(
                    pl.lit(p).alias("param"),
                    pl.Series("derivative", self.matrix[:, j]),
                    pl.Series("shift_z", self.matrix[:, j] * self.steps[p] / u["combined_sigma"].to_numpy()),
                )
            )
        return pl.concat(frames)


def _predictions_for(models: list[Any], meas: pl.DataFrame, run: RunOptions) -> list[pl.DataFrame]:
    dem = [i for i, m in enumerate(models) if isinstance(m, _core.Model)]
    out: list[pl.DataFrame | None] = [None] * len(models)
    if dem:
        ps = predict_many([models[i] for i in dem], meas, run=run.replace(progress=False))
        for i, p in zip(dem, ps):
            out[i] = p
    for i, m in enumerate(models):
        if out[i] is None:
            if not isinstance(m, Predictor):
                raise invalid("model", type(m).__name__, "must be a pmill_rs.Model or a Predictor")
            out[i] = m.predict(meas)
    return out  # type: ignore[return-value]


def _default_step(meas: pl.DataFrame) -> float:
    return 0.05 if _has_mill(meas) else 1e-4


@takes_run_options(revolutions=50, warmup=5, workers=2)
def sensitivity(
    model: Any,
    measurements: _meas.Source,
    params: Sequence[str],
    *,
    step: float | None = None,
    bounds: dict[str, tuple[float, float]] | None = None,
    run: RunOptions,
    rate_constant: float | None = None,
) -> Sensitivity:
    """∂prediction/∂θ of every scored row at ``model``'s parameter values, by central
    differences with relative step ``step`` (default: 1e-4 for drop tests only, 0.05 with
    mill observables, where a smaller step measures the chaos) — the linearised signature
    of each parameter. All perturbed models are simulated in one pool of ``run.workers``
    threads. ``reaction_fraction`` rows use the kinetic rate constant fitted at the centre
    (or ``rate_constant``), fixed, so that the derivative is the model's own."""
    meas = _meas.load(measurements)
    params = [_check_path(model, p) for p in params]
    center = compare(model, meas, run=run.replace(progress=False), rate_constant=rate_constant)
    k = rate_constant if rate_constant is not None else center.fitted.get("rate_constant", (None, None))[0]
    rel = _default_step(meas) if step is None else float(step)
    values = {p: get_param(model, p) for p in params}
    lim = {p: (bounds or {}).get(p) for p in params}
    models: list[Any] = []
    hs: dict[str, tuple[float, float]] = {}
    for p in params:
        x = values[p]
        # Relative to the value; at 0, relative to the bounds' range (or 1).
        span = lim[p][1] - lim[p][0] if lim[p] else 1.0  # type: ignore[index]
        h = rel * abs(x) if x != 0 else rel * span
        lo, hi = x - h, x + h
        if lim[p] is not None:
            lo, hi = max(lo, lim[p][0]), min(hi, lim[p][1])  # type: ignore[index]
        hs[p] = (lo, hi)
        models += [set_params(model, {p: lo}), set_params(model, {p: hi})]
    preds = _predictions_for(models, meas, run)
    rows = center.used["row"].to_numpy()
    mat = np.zeros((rows.size, len(params)))
    for j, p in enumerate(params):
        cm = compare(models[2 * j], meas, predictions=preds[2 * j], rate_constant=k)
        cp = compare(models[2 * j + 1], meas, predictions=preds[2 * j + 1], rate_constant=k)
        ym = dict(zip(cm.table["row"].to_list(), cm.table["prediction"].to_list()))
        yp = dict(zip(cp.table["row"].to_list(), cp.table["prediction"].to_list()))
        lo, hi = hs[p]
        for i, r in enumerate(rows.tolist()):
            a, b = ym.get(r), yp.get(r)
            mat[i, j] = (b - a) / (hi - lo) if a is not None and b is not None and hi > lo else math.nan
    steps = {p: (hs[p][1] - hs[p][0]) / 2.0 for p in params}
    return Sensitivity(
        params=list(params), values=values, steps=steps, rows=rows, matrix=mat, comparison=center
    )


def _covariance(sens: Sensitivity, comp: Comparison) -> tuple[np.ndarray, str | None]:
    """(JᵀJ)⁻¹ over the model parameters, with the kinetic rate constant as an extra column
    when it was fitted; the model-parameter block is returned."""
    u = comp.used
    sig = u["combined_sigma"].to_numpy()
    jac = -sens.matrix / sig[:, None]
    if "rate_constant" in comp.fitted:
        k = comp.fitted["rate_constant"][0]
        col = np.zeros(u.height)
        is_r = (u["observable"] == "reaction_fraction").to_numpy()
        if is_r.any():
            pred = u["prediction"].to_numpy()
            e = (
                np.where(pred > 0, -_exact.log(np.clip(pred, 1e-300, None)) / k, 0.0)
                if k > 0
                else np.zeros(u.height)
            )
            col[is_r] = (e * pred)[is_r] / sig[is_r]  # ∂f/∂k = -E f; residual = f_meas - f
        jac = np.column_stack([jac, col])
    good = np.all(np.isfinite(jac), axis=1)
    jac = jac[good]
    jtj = _exact.matmul(jac.T, jac)
    try:
        cov = _exact.inv(jtj)
    except np.linalg.LinAlgError:
        n = len(sens.params)
        return (
            np.full((n, n), np.nan),
            "the χ² is flat in some direction (singular curvature): a parameter is not constrained by "
            "these measurements",
        )
    n = len(sens.params)
    note = None
    if np.any(np.diag(cov)[:n] < 0):
        note = "curvature not positive: uncertainties unreliable"
    return cov[:n, :n], note
