"""A kinematic baseline of the planetary mill (Burgio et al. 1991 and successors): no slip,
no hindrance. The paper argues DEM is needed because these assumptions fail; this model
lets :func:`pmill_rs.comparison.compare` show by how much, on the same measurements.

Assumptions (each ball on its own; all quantities SI)

A1. No slip. Between its impact and its departure a ball is carried by the vial wall at
    the wall's speed: its centre moves on the circle ρ = R_v - R about the vial centre with
    the wall's angular velocity relative to the arm, ω_rel = (k - 1) Ω (Ω the arm's angular
    velocity, k Ω the vial's absolute angular velocity, k = ``speed_ratio`` = -1.25).

A2. Departure where the wall stops pushing. In the frame turning with the arm (origin at the
    vial centre, +x away from the mill axis, which is at (-L, 0)), a carried ball at angle θ
    from +x needs the wall's normal force

        N / m = ρ (Ω + ω_rel)² + L Ω² cos θ = ρ k² Ω² + L Ω² cos θ

    (centripetal need ω_rel² ρ, against the centrifugal Ω² (r + L e_x) and the Coriolis
    2 Ω ω_rel r of a ball moving with the wall). It leaves when N = 0:

        cos θ_d = -k² ρ / L,

    Burgio's detachment condition: independent of the mill speed. The departure angle is
    reported as the elevation |θ_d| up the wall (deg), as ``departure_angle``.

A3. No hindrance. The flight is free: with no gravity in the plane the ball flies on a
    straight line in the laboratory frame at its departure velocity
    V = Ω ẑ × (L e_x + r_d) + ω_rel ẑ × r_d = Ω ẑ × L e_x + k Ω ẑ × r_d, until its centre is
    again ρ from the moving vial centre C(t) = L (cos Ωt, sin Ωt) (solved numerically).

A4. The impact releases the ball's kinetic energy relative to the wall (Burgio's ΔE_b):
    with w = V - V_wall(impact point), v_n = w·n and v_t = w·t (n outward, t = ẑ × n),

        E_n = ½ m v_n²,  E_t = ½ m v_t²,  E = φ_b (E_n + E_t),

    whatever the restitution: a ball that rebounds dissipates the rest in its next bounces
    before it is carried again (A1). Spin is neglected (as Burgio). φ_b = ``hindrance`` is
    Burgio's hindrance factor, 1 here (no hindrance).

A5. One departure per ball per vial revolution relative to the arm (Burgio's impact
    frequency (ω_v - ω_p) / 2π): D = N_b × revolutions, so the slip factor f_s = 0 by
    assumption, and N_b impacts per revolution of period T = 2π / |ω_rel|.

Predictions: ``slip_factor`` = 0; ``impacts_per_rev`` = N_b; ``power_normal`` = N_b E_n / T,
``power_tangential`` = N_b E_t / T (times φ_b), ``power_total`` their sum and
``power_input`` = ``power_total`` (steady state: the wall's work is all dissipated);
``impact_histogram`` = N_b in the 1 mJ bin holding E_n, 0 in every other;
``departure_angle`` = |θ_d|; ``reaction_fraction`` through the kinetic law of
:mod:`pmill_rs.comparison` with ``power_total``. All with σ = 0 (the formulas are exact for
their assumptions). Energies scale as Ω², powers as Ω³, angles not at all.

It cannot predict the drop-test observables (``restitution``, ``contact_duration``,
``peak_force``): it has no contact law. Those rows are returned without a prediction and
with a note. ``restitution_preset`` changes nothing (A4).

Derived but not used by Burgio's frequency (A5): the actual cycle time of a ball, flight
time plus the carry back from the impact point to the departure point, is in
:meth:`Kinematic.cycle`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import polars as pl

from . import _core
from . import measurements as _meas
from .comparison import PREDICTION_COLUMNS
from .errors import invalid
from .measurements import OBSERVABLES

__all__ = ["Kinematic", "KinematicCycle", "CANNOT_PREDICT"]

#: Observables the kinematic model cannot predict, with the reason.
CANNOT_PREDICT: dict[str, str] = {
    "restitution": "the kinematic model has no contact law (drop tests are outside it)",
    "contact_duration": "the kinematic model has no contact law (drop tests are outside it)",
    "peak_force": "the kinematic model has no contact law (drop tests are outside it)",
}


@dataclass(frozen=True)
class KinematicCycle:
    """One ball's cycle in the kinematic model at one mill speed (SI units)."""

    arm_speed: float
    """Ω (rad/s)."""
    relative_speed: float
    """ω_rel = (k - 1) Ω, the wall's angular velocity relative to the arm (rad/s)."""
    period: float
    """One vial revolution relative to the arm, 2π / |ω_rel| (s)."""
    departure_angle: float
    """θ_d, angle of the departure point from +x (rad), on the side the wall carries to."""
    departure_elevation_deg: float
    """|θ_d| in degrees: elevation up the wall from the bottom of the charge."""
    departure_velocity_lab: tuple[float, float]
    """Laboratory velocity at departure (m/s), at the instant the frame axes coincide."""
    flight_time: float
    """Time of the free flight (s)."""
    impact_angle: float
    """Angle of the impact point in the arm frame (rad from +x)."""
    impact_normal_speed: float
    """v_n, approach speed relative to the wall (m/s)."""
    impact_tangential_speed: float
    """v_t, tangential speed relative to the wall (m/s)."""
    energy_normal: float
    """E_n = φ_b ½ m v_n² per impact (J)."""
    energy_tangential: float
    """E_t = φ_b ½ m v_t² per impact (J)."""
    cycle_time: float
    """Flight time plus the carry from the impact point back to the departure point (s)."""

    @property
    def energy(self) -> float:
        """Energy released per impact E_n + E_t (J)."""
        return self.energy_normal + self.energy_tangential


