"""Calibration: fit model or effect parameters to measurements by minimising the
comparison's χ² (:func:`pmill_rs.comparison.compare`).

>>> import pmill_rs.calibration                                        # doctest: +SKIP
>>> cal = pmill_rs.calibrate(model, "mill.csv", params=["friction"],
...                          bounds={"friction": (0.2, 1.0)})  # doctest: +SKIP
>>> cal.model, cal.params, cal.errors, cal.history                   # doctest: +SKIP

``pmill_rs.calibrate`` is :func:`calibrate`; this module holds it with its results and tools.

Parameters are addressed by path: a model field (``"normal_stiffness"`` K̂n in N m^-3,
``"normal_damping"`` Ĉn in N s m^-3, ``"friction"`` μ, ``"tangential_stiffness"`` K_t in
N/m, ``"tangential_damping"`` C_t in N s/m, ``"rpm"``, ...) or an effect's parameter
``"effect_name.param"`` (e.g. ``"rolling_resistance.coefficient"``; an effect the model
lacks is added with its catalog defaults first).

The search runs in scaled coordinates u ∈ [0, 1] per parameter: logarithmic when the
bounds are positive and span a factor of 20 or more (stiffnesses, dashpots), linear
otherwise (friction coefficients). The DEM is deterministic, so evaluating the same
parameters twice gives the same χ² (common random numbers; evaluations are also cached);
across parameter values the χ² of mill observables is still noisy, because the ball
motion is chaotic and a small change of a parameter changes which collisions happen. The
methods are chosen for that:

- one parameter (``method="auto"`` or ``"grid"``): a coarse grid over the bounds (it
  cannot be trapped by a noise dip far from the trend's minimum), then, between the best
  grid point's neighbours, for a DEM with mill observables seven even samples and the
  vertex of a least-squares parabola through them (the trend's minimum, not the deepest
  noise dip; its curvature gives the uncertainty), and otherwise (drop tests, smooth
  models) a bounded Brent line search;
- several parameters (``"auto"`` = ``"nelder-mead"``): bounded Nelder–Mead, derivative-free
  and tolerant of noise, from ``x0`` (``"grid"`` for two parameters starts it from the best
  point of a coarse grid; ``"powell"`` is also offered).

Uncertainties come from the χ² curvature at the optimum: for the one-parameter DEM mill
fit, from the fitted parabola (σ where χ² rises by 1); otherwise in the Gauss–Newton form,
cov = (JᵀJ)⁻¹, J the derivatives of the standardised residuals (value - prediction) / σ
by central differences; a fitted kinetic rate constant is a column of J too, so its
correlation with the model parameters is accounted for. The difference step is small for
drop tests (smooth) and 5 % of the parameter for mill observables, where a tiny step
would measure the chaos rather than the trend (``step`` sets it). ``errors`` assume the
measurement σ are right; ``errors_scaled`` multiply them by √(χ²/dof) when that exceeds 1.

The paper's own calibration (:func:`fit_normal_coefficients`): K̂n and Ĉn fitted to a
measured restitution and contact duration in the drop test; e = 0.506 and 62.5 µs at
2 m/s on the wall give back K̂n = 3250e10 N m^-3 and Ĉn = 700e6 N s m^-3.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import polars as pl

from . import _core, _exact
from . import measurements as _meas
from ._fitting import DIVERGED_PENALTY, MISS_PENALTY, Axis, trend_error
from ._progress import StatusLine
from .comparison import Comparison, compare
from .comparison import history as _history
from .errors import InvalidParameterError, SimulationDiverged, invalid
from .options import RunOptions, takes_run_options
from .params import DEFAULT_BOUNDS, default_bounds, get_param, set_params
from .params import check_path as _check_path
from .predictions import predict_many
from .sensitivity import Sensitivity, _covariance, _has_mill, sensitivity

__all__ = [
    "calibrate",
    "Calibration",
    "fit_normal_coefficients",
    "sensitivity",
    "Sensitivity",
    "get_param",
    "set_params",
    "default_bounds",
    "DEFAULT_BOUNDS",
]

# ---------------------------------------------------------------------------------------
# Scaled coordinates
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Axis(Axis):
    """A calibrated parameter's search axis."""

    path: str = ""


