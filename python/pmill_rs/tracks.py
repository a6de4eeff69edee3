"""Camera tracks as measurements: the missing body force of balls in free flight, found by
weak-form sparse regression, robust to tracking noise.

>>> from pmill_rs import synthetic, tracks
>>> model = pmill_rs.Model.paper(n_balls=8)
>>> tr = synthetic.trajectory(model, lambda m: m.with_expression(
...     "drag", fx="-c*ux", fy="-c*uy", c=0.02), position_noise=20e-6)      # doctest: +SKIP
>>> fit = tracks.regress(tr, model)                                        # doctest: +SKIP
>>> print(fit); model2 = fit.add_to(model)                                 # doctest: +SKIP

Tracks
    A table of ball positions over time as a high-speed camera gives them through a
    transparent lid (5–10 kHz, tracking noise of tens of µm): ``time`` (s), ``ball``,
    ``x``, ``y`` (m) in the vial frame (origin at the vial centre, axes turning with the
    arm, +x away from the mill axis), optionally ``spin`` (rad/s, marked balls; the spin
    terms of the library need it) and the condition columns ``n_balls`` and ``rpm``: a
    table holding several fillings or speeds is regressed with one force law for all,
    each condition against the model with its own ball count and speed.

Why the weak form
    Differentiating noisy positions twice amplifies the noise by 1/h²: at 10 kHz and 20 µm
    a pointwise acceleration carries hundreds of m/s² of noise, against missing forces of
    a few m/s² (1–10 % of the centrifugal acceleration). Instead each free flight is cut
    into windows of ``window`` seconds, and the equation of motion is integrated against
    a smooth test function φ(t) = (1 − s²)⁴ (s from −1 to 1 over the window), which
    vanishes with its first three derivatives at the window's ends. Integrating by parts
    twice moves both time derivatives onto φ:

        ∫ φ ẍ dt = ∫ φ̈ x dt,     ∫ φ ẋ dt = −∫ φ' x dt,

    so positions are never differentiated. Per window and component, divided by ∫ φ dt
    (so every row is an acceleration, m/s²):

        ⟨a⟩_φ − ⟨a_model⟩_φ = Σ_k ξ_k ⟨θ_k⟩_φ

    The model's pseudo-forces in the arm frame, Ω² (r + L e_x) − 2 Ω ẑ × v (Ω the arm
    speed, L the arm radius), are affine in the state, a₀ + J_r r + J_v v, and enter
    exactly through the identities above; the map (a₀, J_r, J_v) is read from the
    engine's own frame terms (``_core.frame_map``), never re-derived here. The model's own
    body effects (``viscous_drag``, ``floor_friction``, expression effects) and the
    library terms θ_k are evaluated on states smoothed by a local quadratic fit over
    ``smooth`` samples (first derivative only) and integrated against φ, which averages
    their noise further.

Free flights
    A sample is free when the smoothed centre is clear of the wall and of every other ball
    by ``margin`` plus twice the distance travelled in one sample interval; windows lie
    wholly inside runs of free samples of one ball, ``stride`` apart.

Library (:data:`LIBRARY`)
    Vector fields with one coefficient each, named in the physics' terms: a constant force
    ``e_x``, ``e_y``; position fields ``r`` (radial), ``z×r`` (swirl), ``saddle`` (y, x)
    and ``saddle'`` (x, −y) — these four span every linear field of the position — and
    ``|r|²r``; the velocity relative to the vial's floor and air u = v − ω_rel ẑ × r
    (ω_rel = (k − 1) Ω the vial's spin in the arm frame, k the speed ratio): ``u`` (linear
    drag), ``z×u`` (a Coriolis-like force; a mis-set arm speed shows here), ``|u|u``
    (quadratic drag), ``|u|z×u``; with a ``spin`` column, ``spin*z×u`` (Magnus-like) and
    ``spin*u``. A coefficient ξ is the force per unit mass per unit of its field (SI).

Selection and errors
    Rows of one flight are correlated (the windows overlap, and a flight is one
    trajectory): every standard error is cluster-robust over flights (the sandwich
    estimator). A term is kept by sequential thresholding when its t-ratio is at least
    ``t_min`` and its contribution's RMS is at least ``floor`` × the RMS of the model's own
    acceleration (below that a residual is the integrator's or the clock's, not physics).
    The selection is repeated on ``bags`` bootstrap resamples of the flights (bagging, as
    ensemble SINDy): a term's inclusion probability is the fraction of bags keeping it,
    and the terms with inclusion ≥ 0.5 are refitted on all flights for the coefficients
    and their cluster-robust errors.

:func:`pointwise_baseline` regresses the same library on pointwise second differences of
the same tracks, for comparison (``benches/tracks_bench.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np
import polars as pl

from .errors import invalid

__all__ = ["LIBRARY", "TrackRegression", "regress", "weak_rows", "pointwise_baseline"]

#: Fewest samples per window: the test function and its second derivative must be resolved.
MIN_WINDOW_SAMPLES = 9
#: Default window lengths (s): short ones keep short flights, long ones give the quietest
#: rows (a row's noise falls as the window's length to the −5/2).
WINDOWS = (3e-3, 4e-3, 6e-3, 8e-3, 11e-3, 15e-3)

Field = Callable[[dict[str, np.ndarray]], tuple[np.ndarray, np.ndarray]]


def _mag(ax: np.ndarray, ay: np.ndarray) -> np.ndarray:
    return np.sqrt(ax * ax + ay * ay)


#: Library terms: name -> (needs spin, (fx, fy) as expression text in the body variables
#: without the mass, field of the state arrays x, y, ux, uy, spin).
LIBRARY: dict[str, tuple[bool, tuple[str, str], Field]] = {
    "e_x": (False, ("1", "0"), lambda s: (np.ones_like(s["x"]), np.zeros_like(s["x"]))),
    "e_y": (False, ("0", "1"), lambda s: (np.zeros_like(s["x"]), np.ones_like(s["x"]))),
    "r": (False, ("x", "y"), lambda s: (s["x"], s["y"])),
    "z×r": (False, ("-y", "x"), lambda s: (-s["y"], s["x"])),
    "saddle": (False, ("y", "x"), lambda s: (s["y"], s["x"])),
    "saddle'": (False, ("x", "-y"), lambda s: (s["x"], -s["y"])),
    "|r|²r": (
        False,
        ("(x^2+y^2)*x", "(x^2+y^2)*y"),
        lambda s: ((s["x"] ** 2 + s["y"] ** 2) * s["x"], (s["x"] ** 2 + s["y"] ** 2) * s["y"]),
    ),
    "u": (False, ("ux", "uy"), lambda s: (s["ux"], s["uy"])),
    "z×u": (False, ("-uy", "ux"), lambda s: (-s["uy"], s["ux"])),
    "|u|u": (
        False,
        ("sqrt(ux^2+uy^2)*ux", "sqrt(ux^2+uy^2)*uy"),
        lambda s: (_mag(s["ux"], s["uy"]) * s["ux"], _mag(s["ux"], s["uy"]) * s["uy"]),
    ),
    "|u|z×u": (
        False,
        ("-sqrt(ux^2+uy^2)*uy", "sqrt(ux^2+uy^2)*ux"),
        lambda s: (-_mag(s["ux"], s["uy"]) * s["uy"], _mag(s["ux"], s["uy"]) * s["ux"]),
    ),
    "spin*z×u": (True, ("-spin*uy", "spin*ux"), lambda s: (-s["spin"] * s["uy"], s["spin"] * s["ux"])),
    "spin*u": (True, ("spin*ux", "spin*uy"), lambda s: (s["spin"] * s["ux"], s["spin"] * s["uy"])),
}


#: Library terms a change of the arm speed Ω produces in the vial frame: δa = 2Ω δΩ (r + L
#: e_x) − 2 δΩ ẑ × v, and ẑ × v = ẑ × u − ω_rel r. On tracks alone a force of this shape
#: cannot be told from a mis-set mill speed; :func:`observables` reads it as the speed.
PSEUDO_TERMS = frozenset({"e_x", "r", "z×u"})


def _check_tracks(tracks: Any) -> pl.DataFrame:
    if not isinstance(tracks, pl.DataFrame):
        raise invalid(
            "tracks", type(tracks).__name__, "must be a polars DataFrame with columns time, ball, x, y"
        )
    for c in ("time", "ball", "x", "y"):
        if c not in tracks.columns:
            raise invalid("tracks", c, f"the column `{c}` is missing (has: {', '.join(tracks.columns)})")
    if tracks.height == 0:
        raise invalid("tracks", 0, "holds no rows")
    for c in [c for c in ("time", "x", "y", "spin") if c in tracks.columns]:
        v = tracks[c].cast(pl.Float64, strict=False)
        bad = int(v.is_null().sum()) + int((~v.fill_null(0.0).is_finite()).sum())
        if bad:
            raise invalid(
                f"tracks.{c}",
                f"{bad} missing, NaN or infinite values",
                "must be finite numbers in every row (drop the frames a tracker lost)",
            )
    return tracks


def _conditions(tracks: pl.DataFrame) -> list[tuple[dict[str, Any], pl.DataFrame]]:
    keys: list[str] = [c for c in ("n_balls", "rpm") if c in tracks.columns]
    if not keys:
        return [({}, tracks)]
    out = []
    for part in tracks.partition_by(keys, maintain_order=True):
        out.append(({k: part[k][0] for k in keys}, part))
    return out


def _grid(part: pl.DataFrame, what: str) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray], float]:
    """Times, balls and per-column (time × ball) arrays of one condition; checks order,
    duplicates, completeness and even sampling."""
    dup = part.select("time", "ball").is_duplicated()
    if dup.any():
        r = part.filter(dup).row(0, named=True)
        raise invalid(
            f"tracks{what}",
            f"duplicate (time, ball) = ({r['time']}, {r['ball']})",
            "must hold one position per ball per frame",
        )
    for b, g in part.group_by("ball", maintain_order=True):
        t = g["time"].to_numpy()
        if t.size > 1 and not np.all(np.diff(t) > 0):
            k = int(np.argmin(np.diff(t) > 0))
            raise invalid(
                f"tracks{what}",
                f"ball {b[0]}: time {t[k + 1]} after {t[k]}",
                "times must increase within each ball's track (sort by ball, time)",
            )
    part = part.sort("time", "ball")
    times = np.unique(part["time"].to_numpy().astype(float))
    balls = np.unique(part["ball"].to_numpy())
    nt, nb = times.size, balls.size
    if part.height != nt * nb:
        raise invalid(
            f"tracks{what}",
            part.height,
            f"every ball needs a position at every frame ({nt} frames × {nb} balls = {nt * nb} rows)",
        )
    if nt < 3:
        raise invalid(f"tracks{what}", nt, "needs at least 3 frames")
    dts = np.diff(times)
    h = float(np.median(dts))
    if not np.allclose(dts, h, rtol=1e-3, atol=1e-9 * h):
        raise invalid(f"tracks{what}", "time", "frames must be evenly spaced in time")
    cols: dict[str, np.ndarray] = {
        c: part[c].cast(pl.Float64).to_numpy().reshape(nt, nb)
        for c in ("x", "y", "spin")
        if c in part.columns
    }
    return times, balls, cols, h


def _windows(window: Any) -> tuple[float, ...]:
    ws = (
        (window,)
        if isinstance(window, (int, float)) and not isinstance(window, bool)
        else tuple(window)
        if isinstance(window, (tuple, list))
        else None
    )
    if not ws or any(
        isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w) or w <= 0 for w in ws
    ):
        raise invalid("window", window, "must be a duration > 0 (s) or a non-empty tuple of them")
    return tuple(sorted(float(w) for w in ws))


def _gaps(x: np.ndarray, y: np.ndarray, R: float, Rv: float) -> tuple[np.ndarray, np.ndarray]:
    """(time × ball) gap of each centre to the wall-contact circle R_v − R (m, > 0 inside),
    and (time × ball × ball) centre distances (∞ on the diagonal)."""
    wall_gap = (Rv - R) - np.sqrt(x * x + y * y)
    d = np.sqrt((x[:, :, None] - x[:, None, :]) ** 2 + (y[:, :, None] - y[:, None, :]) ** 2)
    idx = np.arange(x.shape[1])
    d[:, idx, idx] = np.inf
    return wall_gap, d


def _free(
    x: np.ndarray, y: np.ndarray, vx: np.ndarray, vy: np.ndarray, R: float, Rv: float, margin: float, h: float
) -> np.ndarray:
    """(time × ball) whether a centre is clear of the wall and of every other ball by
    ``margin`` plus twice the distance it travels in one frame (no contact can hide
    between two frames)."""
    wall_gap, d = _gaps(x, y, R, Rv)
    return np.minimum(wall_gap, d.min(axis=2) - 2.0 * R) > margin + 2.0 * np.sqrt(vx * vx + vy * vy) * h


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of each run of True in a 1-D mask: one free flight each."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


@dataclass(frozen=True)
class _FrameMap:
    """The model's frame terms at speed, a = a0 + jr r + jv v (:func:`_frame_map`)."""

    a0: np.ndarray
    jr: np.ndarray
    jv: np.ndarray
    omega: float
    """The arm speed Ω (rad/s) the map is for: the position part (a0, jr: centrifugal)
    scales as Ω², the velocity part (jv: Coriolis) as Ω."""
    wall_speed: float
    """ω_rel: the wall's speed in the arm frame, (k − 1) Ω (rad/s)."""

    def centrifugal(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The position part a0 + J_r r (m/s²)."""
        return self.a0[0] + self.jr[0, 0] * x + self.jr[0, 1] * y, self.a0[1] + self.jr[1, 0] * x + self.jr[
            1, 1
        ] * y

    def coriolis(self, vx: np.ndarray, vy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The velocity part J_v v (m/s²)."""
        return self.jv[0, 0] * vx + self.jv[0, 1] * vy, self.jv[1, 0] * vx + self.jv[1, 1] * vy


def _frame_map(model: Any) -> _FrameMap:
    """The frame terms of ``model`` at the speed it runs at (a ``mill_speed_factor`` effect
    included), from the engine."""
    from . import _core

    a0, jr, jv = _core.frame_map(model)
    omega, w_rel = _core.running_speeds(model)
    return _FrameMap(np.asarray(a0), np.asarray(jr), np.asarray(jv), float(omega), float(w_rel))


def _centrifugal_rms(x: np.ndarray, y: np.ndarray, frame: _FrameMap) -> float:
    """RMS per component of the model's centrifugal acceleration a0 + J_r r (m/s²) at the
    samples, as the rows are."""
    cx, cy = frame.centrifugal(x, y)
    return float(np.sqrt(0.5 * np.mean(cx**2 + cy**2)))


def _noise_amplification(phi: np.ndarray, d1: np.ndarray, d2: np.ndarray, frame: _FrameMap) -> float:
    """Variance of a window's row per unit variance of white position noise, mean of x
    and y: the row is Σ_i (φ̈_i I − φ_i J_r + φ'_i J_v) r_i / ∫φ (integration by parts of
    a − J_r r − J_v v), so its variance is σ² Σ_i |that matrix|² / (∫φ)² per row."""
    eye = np.eye(2)
    m = d2[:, None, None] * eye - phi[:, None, None] * frame.jr + d1[:, None, None] * frame.jv
    return float(0.5 * np.sum(m * m)) / float(phi.sum()) ** 2


def _sg(window: int, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares quadratic filters over ``window`` samples: position and velocity at the centre."""
    m = window // 2
    tau = np.arange(-m, m + 1) * h
    p = np.linalg.pinv(np.column_stack([np.ones_like(tau), tau, tau * tau]))
    return p[0], p[1]


def _smooth(a: np.ndarray, window: int, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Smoothed value and first derivative along axis 0 (edges: the nearest full window)."""
    from numpy.lib.stride_tricks import sliding_window_view

    fp, fv = _sg(window, h)
    w = sliding_window_view(a, window, axis=0)
    p, v = w @ fp, w @ fv
    m = window // 2
    pad = lambda z: np.concatenate([np.repeat(z[:1], m, axis=0), z, np.repeat(z[-1:], m, axis=0)], axis=0)  # noqa: E731
    return pad(p), pad(v)


#: Power p of the test function (1 − s²)^p.
TEST_POWER = 2


def _test_function(n: int, h: float, p: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """φ, φ', φ'' (time derivatives) of (1 − s²)^p sampled at ``n`` points over a window of
    (n − 1) h, times the quadrature weight h."""
    p = TEST_POWER if p is None else p
    s = np.linspace(-1.0, 1.0, n)
    q = 1.0 - s * s
    c = 2.0 / ((n - 1) * h)  # ds/dt
    phi = q**p * h
    d1 = -2.0 * p * s * q ** (p - 1) * c * h
    d2 = (-2.0 * p * q ** (p - 1) + 4.0 * p * (p - 1) * s * s * q ** (p - 2)) * c * c * h
    # The sums stand for integrals; their small quadrature errors would multiply the
    # position itself (centimetres), not its change over the window: a relative 1e-4 in
    # Σ φ̈ h (≈ 0) is tens of m/s² at |r| = 2 cm. The weights are therefore made exact for
    # polynomials of degree ≤ 2 (least-norm correction of their moments): Σ φ̈ τᵏ h equals
    # ∫ φ̈ τᵏ dt = 0, 0, 2∫φ for k = 0, 1, 2, and Σ φ' τᵏ h equals 0, −∫φ for k = 0, 1.
    tau = (np.arange(n) - (n - 1) / 2) * h
    norm = phi.sum()
    for w, a, target in (
        (d2, np.column_stack([np.ones(n), tau, tau * tau]), np.array([0.0, 0.0, 2.0 * norm])),
        (d1, np.column_stack([np.ones(n), tau]), np.array([0.0, -norm])),
    ):
        w -= a @ np.linalg.solve(a.T @ a, a.T @ w - target)
    return phi, d1, d2


@dataclass
class _Rows:
    """Weak-form equations: two rows (x, y) per window."""

    lhs: np.ndarray
    theta: np.ndarray
    flight: np.ndarray
    weight: np.ndarray
    """Relative inverse noise variance of each row (its window's noise amplification)."""
    pseudo: np.ndarray
    """Per row (⟨a⟩ − ⟨model body effects⟩, C, K): the model's pseudo-forces at its arm
    speed Ω₀ split into the position part C = ⟨a₀ + J_r r⟩ (centrifugal, ∝ Ω²) and the
    velocity part K = ⟨J_v v⟩ (Coriolis, ∝ Ω), both from positions alone, so ``lhs`` =
    first − C − K; :func:`arm_speed` fits the ratio s = Ω / Ω₀ in first − s² C − s K."""
    arm_speeds: tuple[float, ...]
    """Ω₀ (rad/s) of each condition's model, in the order of the conditions."""
    model_scale: float
    names: list[str]
    n_windows: int
    n_flights: int


def _extra_acceleration(
    model: Any, x: np.ndarray, y: np.ndarray, vx: np.ndarray, vy: np.ndarray, t: np.ndarray, spin: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The model's body-effect acceleration (beyond the pseudo-forces) of a free ball."""
    from .trajectory import model_acceleration

    return model_acceleration(model, x, y, vx, vy, t, spin, body_only=True)


def weak_rows(
    tracks: pl.DataFrame,
    model: Any,
    *,
    window: float | tuple[float, ...] = WINDOWS,
    stride: float = 0.25,
    smooth: int = 7,
    margin: float = 2e-4,
    library: dict[str, tuple[bool, tuple[str, str], Field]] | None = None,
) -> _Rows:
    """The weak-form equations of every free-flight window of ``tracks`` against ``model``
    (see the module docstring): left-hand sides (m/s²), library columns, flight ids."""
    from ._core import Model

    if not isinstance(model, Model):
        raise invalid("model", type(model).__name__, "must be a pmill_rs.Model")
    tracks = _check_tracks(tracks)
    windows = _windows(window)
    for name, v in (("margin", margin), ("stride", stride)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise invalid(
                name,
                v,
                "must be a finite number > 0"
                + (" (m)" if name == "margin" else " (a fraction of the window)"),
            )
    if isinstance(smooth, bool) or not isinstance(smooth, int) or smooth < 3 or smooth % 2 == 0:
        raise invalid("smooth", smooth, "must be an odd integer >= 3 (samples per local fit)")
    lib = dict(LIBRARY if library is None else library)
    has_spin = "spin" in tracks.columns
    if not has_spin:
        lib = {k: v for k, v in lib.items() if not v[0]}
    names = list(lib)
    lhs_parts: list[np.ndarray] = []
    theta_parts: list[np.ndarray] = []
    flights: list[np.ndarray] = []
    weights: list[np.ndarray] = []
    pseudo: list[np.ndarray] = []
    arm_speeds: list[float] = []
    scales: list[float] = []
    flight_id = 0
    n_windows = 0
    for cond, part in _conditions(tracks):
        what = "".join(f"[{k}={v}]" for k, v in cond.items())
        m = _condition_model(model, cond)
        times, balls, cols, h = _grid(part, what)
        shortest = min(windows)
        n_short = int(round(shortest / h)) + 1
        if n_short < MIN_WINDOW_SAMPLES:
            raise invalid(
                f"tracks{what}",
                f"{1.0 / h:.4g} Hz",
                f"is too low a frame rate for windows of {shortest:g} s: a window needs >= {MIN_WINDOW_SAMPLES} frames ({(MIN_WINDOW_SAMPLES - 1) / shortest:.4g} Hz), or pass longer windows",
            )
        if times.size < max(n_short, smooth):
            raise invalid(
                f"tracks{what}",
                times.size,
                f"needs at least {max(n_short, smooth)} frames for windows of {shortest:g} s",
            )
        X, Y = cols["x"], cols["y"]
        xs, vx = _smooth(X, smooth, h)
        ys, vy = _smooth(Y, smooth, h)
        spin = _smooth(cols["spin"], smooth, h)[0] if has_spin else np.zeros_like(X)
        R, Rv = float(m.ball_radius), float(m.vial_radius)
        frame = _frame_map(m)
        w_rel = frame.wall_speed
        arm_speeds.append(frame.omega)
        free = _free(xs, ys, vx, vy, R, Rv, margin, h)  # clearance of the smoothed centres
        tt = np.broadcast_to(times[:, None], X.shape)
        ex, ey = _extra_acceleration(m, xs, ys, vx, vy, tt, spin)
        ux, uy = vx + w_rel * ys, vy - w_rel * xs
        state = {"x": xs, "y": ys, "ux": ux, "uy": uy, "spin": spin}
        fields = [lib[k][2](state) for k in names]
        # Per window length: the test function and the noise amplification of its rows.
        kernels = []
        for win in windows:
            nw = int(round(win / h)) + 1
            phi, d1, d2 = _test_function(nw, h)
            norm = float(phi.sum())
            amp2 = _noise_amplification(phi, d1, d2, frame)
            kernels.append((nw, max(1, int(round(stride * (nw - 1)))), phi, d1, d2, norm, 1.0 / amp2))
        scales.append(_centrifugal_rms(xs, ys, frame))
        for b in range(balls.size):
            for start, stop in _runs(free[:, b]):
                used = False
                for nw, step_w, phi, d1, d2, norm, wt in kernels:
                    starts = np.arange(start, stop - nw + 1, step_w)
                    if starts.size == 0:
                        continue
                    ix = starts[:, None] + np.arange(nw)[None, :]  # (windows, nw)
                    xw, yw = X[ix, b], Y[ix, b]
                    # ⟨a⟩ − ⟨pseudo⟩ exactly (integration by parts: ⟨r⟩ = r·φ/∫φ,
                    # ⟨v⟩ = −r·φ'/∫φ), − ⟨model body effects⟩.
                    a0x = (xw @ d2 - ex[ix, b] @ phi) / norm
                    a0y = (yw @ d2 - ey[ix, b] @ phi) / norm
                    rx, ry = (xw @ phi) / norm, (yw @ phi) / norm
                    ux, uy = -(xw @ d1) / norm, -(yw @ d1) / norm
                    cx, cy = frame.centrifugal(rx, ry)
                    kx, ky = frame.coriolis(ux, uy)
                    lx, ly = a0x - cx - kx, a0y - cy - ky
                    ps = np.empty((2 * starts.size, 3))
                    ps[0::2] = np.column_stack([a0x, cx, kx])
                    ps[1::2] = np.column_stack([a0y, cy, ky])
                    pseudo.append(ps)
                    th = np.empty((2 * starts.size, len(names)))
                    for k, (fx, fy) in enumerate(fields):
                        th[0::2, k] = (fx[ix, b] @ phi) / norm
                        th[1::2, k] = (fy[ix, b] @ phi) / norm
                    lhs = np.empty(2 * starts.size)
                    lhs[0::2], lhs[1::2] = lx, ly
                    lhs_parts.append(lhs)
                    theta_parts.append(th)
                    flights.append(np.full(2 * starts.size, flight_id))
                    weights.append(np.full(2 * starts.size, wt))
                    n_windows += starts.size
                    used = True
                flight_id += int(used)
    if not lhs_parts:
        raise invalid(
            "tracks",
            "no free-flight window",
            f"no ball flies free for a whole window of {min(windows):g} s: record longer, at a higher frame rate, or pass a shorter window",
        )
    wts = np.concatenate(weights)
    return _Rows(
        lhs=np.concatenate(lhs_parts),
        theta=np.vstack(theta_parts),
        flight=np.concatenate(flights),
        weight=wts / wts.max(),
        pseudo=np.vstack(pseudo),
        arm_speeds=tuple(arm_speeds),
        model_scale=float(np.mean(scales)),
        names=names,
        n_windows=n_windows,
        n_flights=flight_id,
    )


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
            f"{s.get('method', 'weak')} track regression: {self.n_windows} windows ({_ms(s.get('window'))}) in {self.n_flights} free flights, {s.get('bags')} bags",
            f"  residual acceleration RMS {self.rms_before:.3g} m/s² → {self.rms_after:.3g} m/s² after the terms found (model's centrifugal RMS {self.model_scale:.3g} m/s²)",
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
        from .trajectory import model_acceleration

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


# ---------------------------------------------------------------------------------------
# Kinematics from tracks


def arm_speed(tracks: pl.DataFrame, model: Any, **rows_kw: Any) -> tuple[float, float]:
    """The arm's angular speed Ω (rad/s) the tracks actually had, with its cluster-robust
    standard error, from the free flights alone: in the arm frame a free ball's
    acceleration is the frame terms, a centrifugal part ∝ Ω² and a Coriolis part ∝ Ω,
    whose weak form (module docstring) at the model's Ω₀ is ⟨a⟩ = C + K with C and K
    integrals of the positions; at Ω = s Ω₀ it is s² C + s K, and s minimises the
    weighted squared misfit (a cubic's real root). ``model`` gives the geometry (L, R, R_v) and its
    own body effects, which are subtracted first; a body force missing from it biases Ω."""
    rows = weak_rows(tracks, model, library={}, **rows_kw)
    if len(set(rows.arm_speeds)) > 1:
        raise invalid(
            "tracks",
            f"arm speeds {sorted(set(rows.arm_speeds))} rad/s",
            "must be of one mill speed for arm_speed: pass one speed's tracks at a time (filter on rpm)",
        )
    a0, C, K = rows.pseudo.T
    w = rows.weight
    # d/ds Σ w (a0 − s² C − s K)² = 0: a cubic in s.
    c3 = 2.0 * np.sum(w * C * C)
    c2 = 3.0 * np.sum(w * C * K)
    c1 = np.sum(w * (K * K - 2.0 * a0 * C))
    c0 = -np.sum(w * a0 * K)
    roots = np.roots([c3, c2, c1, c0])
    real = roots[np.abs(roots.imag) < 1e-9 * np.abs(roots).max()].real
    s = float(real[np.argmin(np.abs(real - 1.0))]) if real.size else 1.0
    # Linearised at the optimum: residual ≈ J δs, J = 2 s C + K.
    sw = np.sqrt(w)
    res = (a0 - s * s * C - s * K) * sw
    jac = ((2.0 * s * C + K) * sw)[:, None]
    _, se, _ = _cluster_fit(jac, res, rows.flight)
    omega0 = rows.arm_speeds[0]
    return s * omega0, float(se[0]) * abs(omega0)


@dataclass(eq=False)
class TrackKinematics:
    """What the tracks say about the mill's motion (:func:`kinematics`); SI units, angles
    in the vial frame turning with the arm (+x away from the mill axis)."""

    arm_speed: tuple[float, float]
    """Ω (rad/s) ± standard error, from the free flights (:func:`arm_speed`)."""
    wall_speed: tuple[float, float] | None
    """The vial wall's angular speed in the arm frame, ω_rel = (k − 1) Ω (rad/s) ±
    standard error, from the balls the wall carries without slip; None without spin, or
    when no condition shows balls carried without slip (:func:`_sticks`: a charge that
    slides on a low-friction wall does not show the wall's speed)."""
    speed_ratio: tuple[float, float] | None
    """k = 1 + ω_rel / Ω ± standard error; None without spin."""
    model_speed_ratio: float
    slip_speed: pl.DataFrame | None
    """Per wall-contact sample: ``time``, ``ball``, ``slip`` (m/s), the contact point's
    speed relative to the wall, in the wall's direction (0 when it sticks); None without spin."""
    departures: pl.DataFrame
    """Counted departures under the rule (:func:`departures`)."""
    impacts: pl.DataFrame
    """Wall impacts ending the flights: ``ball``, ``time``, ``x``, ``y``, ``angle``."""
    slip_factor: tuple[float, float]
    """f_s = 1 − departures per ball per vial revolution (the paper's Eqn 3), ± error."""
    departure_elevation: tuple[float, float]
    """Mean departure point up the wall (deg) ± standard error (:func:`pmill_rs.comparison.departure_angle`)."""
    revolutions: float
    """Vial revolutions the tracks span (at the model's speeds)."""
    not_sticking: list[dict[str, Any]] = field(default_factory=list)
    """Conditions (``n_balls``, ``rpm``) whose wall contacts show no balls carried without
    slip, left out of the wall speed."""

    def summary(self) -> str:
        om, dom = self.arm_speed
        lines = [
            f"track kinematics over {self.revolutions:.3g} vial revolutions:",
            f"  arm speed Ω = {om:.5g} ± {dom:.2g} rad/s ({om * 30 / math.pi:.5g} rpm)",
        ]
        if self.wall_speed is not None and self.speed_ratio is not None:
            lines.append(
                f"  wall speed in the arm frame ω_rel = {self.wall_speed[0]:.5g} ± {self.wall_speed[1]:.2g} rad/s → speed ratio k = {self.speed_ratio[0]:.4f} ± {self.speed_ratio[1]:.2g} (the model has {self.model_speed_ratio:.4f})"
            )
        elif self.not_sticking:
            lines.append(
                "  speed ratio: no ball is carried without slip in these tracks (the charge slides on the wall), so they do not show the wall's speed"
            )
        else:
            lines.append(
                "  speed ratio: needs a spin column (marked balls); from positions alone a rolling ball's lag behind the wall cannot be told from the wall's speed"
            )
        if self.not_sticking and self.wall_speed is not None:
            lines.append(
                "  left out of the wall speed (no ball carried without slip): "
                + ", ".join(", ".join(f"{k} {v:g}" for k, v in c.items()) for c in self.not_sticking)
            )
        if self.slip_speed is not None and self.slip_speed.height:
            sl = self.slip_speed["slip"].to_numpy()
            lines.append(
                f"  wall slip speed: median |slip| {np.median(np.abs(sl)):.3g} m/s, {np.mean(np.abs(sl) < 0.01):.0%} of wall-contact samples sticking (< 1 cm/s)"
            )
        fs, dfs = self.slip_factor
        lines.append(
            f"  {self.departures.height} departures, {self.impacts.height} wall impacts; slip factor {fs:.3g} ± {dfs:.2g}; departure elevation {self.departure_elevation[0]:.3g} ± {self.departure_elevation[1]:.2g} deg"
        )
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()


#: Relative systematic error of the wall speed read from tracks, added to its statistical
#: error: tracking noise widens the sticking contacts' peak into the slipping ones' tail
#: on its slow side, which pulls the peak 0.07–0.27 % slow (mean 0.16 %) on synthetic
#: tracks of this model (N = 6, 10; 250 rpm; 20 µm noise; 12 cases), where the exact
#: velocities read the wall within 0.001 %.
WALL_SPEED_SYSTEMATIC = 0.0025

#: A wall-contact estimate pile-up counts as balls carried without slip when the density
#: within ± width of its densest point is at least this multiple of the mean density within
#: ± 5 widths: sticking contacts all read the wall's own speed (a peak about twice the
#: width of the smoothing noise), slipping ones spread below it. Measured on synthetic
#: tracks (N = 6, 10; 250 rpm; 20 µm): 2.3–2.8 for the paper's wall μ = 0.65, 1.0–1.8 for a
#: wall μ of 0.3, where nothing sticks.
STICK_PEAK = 2.0
#: ... and it holds at least this share of the wall-contact samples.
STICK_SHARE = 0.08


def _sticks(e: np.ndarray, width: float) -> bool:
    """Whether the wall-contact estimates ``e`` (rad/s) show balls carried without slip
    (:data:`STICK_PEAK`, :data:`STICK_SHARE`)."""
    if e.size < 20 or not width > 0:
        return False
    m = _mode(e, width)
    n1 = int(np.sum(np.abs(e - m) <= width))
    n5 = int(np.sum(np.abs(e - m) <= 5.0 * width))
    return n5 > 0 and 5.0 * n1 / n5 >= STICK_PEAK and n1 / e.size >= STICK_SHARE


def _mode(v: np.ndarray, width: float) -> float:
    """The densest point of ``v``: a histogram's peak refined by the mean within ± width
    of it, iterated (a mean-shift with a flat kernel)."""
    if v.size == 0:
        return math.nan
    hist, edges = np.histogram(v, bins=max(10, int((v.max() - v.min()) / width) + 1))
    m = 0.5 * (edges[np.argmax(hist)] + edges[np.argmax(hist) + 1])
    for _ in range(50):
        near = v[np.abs(v - m) <= width]
        if near.size == 0:
            break
        m2 = float(near.mean())
        if abs(m2 - m) < 1e-6 * width:
            break
        m = m2
    return m


def departures(
    tracks: pl.DataFrame,
    model: Any,
    *,
    rule: str | None = "radial",
    contact_tolerance: float = 5e-5,
    smooth: int = 7,
) -> tuple[pl.DataFrame, pl.DataFrame]:
    """Departures and wall impacts in the tracks, counted by the engine's own departure
    counter (``_core.departures_in_tracks``, the code a simulation counts its steps with),
    fed frame by frame with what the tracks show: smoothed centres and velocities, and a
    contact wherever a centre lies within ``contact_tolerance`` (m; tracking noise and
    overlap) of the wall-contact circle R_v − R or of another ball's (2R). ``rule``: a
    counting rule of :data:`pmill_rs.measurements.COUNTING_RULES` (default ``radial``, the
    independent code's: a wall contact arms the ball, a departure is counted when its
    centre then gets deeper than R_v − 2R before the next wall contact), or None for
    ``model``'s own. A ball already in flight when the tracks begin is not counted (its
    wall contact is not in them). The ``flight`` rule needs every ball–ball contact, and at
    10 kHz most (≈ 60 µs) fall between two frames: on tracks it counts about twice what the
    engine counts per step, so the radial rule, which needs only wall contacts, is the one
    to use on tracks (measured: the engine's count minus the flights begun before the first
    frame). Impacts: the first wall contact after each departure.
    Returns (departures, impacts): ``condition``, ``ball``, ``time``, ``x``, ``y``,
    ``angle`` (rad, atan2(y, x) of the departure point / the impact point)."""
    from . import _core
    from . import measurements as _meas

    tracks = _check_tracks(tracks)
    if rule is not None and rule not in _meas.COUNTING_RULES:
        raise invalid("rule", rule, f"must be None (the model's) or one of {', '.join(_meas.COUNTING_RULES)}")
    if (
        isinstance(contact_tolerance, bool)
        or not isinstance(contact_tolerance, (int, float))
        or not math.isfinite(contact_tolerance)
        or contact_tolerance < 0
    ):
        raise invalid("contact_tolerance", contact_tolerance, "must be a finite number >= 0 (m)")
    dep_parts: list[pl.DataFrame] = []
    imp_rows: list[dict[str, Any]] = []
    for ci, (cond, part) in enumerate(_conditions(tracks)):
        m = _condition_model(model, cond)
        if rule is not None:
            m = m.replace(**_meas.COUNTING_RULES[rule])
        times, balls, cols, h = _grid(part, "".join(f"[{k}={v}]" for k, v in cond.items()))
        xs, vx = _smooth(cols["x"], smooth, h)
        ys, vy = _smooth(cols["y"], smooth, h)
        R, Rv = float(m.ball_radius), float(m.vial_radius)
        wall_gap, d = _gaps(xs, ys, R, Rv)
        wall = wall_gap <= contact_tolerance
        contacts = (d <= 2.0 * R + contact_tolerance).sum(axis=2) + wall
        nb = balls.size
        batch = _core.departures_in_tracks(
            m,
            nb,
            np.ascontiguousarray(times, dtype=np.float64),
            np.ascontiguousarray(xs.ravel(), dtype=np.float64),
            np.ascontiguousarray(ys.ravel(), dtype=np.float64),
            np.ascontiguousarray(vx.ravel(), dtype=np.float64),
            np.ascontiguousarray(vy.ravel(), dtype=np.float64),
            np.ascontiguousarray(contacts.ravel(), dtype=np.uint32),
            np.ascontiguousarray(wall.ravel(), dtype=np.bool_),
        )
        dep = pl.DataFrame(batch)
        if dep.height:
            dep = dep.with_columns(
                pl.col("ball")
                .cast(pl.Int64)
                .map_elements(lambda i: int(balls[i]), return_dtype=pl.Int64)
                .alias("ball"),
                pl.lit(ci, dtype=pl.Int64).alias("condition"),
            )
        dep_parts.append(
            dep.select("condition", "ball", "time", "x", "y", "angle")
            if dep.height
            else pl.DataFrame(
                schema={
                    "condition": pl.Int64,
                    "ball": pl.Int64,
                    "time": pl.Float64,
                    "x": pl.Float64,
                    "y": pl.Float64,
                    "angle": pl.Float64,
                }
            )
        )
        # The impact ending each flight: the first wall contact after its departure.
        for row in dep.iter_rows(named=True) if dep.height else []:
            b = int(np.flatnonzero(balls == row["ball"])[0])
            after = np.flatnonzero(
                wall[:, b] & (times > row["time"])
            )  # the departure's time is its last wall contact
            if after.size:
                k = int(after[0])
                imp_rows.append(
                    {
                        "condition": ci,
                        "ball": int(row["ball"]),
                        "time": float(times[k]),
                        "x": float(xs[k, b]),
                        "y": float(ys[k, b]),
                        "angle": math.atan2(ys[k, b], xs[k, b]),
                    }
                )
    schema = {
        "condition": pl.Int64,
        "ball": pl.Int64,
        "time": pl.Float64,
        "x": pl.Float64,
        "y": pl.Float64,
        "angle": pl.Float64,
    }
    deps = pl.concat([p.cast(schema) for p in dep_parts]) if dep_parts else pl.DataFrame(schema=schema)  # type: ignore[arg-type]
    return deps, pl.DataFrame(imp_rows, schema=schema)


def _condition_model(model: Any, cond: dict[str, Any]) -> Any:
    m = model
    if "n_balls" in cond and int(cond["n_balls"]) != model.n_balls:
        m = m.replace(n_balls=int(cond["n_balls"]))
    if "rpm" in cond and float(cond["rpm"]) != model.rpm:
        m = m.replace(rpm=float(cond["rpm"]))
    return m


class _Departures:
    """The two fields :func:`pmill_rs.comparison.departure_angle` reads of a run."""

    def __init__(self, angles: np.ndarray, revolution: np.ndarray) -> None:
        self.departure_angles = angles
        self.departure_revolution = revolution


def kinematics(
    tracks: pl.DataFrame,
    model: Any,
    *,
    rule: str | None = "radial",
    contact_tolerance: float = 5e-5,
    smooth: int = 21,
) -> TrackKinematics:
    """The mill's motion as the tracks show it (:class:`TrackKinematics`): the arm speed
    from the free flights; with a ``spin`` column, the wall's speed from the balls it
    carries without slip — at a sticking contact the contact point moves with the wall,
    θ̇ (R_v − R) + ω_ball R = ω_rel R_v (θ̇ the centre's angular speed about the vial
    centre), so each wall-contact sample gives an estimate and the sticking ones pile up at
    the true value (their densest point, :func:`_mode`) — and hence the speed ratio; the
    wall slip speed; departures, impacts, slip factor and departure elevation under
    ``rule`` (:func:`departures`). ``smooth``: samples of the local fits for the
    velocities at the wall (21 at 10 kHz: 2 ms).

    A body force the model lacks biases the arm speed (a drag leans on the Coriolis term,
    both linear in the velocity) and with it the speed ratio: pass the model with the law
    :func:`regress` found, ``kinematics(tracks, regress(tracks, model).add_to(model))``
    (measured: a drag of 5 /s missing turns k = −1.25 into −1.285; with it, −1.25)."""
    tracks = _check_tracks(tracks)
    om, dom = arm_speed(tracks, model)
    has_spin = "spin" in tracks.columns
    k_model = float(model.speed_ratio)
    est_all: list[np.ndarray] = []
    slip_rows: list[pl.DataFrame] = []
    revs = 0.0
    stick_revs = 0.0
    no_stick: list[dict[str, Any]] = []
    n_ball_revs = 0.0
    rev_of: list[np.ndarray] = []
    deps, imps = departures(tracks, model, rule=rule, contact_tolerance=contact_tolerance)
    for ci, (cond, part) in enumerate(_conditions(tracks)):
        m = _condition_model(model, cond)
        times, balls, cols, h = _grid(part, "")
        period = float(m.revolution_period)
        span = float(times[-1] - times[0] + h)
        revs += span / period
        n_ball_revs += balls.size * span / period
        d = deps.filter(pl.col("condition") == ci)
        rev_of.append(np.floor((d["time"].to_numpy() - times[0]) / period) + 1000 * ci)
        if not has_spin:
            continue
        xs, vx = _smooth(cols["x"], smooth, h)
        ys, vy = _smooth(cols["y"], smooth, h)
        R, Rv = float(m.ball_radius), float(m.vial_radius)
        r2 = xs * xs + ys * ys
        rho = np.sqrt(r2)
        at = rho >= Rv - R - contact_tolerance
        theta_dot = (xs * vy - ys * vx) / r2
        # The contact point sits in the middle of the overlap δ = ρ − (R_v − R): the ball's
        # surface there moves at θ̇ ρ + ω (R − δ/2), the wall's at ω_rel (R_v + δ/2). Taking
        # ρ = R_v − R and δ = 0 instead reads the wall 0.1–0.2 % slow at the paper's overlaps.
        delta = np.clip(rho - (Rv - R), 0.0, 0.5 * R)
        est = (theta_dot * rho + cols["spin"] * (R - 0.5 * delta)) / (Rv + 0.5 * delta)
        e_c = est[at]
        ti, bi = np.nonzero(at)
        slip_rows.append(
            pl.DataFrame(
                {"condition": np.full(ti.size, ci), "time": times[ti], "ball": balls[bi], "_est": e_c}
            )
        )
        if _sticks(e_c, 0.005 * abs((k_model - 1.0) * om)):
            est_all.append(e_c)
            stick_revs += span / period
        else:
            no_stick.append(cond)
    wall_speed = speed_ratio = None
    slip_df = None
    if has_spin and est_all:
        e = np.concatenate(est_all)
        w0 = (k_model - 1.0) * om
        width = 0.005 * abs(w0)
        w_hat = _mode(e, width)
        near = e[np.abs(e - w_hat) <= width]
        # Sticking samples of one carry are correlated; count carries, not samples, for the
        # error: a carry lasts of the order of a tenth of a revolution.
        n_eff = max(1.0, min(near.size, 10.0 * stick_revs * max(1, len(est_all))))
        dw = float(np.std(near) / math.sqrt(n_eff)) if near.size > 1 else math.nan
        # The estimator's own bias (WALL_SPEED_SYSTEMATIC) joins the statistical error.
        dw = math.hypot(dw, WALL_SPEED_SYSTEMATIC * abs(w_hat))
        wall_speed = (float(w_hat), dw)
        k = 1.0 + w_hat / om
        dk = math.hypot(dw / om, w_hat * dom / om**2)
        speed_ratio = (float(k), float(dk))
        slip_df = (
            pl.concat(slip_rows)
            .with_columns(((pl.col("_est") - w_hat) * float(model.vial_radius)).alias("slip"))
            .drop("_est")
        )
    rev_arr = np.concatenate(rev_of) if rev_of else np.zeros(0)
    n_dep = deps.height
    fs = 1.0 - n_dep / n_ball_revs if n_ball_revs > 0 else math.nan
    dfs = math.sqrt(max(n_dep, 1)) / n_ball_revs if n_ball_revs > 0 else math.nan  # Poisson counting error
    from .comparison import departure_angle

    elev, delev, _ = departure_angle(_Departures(deps["angle"].to_numpy(), rev_arr))  # type: ignore[arg-type]
    return TrackKinematics(
        arm_speed=(om, dom),
        wall_speed=wall_speed,
        speed_ratio=speed_ratio,
        model_speed_ratio=k_model,
        slip_speed=slip_df,
        departures=deps,
        impacts=imps,
        slip_factor=(fs, dfs),
        departure_elevation=(elev, delev),
        revolutions=revs,
        not_sticking=no_stick,
    )


def observables(tracks: pl.DataFrame, model: Any, **kinematics_kw: Any) -> pl.DataFrame:
    """Measurement rows read from camera ``tracks`` (one set per condition: ``n_balls``,
    ``rpm``): ``arm_speed`` always, ``wall_speed`` with a ``spin`` column (rad/s, with their
    standard errors as ``sigma``), in the long form :func:`pmill_rs.measurements.load`
    reads. The speeds are read against ``model`` plus the body force :func:`regress` finds
    in the same tracks. ``compare`` and ``diagnose`` take them through their ``tracks`` argument and
    concatenate them to the measurement table, where they pin the speed ratio and the arm
    speed (``diagnose(..., parameters=True)``'s ``speed_ratio`` and ``mill_speed_factor``)."""
    tracks = _check_tracks(tracks)
    # The speeds are read against the model plus whatever body force the tracks show
    # (:func:`kinematics`: a missing force would bias the arm speed) — but not the terms a
    # different arm speed itself makes (PSEUDO_TERMS): a mill turning 8 % slow shows up in
    # the regression as e_x, r and z×u, and adding those back would read the arm speed as
    # nominal and hide the mis-set speed.
    fit = regress(tracks, model)
    found = replace(fit, terms={t: v for t, v in fit.terms.items() if t not in PSEUDO_TERMS}).add_to(model)
    rows: list[dict[str, Any]] = []
    for cond, part in _conditions(tracks):
        m = _condition_model(found, cond)
        kin = kinematics(part, m, **kinematics_kw)
        n = int(cond.get("n_balls", m.n_balls))
        rpm = float(cond.get("rpm", m.rpm))
        rows.append(
            {
                "observable": "arm_speed",
                "n_balls": n,
                "rpm": rpm,
                "value": kin.arm_speed[0],
                "sigma": kin.arm_speed[1],
                "unit": "rad/s",
            }
        )
        if kin.wall_speed is not None:
            rows.append(
                {
                    "observable": "wall_speed",
                    "n_balls": n,
                    "rpm": rpm,
                    "value": kin.wall_speed[0],
                    "sigma": kin.wall_speed[1],
                    "unit": "rad/s",
                }
            )
    return pl.DataFrame(
        rows,
        schema={
            "observable": pl.Utf8,
            "n_balls": pl.Int64,
            "rpm": pl.Float64,
            "value": pl.Float64,
            "sigma": pl.Float64,
            "unit": pl.Utf8,
        },
    )


def with_tracks(measurements: Any, tracks: pl.DataFrame | None, model: Any) -> Any:
    """``measurements`` (a path or DataFrame) with the rows of :func:`observables` of
    ``tracks`` appended (``measurements`` itself when ``tracks`` is None)."""
    if tracks is None:
        return measurements
    from . import measurements as _meas

    base = _meas.load(measurements).drop("row")
    extra = observables(tracks, model)
    return pl.concat(
        [
            base,
            extra.with_columns(
                [pl.lit(None, dtype=base.schema[c]).alias(c) for c in base.columns if c not in extra.columns]
            ).select(base.columns),
        ],
        how="vertical_relaxed",
    )
