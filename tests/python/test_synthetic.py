"""Hidden-effect measurement tables and trajectories."""

from __future__ import annotations

import polars as pl
import pytest

import pmill_rs
from pmill_rs import synthetic


def test_measurement_set_rows_and_validation() -> None:
    t = synthetic.measurement_set(n_balls=(5, 8), impact_speeds=(1.0, 2.0), surfaces=("wall",))
    assert t.height == 2 * len(synthetic.MILL_OBSERVABLES) + 2 * len(synthetic.DROP_OBSERVABLES)
    assert set(t["observable"]) == set(synthetic.MILL_OBSERVABLES) | set(synthetic.DROP_OBSERVABLES)


def test_drop_data_carry_the_hidden_effect_and_noise() -> None:
    kw = {"n_balls": (), "impact_speeds": (0.5, 2.0), "surfaces": ("wall", "ball")}
    clean = synthetic.measurements(hidden={"wall_damping": {"normal_damping": 1.8e9}}, noise=0.0, **kw)
    e_wall = clean.filter(
        (pl.col("observable") == "restitution")
        & (pl.col("surface") == "wall")
        & (pl.col("impact_speed") == 2.0)
    )["value"][0]
    e_ball = clean.filter(
        (pl.col("observable") == "restitution")
        & (pl.col("surface") == "ball")
        & (pl.col("impact_speed") == 2.0)
    )["value"][0]
    assert e_wall == pytest.approx(
        pmill_rs.drop_test(
            pmill_rs.Model.paper().with_effect("wall_damping", normal_damping=1.8e9)
        ).restitution
    )
    assert e_wall < 0.35 < e_ball  # the wall is damped, ball-ball impacts are not
    a = synthetic.measurements(hidden=None, noise=0.05, seed=1, **kw)
    b = synthetic.measurements(hidden=None, noise=0.05, seed=1, **kw)
    c = synthetic.measurements(hidden=None, noise=0.05, seed=2, **kw)
    assert a.equals(b) and not a.equals(c)
    base = synthetic.measurements(hidden=None, noise=0.0, **kw)
    rel = (a["value"] / base["value"] - 1).to_numpy()
    assert 0.01 < rel.std() < 0.1
    assert (a["sigma"] / base["value"]).to_numpy() == pytest.approx(0.05, rel=1e-9)


def test_callable_hidden_effect_and_mill_rows() -> None:
    hid = lambda m: m.with_effect("mill_speed_factor", factor=0.8)  # noqa: E731
    m = synthetic.measurements(
        hidden=hid,
        n_balls=(8,),
        impact_speeds=(),
        mill_observables=("power_total",),
        noise=0.0,
        revolutions=4,
        warmup=1,
    )
    base = synthetic.measurements(
        hidden=None,
        n_balls=(8,),
        impact_speeds=(),
        mill_observables=("power_total",),
        noise=0.0,
        revolutions=4,
        warmup=1,
    )
    assert m["value"][0] < 0.7 * base["value"][0]  # powers scale about as s³
    assert m["sigma"][0] > 0


def test_trajectory_sampling() -> None:
    tr = synthetic.trajectory(n_balls=4, revolutions=0.5, warmup=0.5, rate_hz=5000)
    assert tr.columns == ["time", "ball", "x", "y"]
    assert tr["ball"].n_unique() == 4
    dt = tr.filter(pl.col("ball") == 0)["time"].diff().drop_nulls()
    assert dt.mean() == pytest.approx(2e-4, rel=1e-6)


def test_bad_noise() -> None:
    with pytest.raises(ValueError):
        synthetic.measurements(noise=-0.1, n_balls=())