def _axes(
    model: Any,
    params: Sequence[str],
    bounds: dict[str, tuple[float, float]] | None,
    scale: dict[str, str] | None,
) -> list[_Axis]:
    out = []
    bounds = dict(bounds or {})
    scale = dict(scale or {})
    for p in bounds:
        if p not in params:
            raise invalid("bounds", p, f"names a parameter not in params ({', '.join(params)})")
    for p in params:
        b = bounds.get(p)
        lo, hi = default_bounds(model, p) if b is None else b
        if not (
            isinstance(lo, (int, float))
            and isinstance(hi, (int, float))
            and math.isfinite(lo)
            and math.isfinite(hi)
            and lo < hi
        ):
            raise invalid("bounds", (p, b), "bounds are (lower, upper), finite, lower < upper")
        s = scale.get(p, "auto")
        if s not in ("auto", "log", "linear"):
            raise invalid("scale", (p, s), 'must be "auto", "log" or "linear"')
        log = (lo > 0 and hi / lo >= 20.0) if s == "auto" else s == "log"
        if log and lo <= 0:
            raise invalid("scale", (p, s), "a log scale needs bounds > 0")
        out.append(_Axis(float(lo), float(hi), log, path=p))
    return out


# ---------------------------------------------------------------------------------------
# Evaluations
# ---------------------------------------------------------------------------------------


class _Objective:
    """χ² of the comparison at parameter values, with memo and history."""

    def __init__(
        self, model: Any, meas: pl.DataFrame, axes: list[_Axis], run: RunOptions, rate_constant: float | None
    ) -> None:
        self.model = model
        self.meas = meas
        self.axes = axes
        # The evaluations' own runs draw no bars: the printer reports them.
        self.run = run.replace(progress=False)
        self.rate_constant = rate_constant
        self.memo: dict[tuple[float, ...], tuple[float, Comparison | None]] = {}
        self.rows: list[dict[str, Any]] = []
        self.best: tuple[float, tuple[float, ...], Comparison | None] = (math.inf, (), None)
        self.phase = "start"
        self.printer = _Printer(run.progress)

    def values(self, x: Sequence[float]) -> dict[str, float]:
        return {a.path: float(v) for a, v in zip(self.axes, x)}

    def comparison(self, x: Sequence[float]) -> Comparison:
        m = set_params(self.model, self.values(x))
        return compare(m, self.meas, run=self.run, n_fitted=len(self.axes), rate_constant=self.rate_constant)

    def __call__(self, x: Sequence[float]) -> float:
        key = tuple(float(v) for v in x)
        if key in self.memo:
            return self.memo[key][0]
        comp: Comparison | None
        note: str | None
        try:
            comp = self.comparison(key)
        except SimulationDiverged as e:
            comp = None
            f, chi2, dof, n_used, note = DIVERGED_PENALTY, math.nan, 0, 0, f"diverged: {e}"
        except InvalidParameterError as e:
            # Parameters the model refuses (e.g. a spring too stiff for the time step):
            # outside the feasible region, like a divergence.
            if e.field not in {a.path for a in self.axes} and e.field != "dt":
                raise
            comp = None
            f, chi2, dof, n_used, note = DIVERGED_PENALTY, math.nan, 0, 0, f"invalid model: {e}"
        else:
            n_lost = comp.unpredicted.height
            chi2 = comp.chi2
            f = chi2 + MISS_PENALTY * n_lost
            dof, n_used, note = comp.dof, comp.used.height, (f"{n_lost} rows unpredicted" if n_lost else None)
        self.memo[key] = (f, comp)
        row: dict[str, Any] = {"evaluation": len(self.rows), "phase": self.phase}
        row.update(self.values(key))
        row.update(
            {
                "objective": f,
                "chi2": chi2,
                "dof": dof,
                "chi2_dof": chi2 / dof if dof > 0 else math.nan,
                "n_scored": n_used,
                "note": note,
            }
        )
        self.rows.append(row)
        if f < self.best[0]:
            self.best = (f, key, comp)
        self.printer.report(len(self.rows), f, self.best[0], self.values(key))
        return f

    def of_u(self, u: Sequence[float]) -> float:
        return self(tuple(a.to_x(v) for a, v in zip(self.axes, u)))

    def many_u(self, us: Sequence[Sequence[float]]) -> list[float]:
        """Evaluate several points; the DEM runs of all of them share one pool of threads
        (a grid over one or two conditions keeps both cores busy)."""
        keys = [tuple(a.to_x(v) for a, v in zip(self.axes, u)) for u in us]
        todo = [k for k in dict.fromkeys(keys) if k not in self.memo]
        if len(todo) > 1 and isinstance(self.model, _core.Model):
            try:
                models = [set_params(self.model, self.values(k)) for k in todo]
                predict_many(models, self.meas, run=self.run)
            except (SimulationDiverged, InvalidParameterError):
                pass  # evaluated one by one below, where each failure is booked
        return [self(k) for k in keys]

    def history(self) -> pl.DataFrame:
        schema: dict[str, Any] = {"evaluation": pl.Int64, "phase": pl.Utf8}
        schema.update({a.path: pl.Float64 for a in self.axes})
        schema.update(
            {
                "objective": pl.Float64,
                "chi2": pl.Float64,
                "dof": pl.Int64,
                "chi2_dof": pl.Float64,
                "n_scored": pl.Int64,
                "note": pl.Utf8,
            }
        )
        return pl.DataFrame(self.rows, schema=schema)


