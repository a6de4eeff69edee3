"""The kinematic baseline (no slip, no hindrance): its formulas on a hand-computed case,
its flight against an independent integration in the rotating frame, its scaling with
speed, and its place in a comparison."""

from __future__ import annotations

import math

import numpy as np
import polars as pl
import pytest
from scipy.integrate import solve_ivp

import pmill_rs
import pmill_rs.comparison as C
from pmill_rs.errors import InvalidParameterError
from pmill_rs.kinematic import CANNOT_PREDICT, Kinematic

# The paper's Fritsch P5 at 300 rpm, by hand.
OMEGA = 300 * 2 * math.pi / 60  # 31.416 rad/s
K = -1.25
L = 0.122
RHO = 0.032 - 0.00635  # 0.02565 m
W_REL = (K - 1) * OMEGA  # -70.686 rad/s
MASS = 7800 * 4 / 3 * math.pi * 0.00635**3  # 8.366e-3 kg


def test_departure_by_hand() -> None:
    c = Kinematic().cycle()
    # cos θ_d = -k² ρ / L = -1.5625 × 0.02565 / 0.122 = -0.32851
    assert -K * K * RHO / L == pytest.approx(-0.328509, abs=1e-6)
    assert c.departure_elevation_deg == pytest.approx(math.degrees(math.acos(-0.328509)), abs=1e-4)
    assert c.departure_elevation_deg == pytest.approx(109.178, abs=1e-3)
    assert c.departure_angle < 0  # the wall turns clockwise in the arm frame (ω_rel < 0)
    assert c.period == pytest.approx(2 * math.pi / abs(W_REL))
    assert c.relative_speed == pytest.approx(W_REL)
    # Departure velocity in the lab: Ω ẑ × L e_x + k Ω ẑ × r_d.
    th = c.departure_angle
    vx = -K * OMEGA * RHO * math.sin(th)
    vy = OMEGA * L + K * OMEGA * RHO * math.cos(th)
    assert c.departure_velocity_lab == pytest.approx((vx, vy), rel=1e-12)
    # The wall's normal force vanishes there: ρ k² Ω² + L Ω² cos θ_d = 0.
    assert RHO * K * K * OMEGA**2 + L * OMEGA**2 * math.cos(th) == pytest.approx(0.0, abs=1e-9)


def test_flight_against_rotating_frame_integration() -> None:
    """Integrate the free flight in the arm frame (centrifugal + Coriolis, no other
    forces) from the departure point and compare impact time, point and speeds relative
    to the wall with the lab-frame straight line of the model."""
    c = Kinematic().cycle()
    th = c.departure_angle
    r0 = RHO * np.array([math.cos(th), math.sin(th)])
    v0 = W_REL * np.array([-r0[1], r0[0]])

    def f(t: float, y: np.ndarray) -> list[float]:
        r, v = y[:2], y[2:]
        a = OMEGA**2 * (r + np.array([L, 0.0])) - 2 * OMEGA * np.array([-v[1], v[0]])
        return [v[0], v[1], a[0], a[1]]

    def wall(t: float, y: np.ndarray) -> float:
        return float(y[0] ** 2 + y[1] ** 2 - RHO**2)

    wall.terminal = True  # type: ignore[attr-defined]
    wall.direction = 1  # type: ignore[attr-defined]
    y0 = solve_ivp(f, (0, 1e-4), np.concatenate([r0, v0]), rtol=1e-12, atol=1e-14).y[:, -1]
    sol = solve_ivp(f, (1e-4, 0.2), y0, events=wall, rtol=1e-12, atol=1e-14)
    t = sol.t_events[0][0]
    y = sol.y_events[0][0]
    r, v = y[:2], y[2:]
    n = r / np.linalg.norm(r)
    w = v - W_REL * np.array([-r[1], r[0]])  # velocity relative to the wall
    assert c.flight_time == pytest.approx(t, rel=1e-8)
    assert c.impact_angle == pytest.approx(math.atan2(r[1], r[0]), abs=1e-8)
    assert c.impact_normal_speed == pytest.approx(float(w @ n), rel=1e-8)
    assert c.impact_tangential_speed == pytest.approx(float(w @ np.array([-n[1], n[0]])), rel=1e-8)
    assert c.energy_normal == pytest.approx(0.5 * MASS * float(w @ n) ** 2, rel=1e-7)
    assert c.impact_normal_speed > 0  # approaching the wall


