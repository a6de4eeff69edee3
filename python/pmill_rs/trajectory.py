"""Effects outside the catalog, from trajectory measurements: residual accelerations of the
balls in free flight against the model's, regressed on a library of candidate terms.

Pointwise accelerations need near noise-free positions (simulated tracks, µm tracking).
For camera tracks (tens of µm of noise) use :mod:`pmill_rs.tracks`, whose weak form never
differentiates positions twice.

>>> from pmill_rs import synthetic, trajectory
>>> traj = synthetic.trajectory(hidden=lambda m: m.with_expression(
...     "saddle", fx="-k*mass*y", fy="-k*mass*x", k=1000.0), n_balls=8)     # doctest: +SKIP
>>> reg = trajectory.regress(traj, pmill_rs.Model.paper(n_balls=8))       # doctest: +SKIP
>>> print(reg); model2 = reg.add_to(model)                                # doctest: +SKIP

Measurements
    A table of ball positions over time (high-speed video through a transparent lid at
    5–10 kHz): ``time`` (s), ``ball``, ``x``, ``y`` (m) in the vial frame of the model
    (origin at the vial centre, axes turning with the arm, +x away from the mill axis), as
    :meth:`pmill_rs.Simulation.drain_trajectory` and :func:`pmill_rs.synthetic.trajectory`
    give them. Only positions are used; velocities and accelerations come from local
    quadratic fits in time over ``window`` samples (Savitzky–Golay), which also average
    out tracking noise.

Free flights
    Body forces show cleanly where a ball touches nothing: a window is kept only if at all
    its samples the ball is clear of the wall and of every other ball by ``margin`` plus
    twice the distance it travels in one sample interval (so that no contact can hide
    between two frames). Remaining outliers (a missed contact) are removed by a robust
    cut at 6 median absolute deviations.

The model's acceleration
    In the vial frame a free ball feels the centrifugal and Coriolis accelerations of the
    arm's rotation (Ω the arm speed at time t, spin-up and ``mill_speed_factor`` included;
    L the arm radius; the Euler term while spinning up), plus the model's own body effects
    (``viscous_drag``, ``floor_friction``, relative to the motion of the vial's floor and
    air) and expression body effects. The engine computes all of it with the code its step
    runs (``_core.free_flight_acceleration``), so analysis and simulation cannot disagree.
    The residual a_measured − a_model is what the model lacks.

Sparse regression
    Each residual component is regressed on the library :data:`LIBRARY` (polynomials in
    position up to degree 3, velocity, quadratic velocity terms) by sequentially
    thresholded least squares (STLSQ, as SINDy): fit all terms, drop those whose
    contribution (|coefficient| × the term's RMS over the samples) is below ``threshold``
    × the RMS of the residual (but at least 0.1 % of the RMS of the model's own
    acceleration, below which a residual is discretisation), refit, repeat. The kept terms,
    with coefficients (m/s² per unit of the term) and standard errors, are the form of the
    missing body force per unit mass: :meth:`Regression.add_to` adds it to a model as an expression effect
    (``fx = mass*(...)``, ``fy = mass*(...)``) to watch the error fall.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import polars as pl
from numpy.lib.stride_tricks import sliding_window_view

from . import _core
from .errors import invalid

__all__ = ["free_flight_accelerations", "model_acceleration", "regress", "Regression", "LIBRARY"]


def _speed(vx: np.ndarray, vy: np.ndarray) -> np.ndarray:
    return np.sqrt(vx * vx + vy * vy)


#: The candidate terms: name -> (expression text in the body variables, function of
#: x, y, vx, vy as numpy arrays).
LIBRARY: dict[str, tuple[str, Callable[..., np.ndarray]]] = {
    "1": ("1", lambda x, y, vx, vy: np.ones_like(x)),
    "x": ("x", lambda x, y, vx, vy: x),
    "y": ("y", lambda x, y, vx, vy: y),
    "vx": ("vx", lambda x, y, vx, vy: vx),
    "vy": ("vy", lambda x, y, vx, vy: vy),
    "x^2": ("x^2", lambda x, y, vx, vy: x * x),
    "x*y": ("x*y", lambda x, y, vx, vy: x * y),
    "y^2": ("y^2", lambda x, y, vx, vy: y * y),
    "x^3": ("x^3", lambda x, y, vx, vy: x**3),
    "x^2*y": ("x^2*y", lambda x, y, vx, vy: x * x * y),
    "x*y^2": ("x*y^2", lambda x, y, vx, vy: x * y * y),
    "y^3": ("y^3", lambda x, y, vx, vy: y**3),
    "|v|*vx": ("sqrt(vx^2+vy^2)*vx", lambda x, y, vx, vy: _speed(vx, vy) * vx),
    "|v|*vy": ("sqrt(vx^2+vy^2)*vy", lambda x, y, vx, vy: _speed(vx, vy) * vy),
    "vx^2": ("vx^2", lambda x, y, vx, vy: vx * vx),
    "vx*vy": ("vx*vy", lambda x, y, vx, vy: vx * vy),
    "vy^2": ("vy^2", lambda x, y, vx, vy: vy * vy),
}


def _sg_filters(window: int, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares quadratic filters over ``window`` samples: position, velocity,
    acceleration at the centre."""
    m = window // 2
    tau = np.arange(-m, m + 1) * h
    a = np.column_stack([np.ones_like(tau), tau, tau * tau])
    p = np.linalg.pinv(a)
    return p[0], p[1], 2.0 * p[2]