@dataclass(frozen=True)
class Kinematic:
    """The no-slip, no-hindrance kinematic model (see the module docstring) on the geometry
    of ``model`` (arm radius L, vial radius R_v, ball radius R and mass m, speed ratio k;
    default: the paper's Fritsch P5). ``hindrance`` is Burgio's φ_b (1: none)."""

    model: Any = None
    hindrance: float = 1.0
    name: str = "kinematic (no slip, no hindrance)"

    def __post_init__(self) -> None:
        if self.model is None:
            object.__setattr__(self, "model", _core.Model.paper())
        if not isinstance(self.model, _core.Model):
            raise invalid(
                "model", type(self.model).__name__, "must be a pmill_rs.Model (its geometry is used)"
            )
        h = self.hindrance
        if isinstance(h, bool) or not isinstance(h, (int, float)) or not (math.isfinite(h) and 0 < h <= 1):
            raise invalid(
                "hindrance", h, "must be in (0, 1] (Burgio's hindrance factor φ_b; 1 = no hindrance)"
            )

    # ------------------------------------------------------------------ parameters

    def get(self, path: str) -> float:
        """Value of ``hindrance`` or of a field of the geometry model."""
        if path == "hindrance":
            return float(self.hindrance)
        return float(self.model.to_dict()[path])

    def with_params(self, values: dict[str, float]) -> Kinematic:
        """A copy with ``hindrance`` and/or geometry-model fields set."""
        v = dict(values)
        h = v.pop("hindrance", self.hindrance)
        m = self.model.replace(**v) if v else self.model
        return replace(self, model=m, hindrance=h)

    # ------------------------------------------------------------------ physics

    def cycle(self, rpm: float | None = None) -> KinematicCycle:
        """One ball's departure, flight and impact at arm speed ``rpm`` (rev/min; default the
        model's)."""
        m = self.model
        omega = (m.rpm if rpm is None else rpm) * 2.0 * math.pi / 60.0
        k = m.speed_ratio
        L = m.arm_radius
        rho = m.vial_radius - m.ball_radius
        w_rel = (k - 1.0) * omega
        # A2: detachment where the wall's normal force vanishes.
        c = -k * k * rho / L
        if c <= -1.0:
            raise invalid(
                "geometry",
                c,
                "k² ρ / L >= 1: the wall holds the ball all the way round, no ball ever departs",
            )
        # The wall carries the ball from the bottom (θ = 0) in the sense of ω_rel.
        theta_d = math.copysign(math.acos(c), w_rel)
        rd = np.array([rho * math.cos(theta_d), rho * math.sin(theta_d)])

        def zcross(a: np.ndarray) -> np.ndarray:
            return np.array([-a[1], a[0]])

        # Lab frame at t = 0, axes aligned with the arm frame; mill axis at the origin.
        c0 = np.array([L, 0.0])
        x0 = c0 + rd
        v0 = omega * zcross(c0) + k * omega * zcross(rd)

        def gap(t: float) -> float:
            centre = L * np.array([math.cos(omega * t), math.sin(omega * t)])
            d = x0 + v0 * t - centre
            return float(d[0] * d[0] + d[1] * d[1]) - rho * rho

        # A3: the first return to the wall. The ball leaves tangentially (gap ≈ 0 to third
        # order), so scan from a small fraction of a revolution for the sign change.
        period = 2.0 * math.pi / abs(w_rel)
        n = 4000
        ts = np.linspace(period * 1e-4, 2.0 * period, n)
        g = np.array([gap(t) for t in ts])
        idx = np.nonzero((g[:-1] < 0) & (g[1:] >= 0))[0]
        if idx.size == 0:
            raise invalid(
                "geometry", (L, rho, k), "the departing ball never returns to the wall within two revolutions"
            )
        i = int(idx[0])
        from scipy.optimize import brentq  # lazy: scipy costs ~0.5 s at import

        tf = float(brentq(gap, ts[i], ts[i + 1], xtol=1e-15, rtol=1e-13))
        centre = L * np.array([math.cos(omega * tf), math.sin(omega * tf)])
        xf = x0 + v0 * tf
        nrm = (xf - centre) / rho
        tng = zcross(nrm)
        vc = omega * zcross(centre)
        v_wall = vc + k * omega * zcross(xf - centre)
        wrel = v0 - v_wall
        vn = float(wrel[0] * nrm[0] + wrel[1] * nrm[1])
        vt = float(wrel[0] * tng[0] + wrel[1] * tng[1])
        mass = m.ball_mass
        en = self.hindrance * 0.5 * mass * vn * vn
        et = self.hindrance * 0.5 * mass * vt * vt
        # Impact point in the arm frame: undo the arm's rotation Ω tf.
        phi = math.atan2(nrm[1], nrm[0]) - omega * tf
        impact_angle = math.atan2(math.sin(phi), math.cos(phi))
        # Carry from the impact point to the departure point, in the sense of ω_rel.
        carry = (theta_d - impact_angle) / w_rel
        carry %= period
        return KinematicCycle(
            arm_speed=omega,
            relative_speed=w_rel,
            period=period,
            departure_angle=theta_d,
            departure_elevation_deg=abs(math.degrees(theta_d)),
            departure_velocity_lab=(float(v0[0]), float(v0[1])),
            flight_time=tf,
            impact_angle=impact_angle,
            impact_normal_speed=vn,
            impact_tangential_speed=vt,
            energy_normal=en,
            energy_tangential=et,
            cycle_time=tf + carry,
        )

    def mill(self, n_balls: int, rpm: float | None = None) -> dict[str, float]:
        """The mill observables at ``n_balls`` balls and ``rpm`` (rev/min): slip factor (-),
        powers (W), impacts per revolution (1/rev), departure angle (deg), energies per
        impact (J)."""
        cy = self.cycle(rpm)
        per_s = n_balls / cy.period  # A5: impacts per second
        pn, pt = per_s * cy.energy_normal, per_s * cy.energy_tangential
        return {
            "slip_factor": 0.0,
            "impacts_per_rev": float(n_balls),
            "power_normal": pn,
            "power_tangential": pt,
            "power_total": pn + pt,
            "power_input": pn + pt,
            "departure_angle": cy.departure_elevation_deg,
            "energy_normal_per_impact": cy.energy_normal,
            "energy_tangential_per_impact": cy.energy_tangential,
        }

    def predict(self, measurements: _meas.Source) -> pl.DataFrame:
        """Predictions for every row of ``measurements`` (see :func:`pmill_rs.comparison.predict`
        for the columns); drop tests get none, with a note."""
        meas = _meas.load(measurements)
        cache: dict[tuple[int, float], dict[str, float]] = {}
        out: list[tuple[float | None, float | None, float | None, float | None, str | None]] = []
        for r in meas.iter_rows(named=True):
            obs = r["observable"]
            if obs in CANNOT_PREDICT:
                out.append((None, None, None, None, CANNOT_PREDICT[obs]))
                continue
            n, rpm = int(r["n_balls"]), float(r["rpm"])
            if n > self.model.max_balls:
                out.append(
                    (
                        None,
                        None,
                        None,
                        None,
                        f"{n} balls do not fit in the vial (N_b,max = {self.model.max_balls})",
                    )
                )
                continue
            key = (n, rpm)
            if key not in cache:
                cache[key] = self.mill(n, rpm)
            p = cache[key]
            if obs == "impact_histogram":
                k = int(r["energy_bin_mj"])
                inside = math.floor(p["energy_normal_per_impact"] / 1e-3) == k
                out.append((float(n) if inside else 0.0, 0.0, None, None, None))
            elif obs == "reaction_fraction":
                e = p["power_total"] * float(r["time_s"]) / float(r["powder_mass_kg"])
                out.append((None, None, e, 0.0, None))
            elif obs in ("arm_speed", "wall_speed"):
                omega = rpm * 2.0 * math.pi / 60.0
                out.append(
                    (
                        omega if obs == "arm_speed" else (self.model.speed_ratio - 1.0) * omega,
                        0.0,
                        None,
                        None,
                        None,
                    )
                )
            else:
                out.append((p[obs], 0.0, None, None, None))
        cols = list(PREDICTION_COLUMNS)
        data = {c: [o[i] for o in out] for i, c in enumerate(cols)}
        return pl.concat([meas, pl.DataFrame(data, schema=PREDICTION_COLUMNS)], how="horizontal")


assert set(CANNOT_PREDICT) <= set(OBSERVABLES)
