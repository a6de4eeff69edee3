"""The drop test through the Python API against MODEL.md's reference table (a single ball
on a flat wall at the paper's coefficients), for the wall and for a ball-ball impact (the
lens with effective mass m/2 gives the same restitution)."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

import pmill_rs

# (restitution preset, impact speed m/s, e, contact duration µs, max overlap µm) from MODEL.md.
TABLE = [
    (0.5, 0.5, 0.610, 97.7, 12.2),
    (0.5, 1.0, 0.558, 78.1, 18.2),
    (0.5, 2.0, 0.506, 62.5, 27.1),
    (0.5, 4.0, 0.454, 50.1, 40.0),
    (0.3, 2.0, 0.308, 65.9, 19.4),
]


@pytest.mark.parametrize("surface", ["wall", "ball"])
@pytest.mark.parametrize(("preset", "speed", "e", "duration_us", "overlap_um"), TABLE)
def test_model_md_table(
    preset: float, speed: float, e: float, duration_us: float, overlap_um: float, surface: str
) -> None:
    model = pmill_rs.Model.paper(restitution=preset)
    r = pmill_rs.drop_test(model, impact_speed=speed, surface=surface)
    assert r.restitution == pytest.approx(e, abs=0.003)
    assert r.contact_duration == pytest.approx(duration_us * 1e-6, abs=1e-6)
    assert r.max_overlap == pytest.approx(overlap_um * 1e-6, abs=0.2e-6)
    assert r.surface == surface and r.impact_speed == speed


def test_result_and_curve() -> None:
    r = pmill_rs.drop_test()
    assert isinstance(r, pmill_rs.DropTestResult)
    assert r.surface == "wall" and r.impact_speed == 2.0
    c = r.curve
    assert isinstance(c, pl.DataFrame)
    assert c.columns == ["time", "force", "overlap"]
    assert all(dt == pl.Float64 for dt in c.dtypes)
    t, f, d = (c[k].to_numpy() for k in c.columns)
    assert t[0] == 0.0 and t[-1] == pytest.approx(r.contact_duration)
    assert np.all(np.diff(t) > 0)
    assert f.max() == pytest.approx(r.peak_force, rel=1e-12)
    assert d.max() == pytest.approx(r.max_overlap, rel=1e-12)
    assert (f >= 0).all()
    # Energy: ½ m v² (1 − e²) is what the dashpot took.
    m = pmill_rs.Model().ball_mass
    assert r.dissipated == pytest.approx(0.5 * m * 2.0**2 * (1 - r.restitution**2), rel=0.01)


def test_finer_time_step_agrees() -> None:
    coarse = pmill_rs.drop_test(pmill_rs.Model(dt=1e-6), 2.0)
    fine = pmill_rs.drop_test(pmill_rs.Model(dt=1e-7), 2.0)
    assert coarse.restitution == pytest.approx(fine.restitution, abs=0.003)
