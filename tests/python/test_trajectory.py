"""Trajectory regression: residual free-flight accelerations and their sparse regression."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

import pmill_rs
from pmill_rs import synthetic, trajectory


@pytest.fixture(scope="module")
def model8() -> pmill_rs.Model:
    return pmill_rs.Model.paper(n_balls=8)


def test_no_hidden_force_no_term(model8) -> None:
    tr = synthetic.trajectory(model8, revolutions=1.5, warmup=1)
    reg = trajectory.regress(tr, model8)
    assert not reg.found, reg.summary()
    assert reg.n_samples > 500
    # The model's free flight is the pseudo-forces: the residual is tiny against them.
    s = reg.samples
    assert np.sqrt(np.mean(s["rx"].to_numpy() ** 2)) < 1e-3 * np.sqrt(np.mean(s["model_ax"].to_numpy() ** 2))


def test_recovers_a_drag_like_term_with_noisy_positions(model8) -> None:
    def hid(m):
        return m.with_expression("quad_drag", fx="-c*sqrt(vx^2+vy^2)*vx", fy="-c*sqrt(vx^2+vy^2)*vy", c=0.02)

    tr = synthetic.trajectory(model8, hid, revolutions=2, warmup=1, position_noise=1e-6, seed=4)
    reg = trajectory.regress(tr, model8, window=15)
    assert set(reg.terms["ax"]) == {"|v|*vx"} and set(reg.terms["ay"]) == {"|v|*vy"}, reg.summary()
    expect = -0.02 / model8.ball_mass
    assert reg.terms["ax"]["|v|*vx"][0] == pytest.approx(expect, rel=0.1)
    found = reg.add_to(model8)
    assert "found" in found.expressions


def test_known_body_effects_are_in_the_model_acceleration(model8) -> None:
    m = model8.with_effect("viscous_drag", coefficient=0.02)
    tr = synthetic.trajectory(m, revolutions=1, warmup=1)
    assert not trajectory.regress(tr, m).found
    reg = trajectory.regress(tr, model8)  # the drag is missing from this model
    assert reg.found
    assert reg.terms["ax"]["vx"][0] == pytest.approx(-0.02 / model8.ball_mass, rel=0.05), reg.summary()


def test_bad_input(model8) -> None:
    with pytest.raises(ValueError):
        trajectory.regress(pl.DataFrame({"time": [0.0]}), model8)
    tr = synthetic.trajectory(model8, revolutions=0.2, warmup=0.1)
    with pytest.raises(ValueError):
        trajectory.free_flight_accelerations(tr, model8, window=4)
