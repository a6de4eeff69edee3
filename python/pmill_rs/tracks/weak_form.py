"""The weak form of the equation of motion of a free ball (see :mod:`pmill_rs.tracks`): the
library of candidate forces, the model's frame terms read from the engine, the test function,
and the weak-form rows of every free-flight window (:func:`weak_rows`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import polars as pl

from .. import _core
from .._core import Model
from ..errors import invalid
from ..trajectory import model_acceleration
from .grid import _check_tracks, _condition_model, _conditions, _free, _grid, _runs, _smooth, _windows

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

#: Catalog effects (:func:`pmill_rs.effects.catalog`) that make a library term, with the sign
#: its coefficient then has (0: either): a mis-set mill speed the frame terms
#: (:data:`PSEUDO_TERMS`), a linear drag against the vial air ``u`` with ξ < 0. The ball-floor
#: friction −μ g û has no term of its own: through 20 µm noise it shows as ``u`` alone
#: (μ = 0.1), or as ``u`` (ξ < 0) with ``|u|u`` (ξ > 0) beside it, the pair bending a drag
#: into a force of one magnitude (μ = 0.3: ξ_u = −4.4, ξ_|u|u = +1.5); see
#: :func:`catalog_effects`. Every other term (a quadratic drag ``|u|u`` with ξ < 0, a
#: Magnus force ``spin*z×u``, a position field) is a force the catalog lacks.
CATALOG_TERMS: dict[str, tuple[tuple[str, int], ...]] = {
    **{t: (("mill_speed_factor", 0),) for t in sorted(PSEUDO_TERMS)},
    "u": (("viscous_drag", -1), ("floor_friction", -1)),
}


def catalog_effects(terms: dict[str, tuple[float, float]]) -> dict[str, tuple[str, ...]]:
    """For each selected term (name -> (coefficient, error), as
    :attr:`~pmill_rs.tracks.TrackRegression.terms`), the catalog effects that make it
    (:data:`CATALOG_TERMS`; ``|u|u`` with ξ > 0 beside ``u`` with ξ < 0: the floor friction);
    an empty tuple: a force no catalog effect makes."""
    out: dict[str, tuple[str, ...]] = {}
    for t, (c, _) in terms.items():
        makers = tuple(e for e, sign in CATALOG_TERMS.get(t, ()) if sign == 0 or sign * c > 0)
        if t == "|u|u" and c > 0 and terms.get("u", (0.0, 0.0))[0] < 0:
            makers = ("floor_friction",)
        out[t] = makers
    return out


def uncatalogued(terms: dict[str, tuple[float, float]]) -> dict[str, tuple[float, float]]:
    """The selected ``terms`` (name -> (coefficient, error)) no catalog effect makes
    (:func:`catalog_effects`)."""
    makers = catalog_effects(terms)
    return {t: v for t, v in terms.items() if not makers[t]}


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
    return model_acceleration(model, x, y, vx, vy, t, spin, body_only=True)


@dataclass(frozen=True)
class _Kernel:
    """The test function of one window length, sampled: φ, φ', φ'' times the quadrature
    weight h (:func:`_test_function`)."""

    samples: int
    """Frames per window."""
    step: int
    """Frames between the starts of successive windows (``stride`` × the window)."""
    phi: np.ndarray
    d1: np.ndarray
    d2: np.ndarray
    norm: float
    """∫ φ dt (s)."""
    weight: float
    """Inverse noise amplification of the window's rows (:func:`_noise_amplification`)."""


@dataclass
class _RowParts:
    """The weak-form rows as they are gathered, window length by window length, flight by
    flight (:func:`weak_rows`)."""

    lhs: list[np.ndarray] = field(default_factory=list)
    theta: list[np.ndarray] = field(default_factory=list)
    flights: list[np.ndarray] = field(default_factory=list)
    weights: list[np.ndarray] = field(default_factory=list)
    pseudo: list[np.ndarray] = field(default_factory=list)
    arm_speeds: list[float] = field(default_factory=list)
    scales: list[float] = field(default_factory=list)
    flight_id: int = 0
    n_windows: int = 0


def _check_row_settings(window: Any, stride: Any, smooth: Any, margin: Any) -> tuple[float, ...]:
    """Checks of :func:`weak_rows`' settings; the window lengths (s), sorted."""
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
    return windows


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
    if not isinstance(model, Model):
        raise invalid("model", type(model).__name__, "must be a pmill_rs.Model")
    tracks = _check_tracks(tracks)
    windows = _check_row_settings(window, stride, smooth, margin)
    lib = dict(LIBRARY if library is None else library)
    has_spin = "spin" in tracks.columns
    if not has_spin:
        lib = {k: v for k, v in lib.items() if not v[0]}
    names = list(lib)
    parts = _RowParts()
    for cond, part in _conditions(tracks):
        _condition_rows(
            parts, _condition_model(model, cond), cond, part, lib, windows, stride, smooth, margin
        )
    if not parts.lhs:
        raise invalid(
            "tracks",
            "no free-flight window",
            f"no ball flies free for a whole window of {min(windows):g} s: record longer, "
            "at a higher frame rate, or pass a shorter window",
        )
    wts = np.concatenate(parts.weights)
    return _Rows(
        lhs=np.concatenate(parts.lhs),
        theta=np.vstack(parts.theta),
        flight=np.concatenate(parts.flights),
        weight=wts / wts.max(),
        pseudo=np.vstack(parts.pseudo),
        arm_speeds=tuple(parts.arm_speeds),
        model_scale=float(np.mean(parts.scales)),
        names=names,
        n_windows=parts.n_windows,
        n_flights=parts.flight_id,
    )