def free_flight_accelerations(
    trajectory: pl.DataFrame, model: Any, *, window: int = 7, margin: float = 2e-4
) -> pl.DataFrame:
    """Positions, velocities and accelerations of the balls in free flight: one row per
    kept window centre with ``time``, ``ball``, ``x``, ``y`` (m), ``vx``, ``vy`` (m/s),
    ``ax``, ``ay`` (m/s², measured). See the module docstring for the contact test."""
    if not isinstance(trajectory, pl.DataFrame):
        raise invalid(
            "trajectory", type(trajectory).__name__, "must be a polars DataFrame with time, ball, x, y"
        )
    for c in ("time", "ball", "x", "y"):
        if c not in trajectory.columns:
            raise invalid(
                "trajectory", c, f"the column `{c}` is missing (has: {', '.join(trajectory.columns)})"
            )
    if isinstance(window, bool) or not isinstance(window, int) or window < 3 or window % 2 == 0:
        raise invalid("window", window, "must be an odd integer >= 3 (samples per local fit)")
    t = trajectory.select("time", "ball", "x", "y").sort("time", "ball")
    times = np.unique(t["time"].to_numpy())
    balls = np.unique(t["ball"].to_numpy())
    nt, nb = times.size, balls.size
    if t.height != nt * nb:
        raise invalid(
            "trajectory", t.height, f"every ball needs a position at every time ({nt} times × {nb} balls)"
        )
    if nt < window:
        raise invalid("trajectory", nt, f"needs at least window = {window} samples per ball")
    dts = np.diff(times)
    h = float(np.median(dts))
    if not np.allclose(dts, h, rtol=1e-3, atol=1e-12):
        raise invalid("trajectory", "time", "samples must be evenly spaced in time")
    X = t["x"].to_numpy().reshape(nt, nb)
    Y = t["y"].to_numpy().reshape(nt, nb)
    R = model.ball_radius
    Rv = model.vial_radius
    fp, fv, fa = _sg_filters(window, h)
    wx = sliding_window_view(X, window, axis=0)  # (nt - w + 1, nb, w)
    wy = sliding_window_view(Y, window, axis=0)
    px, py = wx @ fp, wy @ fp
    vx, vy = wx @ fv, wy @ fv
    ax, ay = wx @ fa, wy @ fa
    # Clearance at every sample: wall and other balls.
    wall_gap = (Rv - R) - np.sqrt(X * X + Y * Y)
    dx = X[:, :, None] - X[:, None, :]
    dy = Y[:, :, None] - Y[:, None, :]
    d = np.sqrt(dx * dx + dy * dy)
    idx = np.arange(nb)
    d[:, idx, idx] = np.inf
    ball_gap = d.min(axis=2) - 2.0 * R
    gap = np.minimum(wall_gap, ball_gap)
    # Distance travelled per sample interval (from neighbouring positions).
    step = np.zeros_like(X)
    step[1:] = np.sqrt(np.diff(X, axis=0) ** 2 + np.diff(Y, axis=0) ** 2)
    step[:-1] = np.maximum(step[:-1], step[1:])
    clear = gap - (margin + 2.0 * step)
    ok = sliding_window_view(clear, window, axis=0).min(axis=2) > 0.0  # (nt - w + 1, nb)
    m = window // 2
    tc = times[m : nt - m]
    ti, bi = np.nonzero(ok)
    return pl.DataFrame(
        {
            "time": tc[ti],
            "ball": balls[bi],
            "x": px[ti, bi],
            "y": py[ti, bi],
            "vx": vx[ti, bi],
            "vy": vy[ti, bi],
            "ax": ax[ti, bi],
            "ay": ay[ti, bi],
        }
    )