def test_mill_observables() -> None:
    k = Kinematic()
    c = k.cycle()
    p = k.mill(8)
    assert p["slip_factor"] == 0.0
    assert p["impacts_per_rev"] == 8.0
    assert p["power_normal"] == pytest.approx(8 * c.energy_normal / c.period)
    assert p["power_tangential"] == pytest.approx(8 * c.energy_tangential / c.period)
    assert p["power_total"] == pytest.approx(p["power_normal"] + p["power_tangential"]) == p["power_input"]
    # Kinematic scaling: energies ∝ Ω², powers ∝ Ω³, the departure point not at all.
    q = k.mill(8, 150.0)
    assert q["power_total"] / p["power_total"] == pytest.approx(0.125, rel=1e-7)
    assert k.cycle(150.0).energy == pytest.approx(c.energy / 4, rel=1e-7)
    assert q["departure_angle"] == pytest.approx(p["departure_angle"])
    # Burgio's hindrance factor scales the energy.
    assert Kinematic(hindrance=0.5).mill(8)["power_total"] == pytest.approx(0.5 * p["power_total"])
    assert Kinematic().with_params({"hindrance": 0.5}).get("hindrance") == 0.5


def test_predict_and_compare() -> None:
    k = Kinematic()
    e_n = k.cycle().energy_normal
    b = int(e_n // 1e-3)
    rows = [
        {"observable": "power_total", "n_balls": 8, "unit": "W"},
        {"observable": "power_total", "n_balls": 8, "rpm": 150.0, "unit": "W"},
        {"observable": "slip_factor", "n_balls": 8, "unit": "-"},
        {"observable": "departure_angle", "n_balls": 12, "unit": "deg"},
        {"observable": "impact_histogram", "n_balls": 8, "energy_bin_mj": b, "unit": "1/rev"},
        {"observable": "impact_histogram", "n_balls": 8, "energy_bin_mj": b + 1, "unit": "1/rev"},
        {
            "observable": "reaction_fraction",
            "n_balls": 8,
            "time_s": 10800.0,
            "powder_mass_kg": 0.003,
            "unit": "-",
        },
        {"observable": "restitution", "impact_speed": 2.0, "unit": "-"},
    ]
    meas = pl.DataFrame(rows, infer_schema_length=None).with_columns(
        pl.lit(0.5).alias("value"), pl.lit(0.1).alias("sigma")
    )
    p = k.predict(meas)
    assert p["prediction"][0] == pytest.approx(k.mill(8)["power_total"])
    assert p["prediction"][1] == pytest.approx(k.mill(8, 150.0)["power_total"])
    assert p["prediction"][2] == 0.0
    assert p["prediction"][3] == pytest.approx(109.178, abs=1e-3)
    assert p["prediction"][4] == 8.0 and p["prediction"][5] == 0.0
    assert p["prediction"][6] is None and p["specific_energy"][6] == pytest.approx(
        k.mill(8)["power_total"] * 10800 / 0.003
    )
    assert p["prediction"][7] is None and p["note"][7] == CANNOT_PREDICT["restitution"]
    assert p["prediction_sigma"].drop_nulls().to_list() == [0.0] * 6
    comp = C.compare(k, meas)
    assert comp.unpredicted["observable"].to_list() == ["restitution"]
    assert comp.model_name.startswith("kinematic")
    assert 0.0 < comp.table["prediction"][6] < 1.0  # through the kinetic law


def test_bad_arguments() -> None:
    with pytest.raises(InvalidParameterError, match="hindrance"):
        Kinematic(hindrance=0.0)
    with pytest.raises(InvalidParameterError, match="Model"):
        Kinematic(model="P5")
    # A mill whose wall holds the balls all the way round (k² ρ / L >= 1).
    with pytest.raises(InvalidParameterError, match="no ball ever departs"):
        Kinematic(pmill_rs.Model.paper(arm_radius=0.02)).cycle()
