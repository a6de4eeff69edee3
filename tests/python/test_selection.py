"""Forward selection over the catalog and mis-set parameters (opt-in: ``select=True``,
``parameters=True``), the joint refit and the probabilities of the candidate sets. Small
configurations as in ``test_diagnose.py``; the held-out rates belong to a benchmark."""

from __future__ import annotations

import polars as pl
import pytest

import pmill_rs
from pmill_rs import diagnose, synthetic
from pmill_rs.errors import InvalidParameterError

FILLINGS = (7, 10, 13)
RUN = {"revolutions": 8, "warmup": 3, "top": 2, "grid": 5, "refine": 3, "progress": False, "select": True, "parameters": True}


def test_parameter_candidates() -> None:
    m = pmill_rs.Model.paper()
    s = diagnose.parameter_spec(m, "speed_ratio")
    assert s.kind == "parameter" and s.path == "speed_ratio" and s.null == m.speed_ratio
    assert s.lower < -1.3 < s.upper and s.to_x(s.to_u(-1.3)) == pytest.approx(-1.3)
    assert diagnose.set_params(m, {s.path: -1.3}).speed_ratio == -1.3
    assert diagnose.spec_for(m, "mill_speed_factor").kind == "parameter"
    assert diagnose.spec_for(m, "wall_damping").kind == "effect"
    with pytest.raises(InvalidParameterError):
        diagnose.parameter_spec(m, "colour")
    meas = pl.DataFrame({"observable": ["power_input"], "n_balls": [8], "value": [5.0], "sigma": [0.1], "unit": ["W"]})
    with pytest.raises(InvalidParameterError) as e:
        pmill_rs.diagnose(m, meas, max_effects=0, progress=False)
    assert e.value.field == "max_effects"


def test_two_hidden_effects_are_both_found() -> None:
    hidden = {"wall_damping": {"normal_damping": 1.4e9}, "wall_friction": {"friction": 0.3}}
    meas = synthetic.measurements(hidden=hidden, n_balls=FILLINGS, revolutions=30, noise=0.03, seed=5, progress=False)
    d = pmill_rs.diagnose(pmill_rs.Model.paper(), meas, **RUN)
    got = {c.effect: c for c in d.claimed}
    assert set(got) == {"wall_damping", "wall_friction"}, d.summary()
    assert all(c.kind == "effect" for c in d.claimed)
    assert abs(got["wall_damping"].value / 1.4e9 - 1) < 0.25 and abs(got["wall_friction"].value / 0.3 - 1) < 0.25, d.summary()
    # The path: the score falls at each step.
    p = d.path
    assert p["version"].to_list()[:3] == ["baseline", "+ wall_damping", "+ wall_damping + wall_friction"] or p["version"][1] == "+ wall_friction", p
    assert p["score"].to_list() == sorted(p["score"].to_list(), reverse=True)
    assert p["chi2_dof"][0] > 5 * p["chi2_dof"][-1]
    # The probabilities: one row per set, summing to one, the claimed set most probable.
    pr = d.probabilities
    assert pr is not None and pr["probability"].sum() == pytest.approx(1.0)
    assert set(pr["members"][0].to_list()) == {"wall_damping", "wall_friction"}, pr
    assert "nothing missing" in pr["set"].to_list()
    assert d.fitted_model.get("wall_friction.friction") == pytest.approx(got["wall_friction"].value)


def test_null_data_make_nothing_missing_most_probable() -> None:
    meas = synthetic.measurements(hidden=None, n_balls=FILLINGS, revolutions=30, noise=0.03, seed=6, progress=False)
    d = pmill_rs.diagnose(pmill_rs.Model.paper(), meas, **RUN)
    assert d.claimed == [] and d.fits, d.summary()
    pr = d.probabilities
    assert pr is not None and pr["set"][0] == "nothing missing", pr
    assert pr["probability"].sum() == pytest.approx(1.0)
    assert len(d.path_steps) == 1