class _Printer(StatusLine):
    def report(self, n: int, f: float, best: float, values: dict[str, float]) -> None:
        ps = "  ".join(f"{k}={v:.4g}" for k, v in values.items())
        self.show(f"calibrate: evaluation {n:4d}  χ² {f:10.4g}  best {best:10.4g}  {ps}")


# ---------------------------------------------------------------------------------------
# Calibration
# ---------------------------------------------------------------------------------------


def _evaluated(obj: _Objective, axis: _Axis) -> dict[float, float]:
    """Scaled coordinate u -> χ² of every finite evaluation of a one-parameter objective."""
    return {axis.to_u(k[0]): f for k, (f, c) in obj.memo.items() if c is not None and f < DIVERGED_PENALTY}


def _quadratic_vertex(obj: _Objective, axis: _Axis, lo: float, hi: float) -> tuple[float, float] | None:
    """(u of the vertex, σ_u) of a least-squares parabola χ²(u) = a (u - u0)² + c through the
    evaluations in [lo, hi] (σ_u = 1/√a, where χ² rises by 1), or None if not convex."""
    pts = [(u, f) for u, f in _evaluated(obj, axis).items() if lo - 1e-12 <= u <= hi + 1e-12]
    if len(pts) < 4:
        return None
    uu = np.array([p[0] for p in pts])
    ff = np.array([p[1] for p in pts])
    a, b, _ = _exact.polyfit(uu, ff, 2)
    if not a > 0:
        return None
    u0 = float(np.clip(-b / (2 * a), lo, hi))
    return u0, 1.0 / math.sqrt(a)


