"""Sparse regression of the weak-form rows: least squares with cluster-robust (sandwich)
errors over flights, sequential thresholding, bagging over flights (:func:`regress`), and the
pointwise baseline on second differences (:func:`pointwise_baseline`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import polars as pl

from ..errors import invalid
from ..trajectory import model_acceleration
from .grid import _check_tracks, _condition_model, _conditions, _free, _grid, _runs, _windows
from .weak_form import LIBRARY, WINDOWS, Field, _centrifugal_rms, _frame_map, _Rows, weak_rows


def _cluster_fit(
    theta: np.ndarray, lhs: np.ndarray, groups: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least squares with cluster-robust (sandwich) standard errors over ``groups``:
    (coefficients, standard errors, residual)."""
    # Columns scaled to unit RMS first: the fields differ by ten orders of magnitude
    # (|r|²r ~ 1e-5, spin*u ~ 1e2), which would wreck the pseudo-inverse's cut.
    col = np.sqrt(np.mean(theta * theta, axis=0))
    col[col == 0] = 1.0
    coef, se, res = _cluster_fit_scaled(theta / col, lhs, groups)
    return coef / col, se / col, res


def _cluster_fit_scaled(
    theta: np.ndarray, lhs: np.ndarray, groups: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    coef, *_ = np.linalg.lstsq(theta, lhs, rcond=None)
    res = lhs - theta @ coef
    bread = np.linalg.pinv(theta.T @ theta)
    # Σ_g (Θ_gᵀ e_g)(Θ_gᵀ e_g)ᵀ, summed per group.
    score = theta * res[:, None]
    order = np.argsort(groups, kind="stable")
    g = groups[order]
    cuts = np.flatnonzero(np.diff(g)) + 1
    per = np.add.reduceat(score[order], np.concatenate([[0], cuts]), axis=0)
    n_g = per.shape[0]
    p = theta.shape[1]
    corr = n_g / max(n_g - 1, 1) * (theta.shape[0] - 1) / max(theta.shape[0] - p, 1)
    meat = per.T @ per * corr
    cov = bread @ meat @ bread
    return coef, np.sqrt(np.clip(np.diag(cov), 0.0, None)), res


def _select(
    theta: np.ndarray,
    lhs: np.ndarray,
    groups: np.ndarray,
    t_min: float,
    floor_abs: float,
    rms: np.ndarray,
    max_iter: int = 30,
) -> np.ndarray:
    """Sequential thresholding on t-ratio and contribution (|ξ| × ``rms``, the RMS of the
    term's field): the kept mask. Each pass drops the weakest failing term only (terms are
    correlated; one drop can rescue another)."""
    p = theta.shape[1]
    keep = np.ones(p, dtype=bool)
    for _ in range(max_iter + p):
        if not keep.any():
            break
        idx = np.flatnonzero(keep)
        coef, se, _ = _cluster_fit(theta[:, idx], lhs, groups)
        t = np.abs(coef) / np.where(se > 0, se, np.inf)
        contrib = np.abs(coef) * rms[idx]
        # Margin by which each term passes (< 1 fails): the weaker of the two tests.
        passing = np.minimum(t / t_min, contrib / floor_abs if floor_abs > 0 else np.inf)
        worst = int(np.argmin(passing))
        if passing[worst] >= 1.0:
            break
        keep[idx[worst]] = False
    return keep


def _ms(windows: Any) -> str:
    if not windows:
        return "pointwise"
    return ", ".join(f"{w * 1e3:g}" for w in windows) + " ms"


@dataclass(eq=False)
class TrackRegression:
    """The result of :func:`regress`: the missing body force per unit mass found in the
    tracks, Σ ξ_k θ_k (m/s²), with inclusion probabilities and errors."""

    terms: dict[str, tuple[float, float]]
    """Selected terms: name -> (coefficient ξ, cluster-robust standard error), SI units
    (force per unit mass per unit of the term's field)."""
    table: pl.DataFrame
    """Every library term: ``term``, ``inclusion`` (fraction of bags keeping it),
    ``coefficient`` and ``error`` (of the refit with the selected terms; null when not
    selected), ``selected``."""
    n_windows: int
    n_flights: int
    rms_before: float
    """RMS of the weak-form residual acceleration against the model (m/s²)."""
    rms_after: float
    """RMS after subtracting the terms found (m/s²)."""
    model_scale: float
    """RMS per component of the model's centrifugal acceleration over the samples (m/s²),
    the yardstick of ``floor``."""
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def found(self) -> bool:
        """Whether any term was selected."""
        return bool(self.terms)

    def inclusion(self, term: str) -> float:
        """Inclusion probability of ``term`` over the bags."""
        r = self.table.filter(pl.col("term") == term)
        if r.height == 0:
            raise invalid("term", term, f"must be a library term ({', '.join(self.table['term'].to_list())})")
        return float(r["inclusion"][0])

    def expression(self) -> dict[str, str]:
        """The force as expression text for :meth:`pmill_rs.Model.with_expression`:
        ``{"fx": "mass*(...)", "fy": "mass*(...)"}`` ("0" for none)."""
        out = {}
        for j, key in enumerate(("fx", "fy")):
            parts = [
                f"({c:.6g})*({LIBRARY[t][1][j]})"
                for t, (c, _) in self.terms.items()
                if LIBRARY[t][1][j] != "0"
            ]
            out[key] = "mass*(" + " + ".join(parts) + ")" if parts else "0"
        return out

    def add_to(self, model: Any, name: str = "found") -> Any:
        """``model`` with the found force added as an expression body effect (one call)."""
        if not self.terms:
            return model
        e = self.expression()
        return model.with_expression(name, fx=e["fx"], fy=e["fy"])

    def summary(self) -> str:
        s = self.settings
        lines = [
            f"{s.get('method', 'weak')} track regression: {self.n_windows} windows ({_ms(s.get('window'))}) "
            f"in {self.n_flights} free flights, {s.get('bags')} bags",
            f"  residual acceleration RMS {self.rms_before:.3g} m/s² → {self.rms_after:.3g} m/s² after the "
            f"terms found (model's centrifugal RMS {self.model_scale:.3g} m/s²)",
        ]
        if not self.terms:
            lines.append("  no term selected (every inclusion probability < 0.5)")
        for t, (c, e) in self.terms.items():
            lines.append(f"  {t:<10} ξ = {c:+.5g} ± {e:.2g}   (inclusion {self.inclusion(t):.2f})")
        others = self.table.filter(~pl.col("selected") & (pl.col("inclusion") > 0)).sort(
            "inclusion", descending=True
        )
        if others.height:
            lines.append(
                "  not selected: "
                + ", ".join(f"{r['term']} ({r['inclusion']:.2f})" for r in others.iter_rows(named=True))
            )
        if self.terms:
            ex = self.expression()
            lines.append(f"  as an expression effect: fx = {ex['fx']}, fy = {ex['fy']}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()


def regress(
    tracks: pl.DataFrame,
    model: Any,
    *,
    window: float | tuple[float, ...] = WINDOWS,
    stride: float = 0.25,
    smooth: int = 7,
    margin: float = 2e-4,
    t_min: float = 4.0,
    floor: float = 2e-3,
    bags: int = 40,
    seed: int = 0,
    library: dict[str, tuple[bool, tuple[str, str], Field]] | None = None,
) -> TrackRegression:
    """The body force missing from ``model`` in camera ``tracks``, by weak-form sparse
    regression (module docstring). ``window`` (s): test-function supports, one or several
    (default :data:`WINDOWS`, 3 to 15 ms; rows are weighted by their window's noise
    amplification); ``stride``: spacing of the
    windows as a fraction of their length; ``smooth``: samples of the local fit for the
    library's states; ``margin`` (m): clearance for a free flight; ``t_min``: the
    cluster-robust t-ratio a term needs; ``floor``: the smallest contribution kept, as a
    fraction of the model's centrifugal acceleration; ``bags``: bootstrap resamples of the
    flights for the inclusion probabilities (``seed`` fixes them)."""
    _check_selection(t_min, floor, bags)
    rows = weak_rows(
        tracks, model, window=window, stride=stride, smooth=smooth, margin=margin, library=library
    )
    settings = {
        "method": "weak",
        "window": _windows(window),
        "stride": stride,
        "smooth": smooth,
        "margin": margin,
        "t_min": t_min,
        "floor": floor,
        "bags": bags,
        "seed": seed,
    }
    return _fit(rows, t_min, floor, bags, seed, settings)


def _check_selection(t_min: Any, floor: Any, bags: Any) -> None:
    for name, v, strict in (("t_min", t_min, True), ("floor", floor, False)):
        if (
            isinstance(v, bool)
            or not isinstance(v, (int, float))
            or not math.isfinite(v)
            or v < 0
            or (strict and v == 0)
        ):
            raise invalid(name, v, "must be a finite number " + ("> 0" if strict else ">= 0"))
    if isinstance(bags, bool) or not isinstance(bags, int) or bags < 1:
        raise invalid("bags", bags, "must be an integer >= 1")


def _fit(
    rows: _Rows, t_min: float, floor: float, bags: int, seed: int, settings: dict[str, Any]
) -> TrackRegression:
    """Bagged selection and the refit of the selected terms (module docstring)."""
    sw = np.sqrt(rows.weight)
    theta, lhs, groups = rows.theta * sw[:, None], rows.lhs * sw, rows.flight
    p = theta.shape[1]
    if rows.n_flights < 2 or lhs.size < 3 * p:
        raise invalid(
            "tracks",
            f"{rows.n_windows} windows in {rows.n_flights} flights",
            f"too few for {p} library terms: record longer or at a higher frame rate",
        )
    wsum = float(rows.weight.sum())
    field_rms = np.sqrt((rows.weight[:, None] * rows.theta**2).sum(axis=0) / wsum)
    floor_abs = floor * rows.model_scale
    rng = np.random.default_rng(seed)
    # Bootstrap over flights: whole flights are resampled, so their internal correlation stays.
    by_flight = np.split(np.arange(lhs.size), np.flatnonzero(np.diff(groups)) + 1)
    counts = np.zeros(p)
    for _ in range(bags):
        pick = rng.integers(0, len(by_flight), len(by_flight))
        ix = np.concatenate([by_flight[k] for k in pick])
        g = np.concatenate([np.full(by_flight[k].size, j) for j, k in enumerate(pick)])
        counts += _select(theta[ix], lhs[ix], g, t_min, floor_abs, field_rms)
    inclusion = counts / bags
    selected = inclusion >= 0.5
    coef = np.full(p, np.nan)
    err = np.full(p, np.nan)
    after = lhs
    if selected.any():
        idx = np.flatnonzero(selected)
        c, e, after = _cluster_fit(theta[:, idx], lhs, groups)
        coef[idx], err[idx] = c, e
    names = rows.names
    table = pl.DataFrame(
        {
            "term": names,
            "inclusion": inclusion,
            "coefficient": [float(coef[k]) if selected[k] else None for k in range(p)],
            "error": [float(err[k]) if selected[k] else None for k in range(p)],
            "selected": selected,
        },
        schema={
            "term": pl.Utf8,
            "inclusion": pl.Float64,
            "coefficient": pl.Float64,
            "error": pl.Float64,
            "selected": pl.Boolean,
        },
    )
    return TrackRegression(
        terms={names[k]: (float(coef[k]), float(err[k])) for k in np.flatnonzero(selected)},
        table=table,
        n_windows=rows.n_windows,
        n_flights=rows.n_flights,
        rms_before=math.sqrt(float(lhs @ lhs) / wsum),
        rms_after=math.sqrt(float(after @ after) / wsum),
        model_scale=rows.model_scale,
        settings=settings,
    )


def pointwise_baseline(
    tracks: pl.DataFrame,
    model: Any,
    *,
    margin: float = 2e-4,
    t_min: float = 4.0,
    floor: float = 2e-3,
    bags: int = 40,
    seed: int = 0,
) -> TrackRegression:
    """The same library and bagged selection on pointwise accelerations: second
    differences of the positions, (x₊ − 2x + x₋)/h², at every free sample — the baseline
    the weak form is measured against."""
    tracks = _check_tracks(tracks)
    _check_selection(t_min, floor, bags)
    lhs_parts, theta_parts, flights = [], [], []
    scales = []
    fid = 0
    names: list[str] = []
    for cond, part in _conditions(tracks):
        m = _condition_model(model, cond)
        times, balls, cols, h = _grid(part, "")
        X, Y = cols["x"], cols["y"]
        lib = {k: v for k, v in LIBRARY.items() if not v[0] or "spin" in cols}
        names = list(lib)
        ax = np.zeros_like(X)
        ay = np.zeros_like(Y)
        ax[1:-1] = (X[2:] - 2 * X[1:-1] + X[:-2]) / h**2
        ay[1:-1] = (Y[2:] - 2 * Y[1:-1] + Y[:-2]) / h**2
        vx = np.gradient(X, h, axis=0)
        vy = np.gradient(Y, h, axis=0)
        frame = _frame_map(m)
        w_rel = frame.wall_speed
        tt = np.broadcast_to(times[:, None], X.shape)
        mx, my = model_acceleration(m, X, Y, vx, vy, tt, cols.get("spin"))
        R, Rv = float(m.ball_radius), float(m.vial_radius)
        free = _free(X, Y, vx, vy, R, Rv, margin, h)
        free[0] = free[-1] = False
        state = {
            "x": X,
            "y": Y,
            "ux": vx + w_rel * Y,
            "uy": vy - w_rel * X,
            "spin": cols.get("spin", np.zeros_like(X)),
        }
        fields = [lib[k][2](state) for k in names]
        scales.append(_centrifugal_rms(X, Y, frame))
        for b in range(balls.size):
            for start, stop in _runs(free[:, b]):
                sl = slice(start, stop)
                n = stop - start
                lhs = np.empty(2 * n)
                lhs[0::2] = ax[sl, b] - mx[sl, b]
                lhs[1::2] = ay[sl, b] - my[sl, b]
                th = np.empty((2 * n, len(names)))
                for k, (fx, fy) in enumerate(fields):
                    th[0::2, k] = fx[sl, b]
                    th[1::2, k] = fy[sl, b]
                lhs_parts.append(lhs)
                theta_parts.append(th)
                flights.append(np.full(2 * n, fid))
                fid += 1
    if not lhs_parts:
        raise invalid("tracks", "no free sample", "no ball flies free")
    lhs = np.concatenate(lhs_parts)
    rows = _Rows(
        lhs=lhs,
        theta=np.vstack(theta_parts),
        flight=np.concatenate(flights),
        weight=np.ones(lhs.size),
        pseudo=np.zeros((lhs.size, 3)),
        arm_speeds=(),
        model_scale=float(np.mean(scales)),
        names=names,
        n_windows=int(lhs.size // 2),
        n_flights=fid,
    )
    return _fit(
        rows,
        t_min,
        floor,
        bags,
        seed,
        {"method": "pointwise", "margin": margin, "t_min": t_min, "floor": floor, "bags": bags, "seed": seed},
    )
