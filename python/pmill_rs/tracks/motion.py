"""The mill's motion as the tracks show it: the arm speed from the free flights
(:func:`arm_speed`), departures and wall impacts counted by the engine (:func:`departures`),
the wall's speed, speed ratio, slip and departure elevation (:func:`kinematics`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import polars as pl

from .. import _core
from .. import measurements as _meas
from ..errors import invalid
from ..observables import departure_angle
from .grid import _check_tracks, _condition_model, _conditions, _gaps, _grid, _smooth
from .regression import _cluster_fit
from .weak_form import weak_rows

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
    """Mean departure point up the wall (deg) ± standard error
    (:func:`pmill_rs.comparison.departure_angle`)."""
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
                f"  wall speed in the arm frame ω_rel = {self.wall_speed[0]:.5g} ± {self.wall_speed[1]:.2g} "
                f"rad/s → speed ratio k = {self.speed_ratio[0]:.4f} ± {self.speed_ratio[1]:.2g} (the model "
                f"has {self.model_speed_ratio:.4f})"
            )
        elif self.not_sticking:
            lines.append(
                "  speed ratio: no ball is carried without slip in these tracks (the charge slides on the "
                "wall), so they do not show the wall's speed"
            )
        else:
            lines.append(
                "  speed ratio: needs a spin column (marked balls); from positions alone a rolling ball's "
                "lag behind the wall cannot be told from the wall's speed"
            )
        if self.not_sticking and self.wall_speed is not None:
            lines.append(
                "  left out of the wall speed (no ball carried without slip): "
                + ", ".join(", ".join(f"{k} {v:g}" for k, v in c.items()) for c in self.not_sticking)
            )
        if self.slip_speed is not None and self.slip_speed.height:
            sl = self.slip_speed["slip"].to_numpy()
            lines.append(
                f"  wall slip speed: median |slip| {np.median(np.abs(sl)):.3g} m/s, "
                f"{np.mean(np.abs(sl) < 0.01):.0%} of wall-contact samples sticking (< 1 cm/s)"
            )
        fs, dfs = self.slip_factor
        lines.append(
            f"  {self.departures.height} departures, {self.impacts.height} wall impacts; slip factor "
            f"{fs:.3g} ± {dfs:.2g}; departure elevation {self.departure_elevation[0]:.3g} ± "
            f"{self.departure_elevation[1]:.2g} deg"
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
    empty = pl.DataFrame(schema=schema)  # type: ignore[arg-type]
    deps = pl.concat([p.cast(schema) for p in dep_parts]) if dep_parts else empty
    return deps, pl.DataFrame(imp_rows, schema=schema)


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