@dataclass(eq=False)
class Calibration:
    """The result of :func:`calibrate` (SI units)."""

    model: Any
    """The fitted model."""
    params: dict[str, float]
    """Fitted values by path."""
    errors: dict[str, float]
    """Standard errors from the χ² curvature (measurement σ taken as right)."""
    errors_scaled: dict[str, float]
    """``errors`` × √(χ²/dof) when χ²/dof > 1 (σ taken as right only up to a common factor)."""
    covariance: np.ndarray
    """Covariance of the fitted parameters, in ``params`` order."""
    initial: Comparison = field(repr=False)
    """The comparison of the model as given."""
    comparison: Comparison = field(repr=False)
    """The comparison at the optimum (dof reduced by the fitted parameters)."""
    history: pl.DataFrame = field(repr=False)
    """Every evaluation: ``evaluation``, ``phase``, the parameter values, ``objective`` (χ²
    plus 25 per unpredicted row), ``chi2``, ``dof``, ``chi2_dof``, ``n_scored``, ``note``."""
    bounds: dict[str, tuple[float, float]]
    method: str
    n_evaluations: int
    at_bound: list[str]
    """Parameters that ended within 0.1 % of the range of a bound (the optimum may lie beyond)."""
    message: str
    wall_time_s: float

    def score_history(self, before: str = "before calibration", after: str = "calibrated") -> pl.DataFrame:
        """:func:`pmill_rs.comparison.history` of (before, after)."""
        return _history([(before, self.initial), (after, self.comparison)])

    def report(self, directory: str | Path, *, history: Any = None, title: str | None = None) -> Path:
        """The calibrated comparison's report (see ``Comparison.report``) with the fitted
        parameters and, unless ``history`` is given, the before/after score history."""
        p = self.comparison.report(
            directory,
            history=history if history is not None else self.score_history(),
            title=title or f"Calibrated {self.comparison.model_name}",
        )
        text = p.read_text(encoding="utf-8")
        lines = [
            "",
            "## Calibrated parameters",
            "",
            "| parameter | value | error | error (scaled) | bounds |",
            "|---|---|---|---|---|",
        ]
        for k, v in self.params.items():
            lo, hi = self.bounds[k]
            err, scaled = self.errors[k], self.errors_scaled[k]
            lines.append(f"| {k} | {v:.5g} | {err:.3g} | {scaled:.3g} | {lo:.3g} – {hi:.3g} |")
        lines += [
            "",
            f"{self.method}, {self.n_evaluations} evaluations, {self.wall_time_s:.1f} s. {self.message}",
            "",
        ]
        head, sep, tail = text.partition("\n## Scores")
        p.write_text(head + "\n".join(lines) + sep + tail, encoding="utf-8")
        return p

    def summary(self) -> str:
        """The fit as text."""
        lines = [
            f"calibration ({self.method}, {self.n_evaluations} evaluations, {self.wall_time_s:.1f} s): "
            f"χ²/dof {self.initial.chi2_dof:.4g} → {self.comparison.chi2_dof:.4g}"
        ]
        for k, v in self.params.items():
            b = " (at a bound)" if k in self.at_bound else ""
            lines.append(f"  {k} = {v:.6g} ± {self.errors[k]:.3g}{b}")
        if self.message:
            lines.append(f"  {self.message}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()


_METHODS = ("auto", "grid", "nelder-mead", "powell")


@dataclass
class _Search:
    """What a search stage leaves for the result: the method's name, its message, the
    vertex chosen by the local quadratic (None: the best evaluation) and the error from the
    χ² trend by parameter (None: from the curvature, :func:`_covariance`)."""

    method: str
    message: str = ""
    chosen: tuple[float, ...] | None = None
    curvature_error: dict[str, float] | None = None


def _checked_params(model: Any, params: Sequence[str] | str, method: str) -> list[str]:
    if isinstance(params, str):
        params = [params]
    params = [_check_path(model, p) for p in params]
    if not params:
        raise invalid("params", params, "name at least one parameter to fit")
    if len(set(params)) != len(params):
        raise invalid("params", params, "each parameter once")
    if method not in _METHODS:
        raise invalid("method", method, f"must be one of {', '.join(_METHODS)}")
    if method == "grid" and len(params) > 2:
        raise invalid("method", method, "a grid search takes 1 or 2 parameters (use nelder-mead or powell)")
    return params


def _start(model: Any, axes: list[_Axis], x0: dict[str, float] | None, params: list[str]) -> list[float]:
    """The search's start in scaled coordinates: ``x0``, else the model's own values,
    clipped into the bounds (the middle of the range where the model has none)."""
    start: list[float] = []
    for a in axes:
        v = (x0 or {}).get(a.path)
        if v is None:
            try:
                v = get_param(model, a.path)
            except (InvalidParameterError, KeyError, AttributeError):
                v = a.to_x(0.5)
        u = a.to_u(v) if (not a.log or v > 0) else 0.5
        start.append(min(max(u, 0.0), 1.0))
    for k in x0 or {}:
        if k not in params:
            raise invalid("x0", k, f"names a parameter not in params ({', '.join(params)})")
    return start


def _search_one(
    obj: _Objective, start: list[float], grid: int | None, noisy: bool, xatol: float, max_evals: int
) -> _Search:
    """One parameter: a coarse grid over the bounds with the start point, then, between the
    best point's neighbours, the local quadratic (``noisy``: a DEM with mill observables)
    or a bounded Brent line search."""
    found = _Search("grid + bounded Brent")
    obj.phase = "grid"
    # The grid and the start point; the refinement brackets the best of them between its
    # neighbours.
    us = sorted(set(np.linspace(0.0, 1.0, grid or 9).tolist()) | {start[0]})
    fs = obj.many_u([[u] for u in us])
    j = int(np.argmin(fs))
    lo, hi = us[max(j - 1, 0)], us[min(j + 1, len(us) - 1)]
    obj.phase = "refine"
    if not noisy:
        from scipy.optimize import minimize_scalar  # lazy: scipy costs ~0.5 s at import

        res = minimize_scalar(
            lambda u: obj.of_u([u]),
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": xatol, "maxiter": max_evals},
        )
        found.message = str(res.message) if hasattr(res, "message") else ""
        return found
    # χ² of a chaotic simulation is a smooth trend plus noise: sample the bracket evenly and
    # take the vertex of a least-squares parabola, rather than chase noise dips with an
    # exact line search. Far from its minimum χ² is not a parabola (it saturates, or the
    # charge changes regime): a vertex clearly worse than the best evaluation sends the
    # search back to bracket the best evaluation between its neighbours.
    found.method = "grid + local quadratic"
    ax = obj.axes[0]
    for _round in range(3):
        obj.phase = "refine"
        obj.many_u([[u] for u in np.linspace(lo, hi, 9)[1:-1]])
        vertex = _quadratic_vertex(obj, ax, lo, hi)
        best_now = obj.best[0]
        if vertex is not None:
            obj.phase = "vertex"
            if obj.of_u([vertex[0]]) <= best_now + max(4.0, 0.1 * best_now):
                found.chosen = (ax.to_x(vertex[0]),)
                break
        uu = sorted(_evaluated(obj, ax))
        jb = uu.index(ax.to_u(obj.best[1][0]))
        lo, hi = uu[max(jb - 1, 0)], uu[min(jb + 1, len(uu) - 1)]
    u_fit = ax.to_u(found.chosen[0]) if found.chosen is not None else ax.to_u(obj.best[1][0])
    ev = _evaluated(obj, ax)
    sigma_u = trend_error(np.array(list(ev)), np.array(list(ev.values())))
    if sigma_u is None and vertex is not None:
        sigma_u = vertex[1]
    if sigma_u is not None:
        found.curvature_error = {ax.path: sigma_u * ax.dx_du(u_fit)}
    if found.chosen is not None:
        found.message = (
            "minimum of a parabola fitted to χ² round the best evaluations; error from the χ² trend (Δχ² = 1)"
        )
    else:
        found.message = "χ² not parabolic round its minimum: the best evaluation is taken"
    return found


def _search_many(
    obj: _Objective,
    start: list[float],
    method: str,
    grid: int | None,
    mill: bool,
    xatol: float,
    max_evals: int,
) -> _Search:
    """Several parameters (or ``method`` other than a one-parameter grid): bounded
    Nelder–Mead or Powell from ``start`` (``"grid"``: from the best point of a coarse grid
    over two parameters)."""
    axes = obj.axes
    if method == "grid":
        used = "grid + bounded Nelder–Mead"
        obj.phase = "grid"
        g = np.linspace(0.0, 1.0, grid or 5)
        pts = [(a, b) for a in g for b in g]
        fs = obj.many_u([list(p) for p in pts])
        start = list(pts[int(np.argmin(fs))])
        method_ = "Nelder-Mead"
    else:
        method_ = "Powell" if method == "powell" else "Nelder-Mead"
        used = "bounded Powell" if method == "powell" else "bounded Nelder–Mead"
    obj.phase = "search"
    x_start = np.array(start)
    opts: dict[str, Any] = {"maxfev": max_evals, "xtol" if method_ == "Powell" else "xatol": xatol}
    if method_ == "Nelder-Mead":
        # An initial simplex of 0.1 of the scaled range, pointing into the box.
        simplex = [x_start]
        for i in range(len(axes)):
            p = x_start.copy()
            p[i] = p[i] + 0.1 if p[i] + 0.1 <= 1.0 else p[i] - 0.1
            simplex.append(p)
        fatol = 1e-8 if not mill else 1e-3
        opts.update({"initial_simplex": np.array(simplex), "fatol": fatol, "adaptive": len(axes) > 2})
    else:
        opts.update({"ftol": 1e-10 if not mill else 1e-4})
    from scipy.optimize import minimize  # lazy: scipy costs ~0.5 s at import

    res = minimize(obj.of_u, x_start, method=method_, bounds=[(0.0, 1.0)] * len(axes), options=opts)
    return _Search(used, str(res.message))


def _result(
    obj: _Objective,
    found: _Search,
    initial: Comparison,
    uncertainty: bool,
    step: float | None,
    run: RunOptions,
    t0: float,
) -> Calibration:
    """The calibrated model at the best evaluation (or the chosen vertex), its comparison
    and the parameters' errors (from the χ² trend, or the curvature by :func:`sensitivity`)."""
    model, meas, axes, rate_constant = obj.model, obj.meas, obj.axes, obj.rate_constant
    names = [a.path for a in axes]
    message = found.message
    best_f, best_x, best_comp = obj.best
    if best_comp is None or not math.isfinite(best_f) or best_f >= DIVERGED_PENALTY:
        raise invalid(
            "params",
            dict(zip(names, best_x)),
            "no evaluation gave a finite χ² (the simulation diverged everywhere tried)",
        )
    if found.chosen is not None:
        at_vertex = obj.memo[found.chosen][1]
        if at_vertex is not None:
            best_x, best_comp = found.chosen, at_vertex
    values = obj.values(best_x)
    fitted = set_params(model, values)
    final = compare(
        fitted,
        meas,
        progress=False,
        n_fitted=len(names),
        predictions=best_comp.predictions,
        name=best_comp.model_name,
        rate_constant=rate_constant,
    )
    cov = np.full((len(names), len(names)), np.nan)
    if found.curvature_error is not None:
        cov = np.diag([found.curvature_error[p] ** 2 for p in names])
    elif uncertainty:
        obj.phase = "uncertainty"
        bounds = {a.path: (a.lower, a.upper) for a in axes}
        sens = sensitivity(
            fitted, meas, names, step=step, bounds=bounds, run=run, rate_constant=rate_constant
        )
        cov, note = _covariance(sens, final)
        if note:
            message = (message + "; " if message else "") + note
    errs = {
        p: float(math.sqrt(cov[i, i])) if np.isfinite(cov[i, i]) and cov[i, i] >= 0 else math.nan
        for i, p in enumerate(names)
    }
    factor = math.sqrt(final.chi2_dof) if final.dof > 0 and final.chi2_dof > 1 else 1.0
    at_bound = [
        a.path for a in axes if min(abs(a.to_u(values[a.path])), abs(1.0 - a.to_u(values[a.path]))) < 1e-3
    ]
    if at_bound:
        message = (
            message + "; " if message else ""
        ) + f"at a bound: {', '.join(at_bound)} (widen the bounds)"
    return Calibration(
        model=fitted,
        params=values,
        errors=errs,
        errors_scaled={p: e * factor for p, e in errs.items()},
        covariance=cov,
        initial=initial,
        comparison=final,
        history=obj.history(),
        bounds={a.path: (a.lower, a.upper) for a in axes},
        method=found.method,
        n_evaluations=len(obj.rows),
        at_bound=at_bound,
        message=message,
        wall_time_s=time.perf_counter() - t0,
    )


@takes_run_options(revolutions=50, warmup=5, workers=2)
def calibrate(
    model: Any,
    measurements: _meas.Source,
    params: Sequence[str],
    bounds: dict[str, tuple[float, float]] | None = None,
    *,
    x0: dict[str, float] | None = None,
    method: str = "auto",
    scale: dict[str, str] | None = None,
    grid: int | None = None,
    max_evaluations: int | None = None,
    xatol: float | None = None,
    step: float | None = None,
    uncertainty: bool = True,
    run: RunOptions,
    rate_constant: float | None = None,
) -> Calibration:
    """Fit ``params`` of ``model`` to ``measurements`` by minimising the χ² of
    :func:`pmill_rs.comparison.compare` and return a :class:`Calibration`.

    ``params``: paths (``"friction"``, ``"rolling_resistance.coefficient"``, ...).
    ``bounds``: path -> (lower, upper) in SI units (defaults: :func:`default_bounds`).
    ``x0``: start values (default: the model's own, clipped into the bounds).
    ``method``: ``"auto"``, ``"grid"`` (1–2 parameters), ``"nelder-mead"`` or ``"powell"``
    (see the module docstring). ``scale``: path -> ``"log"``/``"linear"`` (default: log when
    the bounds span a factor >= 20). ``grid``: grid points per parameter (default 9 for one
    parameter, 5 per axis for two). ``max_evaluations``: cap on the search's evaluations
    (default 200 per parameter). ``xatol``: convergence in scaled units (default 1e-6 for
    drop tests only, 2e-3 with mill observables). ``step``: relative difference step of the
    uncertainty (see :func:`sensitivity`). ``revolutions``, ``warmup``, ``workers``,
    ``rate_constant``: as :func:`pmill_rs.comparison.compare`. ``progress`` prints the
    evaluations on stderr (default: when it is a terminal).
    """
    t0 = time.perf_counter()
    meas = _meas.load(measurements, model)
    params = _checked_params(model, params, method)
    axes = _axes(model, params, bounds, scale)
    mill = _has_mill(meas)
    xatol = (2e-3 if mill else 1e-6) if xatol is None else float(xatol)
    max_evals = max_evaluations or 200 * len(params)
    initial = compare(model, meas, run=run.replace(progress=False), rate_constant=rate_constant)
    obj = _Objective(model, meas, axes, run, rate_constant)
    start = _start(model, axes, x0, params)
    try:
        if len(axes) == 1 and method in ("auto", "grid"):
            # A DEM with mill observables: the objective is noisy across parameter values.
            noisy = mill and isinstance(model, _core.Model)
            found = _search_one(obj, start, grid, noisy, xatol, max_evals)
        else:
            found = _search_many(obj, start, method, grid, mill, xatol, max_evals)
    finally:
        obj.printer.close()
    return _result(obj, found, initial, uncertainty, step, run, t0)


def fit_normal_coefficients(
    restitution: float = 0.506,
    contact_duration: float = 62.5e-6,
    impact_speed: float = 2.0,
    *,
    surface: str = "wall",
    model: Any = None,
    sigma_restitution: float = 0.005,
    sigma_duration: float = 0.5e-6,
    x0: dict[str, float] | None = None,
    bounds: dict[str, tuple[float, float]] | None = None,
) -> Calibration:
    """The paper's calibration: fit the normal spring K̂n (``normal_stiffness``, N m^-3) and
    dashpot Ĉn (``normal_damping``, N s m^-3) of ``model`` (default: the paper's preset) so
    that the drop test at ``impact_speed`` (m/s) on ``surface`` gives the measured
    ``restitution`` (-) and ``contact_duration`` (s), with standard uncertainties
    ``sigma_restitution`` and ``sigma_duration``. The defaults are the paper's drop test:
    e = 0.506 and 62.5 µs at 2 m/s give back K̂n = 3250e10 N m^-3, Ĉn = 700e6 N s m^-3.
    Two measurements, two parameters: the fit is exact (χ² → 0)."""
    m = model if model is not None else _core.Model.paper()
    meas = pl.DataFrame(
        {
            "observable": ["restitution", "contact_duration"],
            "impact_speed": [float(impact_speed)] * 2,
            "surface": [surface] * 2,
            "value": [float(restitution), float(contact_duration)],
            "sigma": [float(sigma_restitution), float(sigma_duration)],
            "unit": ["-", "s"],
        }
    )
    return calibrate(
        m,
        meas,
        ["normal_stiffness", "normal_damping"],
        bounds=bounds,
        x0=x0,
        method="nelder-mead",
        max_evaluations=2000,
    )