def running_arm_speed(model: Any) -> float:
    """The arm speed Ω (rad/s) the model runs at once spun up (its ``mill_speed_factor``
    included), from the engine's resolved model."""
    return float(_core.running_speeds(model)[0])


def model_acceleration(
    model: Any,
    x: np.ndarray,
    y: np.ndarray,
    vx: np.ndarray,
    vy: np.ndarray,
    t: np.ndarray | None = None,
    spin: np.ndarray | None = None,
    *,
    body_only: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """The model's acceleration (m/s²) of a free ball at (x, y) with velocity (vx, vy),
    ``spin`` (rad/s; default 0) and time ``t`` (s; default 0) in the vial frame: the
    pseudo-forces and the model's body effects and body expressions, computed by the
    engine's own code (``_core.free_flight_acceleration``; module docstring). With
    ``body_only``, the body effects' part alone."""
    zero = np.zeros(())
    arrays = np.broadcast_arrays(
        *(
            np.asarray(a, dtype=float)
            for a in (x, y, vx, vy, zero if spin is None else spin, zero if t is None else t)
        )
    )
    shape = arrays[0].shape
    flat = [np.ascontiguousarray(a.ravel()) for a in arrays]
    ax, ay = _core.free_flight_acceleration(model, *flat, body_only)
    return ax.reshape(shape), ay.reshape(shape)


@dataclass(eq=False)
class Regression:
    """The result of :func:`regress`: the terms found for each component of the missing
    body force per unit mass (m/s²)."""

    terms: dict[str, dict[str, tuple[float, float]]]
    """``{"ax": {term: (coefficient, standard error)}, "ay": {...}}``: the kept terms."""
    samples: pl.DataFrame = field(repr=False)
    """The free-flight samples used: positions, velocities, measured and model
    accelerations, residuals ``rx``, ``ry`` (m/s²)."""
    n_samples: int
    n_outliers: int
    residual_rms: dict[str, float]
    """RMS of the residual acceleration before the fit, per component (m/s²)."""
    remaining_rms: dict[str, float]
    """RMS after subtracting the terms found (m/s²)."""
    threshold: float

    def expression(self) -> dict[str, str]:
        """The force as expression text for :meth:`pmill_rs.Model.with_expression`:
        ``{"fx": "mass*(...)", "fy": "mass*(...)"}`` ("0" for a component without terms)."""
        out = {}
        for comp, key in (("ax", "fx"), ("ay", "fy")):
            parts = [
                f"({c:.6g})*{LIBRARY[t][0]}" if t != "1" else f"({c:.6g})"
                for t, (c, _) in self.terms[comp].items()
            ]
            out[key] = "mass*(" + " + ".join(parts) + ")" if parts else "0"
        return out

    def add_to(self, model: Any, name: str = "found") -> Any:
        """``model`` with the found force added as an expression body effect."""
        e = self.expression()
        return model.with_expression(name, fx=e["fx"], fy=e["fy"])

    @property
    def found(self) -> bool:
        """Whether any term was kept."""
        return any(self.terms[c] for c in self.terms)

    def summary(self) -> str:
        lines = [
            f"trajectory regression: {self.n_samples} free-flight samples ({self.n_outliers} outliers cut), "
            f"STLSQ threshold {self.threshold:g}"
        ]
        for comp in ("ax", "ay"):
            lines.append(
                f"  residual {comp}: RMS {self.residual_rms[comp]:.3g} m/s² → "
                f"{self.remaining_rms[comp]:.3g} m/s² after the terms found"
            )
            if not self.terms[comp]:
                lines.append("    no term")
            for t, (c, e) in self.terms[comp].items():
                lines.append(f"    {c:+.5g} ± {e:.2g} × {t}")
        e = self.expression()
        lines.append(f"  as an expression effect: fx = {e['fx']}, fy = {e['fy']}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()


def _stlsq(
    theta: np.ndarray, target: np.ndarray, threshold: float, floor: float = 0.0, max_iter: int = 20
) -> tuple[np.ndarray, np.ndarray]:
    """Sequentially thresholded least squares: a term stays while its contribution's RMS
    is at least ``threshold`` × max(RMS of the target, ``floor``). Returns (coefficients,
    kept mask)."""
    scale = np.sqrt(np.mean(theta * theta, axis=0))
    scale[scale == 0] = 1.0
    a = theta / scale
    keep = np.ones(theta.shape[1], dtype=bool)
    ref = max(math.sqrt(float(np.mean(target * target))), floor) or 1.0
    coef = np.zeros(theta.shape[1])
    for _ in range(max_iter):
        if not keep.any():
            break
        c, *_ = np.linalg.lstsq(a[:, keep], target, rcond=None)
        full = np.zeros(theta.shape[1])
        full[keep] = c
        new = keep & (np.abs(full) >= threshold * ref)
        coef = full
        if np.array_equal(new, keep):
            break
        keep = new
    coef = np.zeros(theta.shape[1])
    if keep.any():
        c, *_ = np.linalg.lstsq(a[:, keep], target, rcond=None)
        coef[keep] = c
    return coef / scale, keep


def regress(
    trajectory: pl.DataFrame,
    model: Any,
    *,
    library: dict[str, tuple[str, Callable[..., np.ndarray]]] | None = None,
    threshold: float = 0.1,
    window: int = 7,
    margin: float = 2e-4,
) -> Regression:
    """Residual accelerations of the balls in free flight (measured − ``model``'s) regressed
    on ``library`` (default :data:`LIBRARY`) by STLSQ with ``threshold`` (a term is kept
    if its contribution's RMS is at least that fraction of the residual's RMS). See the
    module docstring."""
    lib = LIBRARY if library is None else library
    ff = free_flight_accelerations(trajectory, model, window=window, margin=margin)
    if ff.height < 3 * len(lib):
        raise invalid(
            "trajectory",
            ff.height,
            f"too few free-flight samples for {len(lib)} library terms: record longer or at a higher rate",
        )
    x, y, vx, vy = (ff[c].to_numpy() for c in ("x", "y", "vx", "vy"))
    mx, my = model_acceleration(model, x, y, vx, vy, ff["time"].to_numpy())
    rx, ry = ff["ax"].to_numpy() - mx, ff["ay"].to_numpy() - my
    # Robust cut: missed contacts give huge accelerations.
    keep = np.ones(rx.size, dtype=bool)
    for r in (rx, ry):
        med = np.median(r)
        mad = np.median(np.abs(r - med)) * 1.4826 or np.std(r) or 1.0
        keep &= np.abs(r - med) <= 6.0 * mad + 1e-9
    theta = np.column_stack([f(x, y, vx, vy) for _, f in lib.values()])[keep]
    # Residuals below 0.1 % of the model's own acceleration are discretisation, not physics.
    floor = 1e-3 * float(np.sqrt(np.mean(mx[keep] ** 2 + my[keep] ** 2)))
    names = list(lib)
    terms: dict[str, dict[str, tuple[float, float]]] = {}
    remaining: dict[str, float] = {}
    before: dict[str, float] = {}
    for comp, r in (("ax", rx[keep]), ("ay", ry[keep])):
        coef, k = _stlsq(theta, r, threshold, floor)
        fit = theta @ coef
        res = r - fit
        before[comp] = float(np.sqrt(np.mean(r * r)))
        remaining[comp] = float(np.sqrt(np.mean(res * res)))
        out: dict[str, tuple[float, float]] = {}
        if k.any():
            a = theta[:, k]
            dof = max(a.shape[0] - a.shape[1], 1)
            s2 = float(res @ res) / dof
            try:
                cov = np.linalg.inv(a.T @ a) * s2
                errs = np.sqrt(np.clip(np.diag(cov), 0, None))
            except np.linalg.LinAlgError:
                errs = np.full(a.shape[1], math.nan)
            for name, c, e in zip([n for n, kk in zip(names, k) if kk], coef[k], errs):
                out[name] = (float(c), float(e))
        terms[comp] = out
    samples = ff.filter(pl.Series(keep)).with_columns(
        pl.Series("model_ax", mx[keep]),
        pl.Series("model_ay", my[keep]),
        pl.Series("rx", rx[keep]),
        pl.Series("ry", ry[keep]),
    )
    return Regression(
        terms=terms,
        samples=samples,
        n_samples=int(keep.sum()),
        n_outliers=int((~keep).sum()),
        residual_rms=before,
        remaining_rms=remaining,
        threshold=float(threshold),
    )