def _condition_rows(
    parts: _RowParts,
    m: Any,
    cond: dict[str, Any],
    part: pl.DataFrame,
    lib: dict[str, tuple[bool, tuple[str, str], Field]],
    windows: tuple[float, ...],
    stride: float,
    smooth: int,
    margin: float,
) -> None:
    """The rows of one condition (``n_balls``, ``rpm``) against its model ``m``, into ``parts``."""
    what = "".join(f"[{k}={v}]" for k, v in cond.items())
    times, balls, cols, h = _grid(part, what)
    shortest = min(windows)
    n_short = int(round(shortest / h)) + 1
    if n_short < MIN_WINDOW_SAMPLES:
        raise invalid(
            f"tracks{what}",
            f"{1.0 / h:.4g} Hz",
            f"is too low a frame rate for windows of {shortest:g} s: a window needs >= "
            f"{MIN_WINDOW_SAMPLES} frames ({(MIN_WINDOW_SAMPLES - 1) / shortest:.4g} Hz), "
            "or pass longer windows",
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
    spin = _smooth(cols["spin"], smooth, h)[0] if "spin" in cols else np.zeros_like(X)
    R, Rv = float(m.ball_radius), float(m.vial_radius)
    frame = _frame_map(m)
    w_rel = frame.wall_speed
    parts.arm_speeds.append(frame.omega)
    free = _free(xs, ys, vx, vy, R, Rv, margin, h)  # clearance of the smoothed centres
    tt = np.broadcast_to(times[:, None], X.shape)
    ex, ey = _extra_acceleration(m, xs, ys, vx, vy, tt, spin)
    ux, uy = vx + w_rel * ys, vy - w_rel * xs
    state = {"x": xs, "y": ys, "ux": ux, "uy": uy, "spin": spin}
    fields = [lib[k][2](state) for k in lib]
    # Per window length: the test function and the noise amplification of its rows.
    kernels = []
    for win in windows:
        nw = int(round(win / h)) + 1
        phi, d1, d2 = _test_function(nw, h)
        norm = float(phi.sum())
        amp2 = _noise_amplification(phi, d1, d2, frame)
        kernels.append(_Kernel(nw, max(1, int(round(stride * (nw - 1)))), phi, d1, d2, norm, 1.0 / amp2))
    parts.scales.append(_centrifugal_rms(xs, ys, frame))
    for b in range(balls.size):
        for start, stop in _runs(free[:, b]):
            used = False
            for kernel in kernels:
                starts = np.arange(start, stop - kernel.samples + 1, kernel.step)
                if starts.size == 0:
                    continue
                ix = starts[:, None] + np.arange(kernel.samples)[None, :]  # (windows, samples)
                _window_rows(parts, kernel, frame, ix, b, X, Y, ex, ey, fields)
                used = True
            parts.flight_id += int(used)


def _window_rows(
    parts: _RowParts,
    kernel: _Kernel,
    frame: _FrameMap,
    ix: np.ndarray,
    b: int,
    X: np.ndarray,
    Y: np.ndarray,
    ex: np.ndarray,
    ey: np.ndarray,
    fields: list[tuple[np.ndarray, np.ndarray]],
) -> None:
    """Two rows (x, y) per window of one flight of ball ``b`` over the frames ``ix``
    (windows × samples), into ``parts``, from the (time × ball) positions ``X``, ``Y`` (m),
    the model's body effects ``ex``, ``ey`` (m/s²) and the library's ``fields``."""
    phi, d1, d2, norm = kernel.phi, kernel.d1, kernel.d2, kernel.norm
    xw, yw = X[ix, b], Y[ix, b]
    n = ix.shape[0]
    # ⟨a⟩ − ⟨pseudo⟩ exactly (integration by parts: ⟨r⟩ = r·φ/∫φ,
    # ⟨v⟩ = −r·φ'/∫φ), − ⟨model body effects⟩.
    a0x = (xw @ d2 - ex[ix, b] @ phi) / norm
    a0y = (yw @ d2 - ey[ix, b] @ phi) / norm
    rx, ry = (xw @ phi) / norm, (yw @ phi) / norm
    ux, uy = -(xw @ d1) / norm, -(yw @ d1) / norm
    cx, cy = frame.centrifugal(rx, ry)
    kx, ky = frame.coriolis(ux, uy)
    lx, ly = a0x - cx - kx, a0y - cy - ky
    ps = np.empty((2 * n, 3))
    ps[0::2] = np.column_stack([a0x, cx, kx])
    ps[1::2] = np.column_stack([a0y, cy, ky])
    parts.pseudo.append(ps)
    th = np.empty((2 * n, len(fields)))
    for k, (fx, fy) in enumerate(fields):
        th[0::2, k] = (fx[ix, b] @ phi) / norm
        th[1::2, k] = (fy[ix, b] @ phi) / norm
    lhs = np.empty(2 * n)
    lhs[0::2], lhs[1::2] = lx, ly
    parts.lhs.append(lhs)
    parts.theta.append(th)
    parts.flights.append(np.full(2 * n, parts.flight_id))
    parts.weights.append(np.full(2 * n, kernel.weight))
    parts.n_windows += n
