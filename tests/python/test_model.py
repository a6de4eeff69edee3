"""The Model: presets, immutability, derived copies, fields and their units."""

from __future__ import annotations

import copy
import math
import pickle

import pytest

import pmill_rs
from pmill_rs import Model
from pmill_rs.errors import InvalidParameterError


def test_default_is_the_papers_p5_preset() -> None:
    m = Model()
    assert m == Model.paper() == Model.paper(n_balls=8, restitution=0.5)
    assert m.n_balls == 8
    assert m.ball_radius == pytest.approx(6.35e-3)
    assert m.ball_density == 7800.0
    assert m.arm_radius == 0.122
    assert m.rpm == pytest.approx(300.0)
    assert m.arm_speed == pytest.approx(300 * 2 * math.pi / 60)
    assert m.speed_ratio == -1.25
    assert m.vial_radius == 0.032
    assert m.normal_stiffness == 3250e10
    assert m.normal_damping == 700e6
    assert m.tangential_stiffness == 17.3e6
    assert m.tangential_damping == 460.0
    assert m.friction == 0.65
    assert m.dt == 1e-6
    assert m.frame == "rotating"
    assert m.map_bins == 41
    assert m.histogram_bin == 1e-3


def test_derived_quantities() -> None:
    m = Model.paper(n_balls=8)
    assert m.max_balls == 19
    assert m.filling_fraction == pytest.approx(8 / 19)
    assert m.ball_mass == pytest.approx(8.366e-3, abs=1e-5)
    assert m.revolution_period == pytest.approx(0.0889, abs=1e-4)
    assert 1e-6 < m.max_time_step < 1e-4


def test_restitution_presets() -> None:
    assert Model.paper(restitution=0.5).normal_damping == 700e6
    assert Model.paper(restitution=0.3).normal_damping == 1800e6


def test_immutable() -> None:
    m = Model()
    with pytest.raises(AttributeError):
        m.n_balls = 3  # type: ignore[misc]
    with pytest.raises(AttributeError):
        m.colour = "red"  # type: ignore[attr-defined]
    assert m.n_balls == 8


def test_replace_returns_a_validated_copy() -> None:
    m = Model()
    m2 = m.replace(n_balls=12, normal_damping=1800e6)
    assert (m2.n_balls, m2.normal_damping) == (12, 1800e6)
    assert (m.n_balls, m.normal_damping) == (8, 700e6)
    assert m2 != m
    assert m2.replace(n_balls=8, normal_damping=700e6) == m
    with pytest.raises(pmill_rs.InvalidParameterError):
        m.replace(n_balls=20)


def test_rpm_is_an_alternative_to_arm_speed() -> None:
    m = Model(rpm=150)
    assert m.arm_speed == pytest.approx(5 * math.pi)
    assert Model().replace(rpm=150) == m
    with pytest.raises(pmill_rs.InvalidParameterError, match="rpm"):
        Model(rpm=150, arm_speed=10.0)


def test_law_fields_set_both_laws() -> None:
    m = Model(normal_damping=1800e6)
    wall = pmill_rs.drop_test(m, 2.0, "wall").restitution
    ball = pmill_rs.drop_test(m, 2.0, "ball").restitution
    assert wall == pytest.approx(0.308, abs=0.003)
    assert ball == pytest.approx(0.308, abs=0.003)


def test_overrides_apply_before_validation() -> None:
    # Smaller balls: more of them fit than the paper's 19.
    m = Model.paper(n_balls=30, ball_radius=3e-3)
    assert m.n_balls == 30 and m.max_balls > 30


def test_to_dict_round_trip_pickle_and_hash() -> None:
    m = Model(n_balls=5, frame="lab", dt=5e-7, friction=0.3)
    d = m.to_dict()
    assert set(d) == set(Model.field_units()) - {"rpm"}
    assert Model(**d) == m
    assert Model.from_dict(d) == m
    assert pickle.loads(pickle.dumps(m)) == m
    assert copy.deepcopy(m) == m
    assert hash(Model(**d)) == hash(m)
    assert len({m, Model(**d), Model()}) == 2
    assert "n_balls=5" in repr(m) and "frame='lab'" in repr(m)


def test_field_units_are_si() -> None:
    u = Model.field_units()
    assert u["ball_radius"] == "m"
    assert u["ball_density"] == "kg/m^3"
    assert u["arm_speed"] == "rad/s"
    assert u["normal_stiffness"] == "N m^-3"
    assert u["normal_damping"] == "N s m^-3"
    assert u["tangential_stiffness"] == "N/m"
    assert u["tangential_damping"] == "N s/m"
    assert u["dt"] == "s"
    assert u["histogram_bin"] == "J"
    assert u["departure_rearm_angle"] == "rad"


def test_numpy_scalars_are_accepted() -> None:
    np = pytest.importorskip("numpy")
    m = Model(n_balls=np.int64(6), ball_radius=np.float64(6.35e-3), dt=np.float32(1e-6))
    assert m.n_balls == 6


def test_version() -> None:
    assert isinstance(pmill_rs.__version__, str) and pmill_rs.__version__.count(".") == 2


def test_auto_time_step() -> None:
    # dt="auto" sets the accuracy-controlled step for the model as the other fields make
    # it; the report says what it was judged by (tolerances: tests/physics.rs).
    m = pmill_rs.Model.paper()
    auto = m.replace(dt="auto")
    rep = m.auto_time_step()
    assert auto.dt == rep["dt"] and 1e-6 <= auto.dt <= m.max_time_step
    assert rep["restitution_error"] <= 0.003 and rep["audit_error"] <= 1e-3
    # What stopped a larger step: in the default bed of 8 balls the energy audit (why: the
    # timestep module); three balls, mostly in flight, pass at the stability limit.
    assert rep["limited_by"] == "energy audit"
    few = m.replace(n_balls=3).auto_time_step()
    assert few["limited_by"] == "stability limit" and few["dt"] == m.max_time_step and len(few["tried"]) == 1
    assert rep["tried"][-1][0] == rep["dt"] and len(rep["tried"]) >= 1
    assert pmill_rs.Model(dt="auto", n_balls=12).dt == pmill_rs.Model(n_balls=12).auto_time_step()["dt"]
    with pytest.raises(InvalidParameterError) as e:
        m.replace(dt="fast")
    assert e.value.field == "dt" and "auto" in str(e.value)
    with pytest.raises(InvalidParameterError) as e:
        m.auto_time_step(audit_tolerance=-1.0)
    assert e.value.field == "audit_tolerance"


def test_derived_quantities_follow_the_effects() -> None:
    # The period and the step limit are the physics the step runs, effects resolved.
    m = pmill_rs.Model.paper()
    slow = m.with_effect("mill_speed_factor", factor=0.9)
    assert slow.revolution_period == pytest.approx(m.revolution_period / 0.9, rel=1e-12)
    sim = pmill_rs.Simulation(slow)
    assert sim.steps_for_revolutions(1.0) == round(slow.revolution_period / slow.dt)
    stiff = m.with_effect("hertz", modulus=3e11)
    assert stiff.max_time_step < 0.8 * m.max_time_step
    # Lab frame: the balls start at rest in the arm frame, which turns at the resolved Ω.
    lab = slow.replace(frame="lab")
    st = pmill_rs.Simulation(lab).state()
    assert abs(st["spin"]).max() < 1e-9, st["spin"]
