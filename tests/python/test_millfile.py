"""Mill description files (TOML): the shipped P5 preset, an exact round trip over many
random models, and errors that name the key and its line."""

from __future__ import annotations

import math
import random

import pytest

import pmill_rs
from pmill_rs import millfile
from pmill_rs.errors import InvalidParameterError


def test_p5_preset_is_the_papers_model() -> None:
    assert millfile.preset("p5") == pmill_rs.Model.paper(8, 0.5)
    with pytest.raises(InvalidParameterError, match="p5"):
        millfile.preset("pulverisette-7")


def _random_model(rng: random.Random) -> pmill_rs.Model:
    n = rng.randint(1, 12)
    kw = {
        "n_balls": n,
        "ball_radius": rng.uniform(4e-3, 6.35e-3),
        "ball_density": rng.uniform(2000, 16000),
        "arm_radius": rng.uniform(0.05, 0.3),
        "arm_speed": rng.choice([-1, 1]) * rng.uniform(5, 60),
        "speed_ratio": rng.uniform(-3, -0.5),
        "vial_radius": 0.032,
        "spin_up_time": rng.choice([0.0, rng.uniform(0, 0.1)]),
        "normal_damping": rng.uniform(1e8, 3e9),
        "friction": rng.uniform(0, 1),
        "frame": rng.choice(["rotating", "lab"]),
        "departure_rule": rng.choice(["flight", "radial"]),
        "departure_rearm_angle": rng.uniform(0, math.pi),
        "map_bins": rng.randint(5, 80),
        "histogram_bin": 10 ** rng.uniform(-5, -2),
        "start": rng.randint(0, 1000),
        "dt": 5e-7,
    }
    m = pmill_rs.Model(**kw)
    for e in rng.sample([e.name for e in pmill_rs.effects.catalog() if e.name != "hertz"], rng.randint(0, 3)):
        m = m.with_effect(e)
    if rng.random() < 0.3:
        m = m.with_expression("drag", fx="-c*ux", fy="-c*uy", c=rng.uniform(0, 0.1))
    return m


def test_round_trip_is_exact_for_random_models(tmp_path) -> None:  # type: ignore[no-untyped-def]
    # Property: loads(dumps(m)) == m, for 300 models drawn with a fixed seed (fields across
    # their ranges, random catalog effects, an expression).
    rng = random.Random(20261218)
    for k in range(300):
        m = _random_model(rng)
        text = millfile.dumps(m)
        back = millfile.loads(text)
        assert back == m, (k, text)
        assert back.to_dict() == m.to_dict()
    path = tmp_path / "mill.toml"
    m.to_toml(path)
    assert pmill_rs.Model.from_toml(path) == m
    assert pmill_rs.Model.from_toml(str(path)) == m
    assert pmill_rs.Model.from_toml(m.to_toml()) == m


@pytest.mark.parametrize(
    ("text", "field", "line"),
    [
        ("[mill]\nrpm = 300\n\n[balls]\ncount = -3\n", "balls.count", 5),
        ("[balls]\nradius = 0.006\nnumber = 8\n", "balls.number", 3),
        ("[mill]\nvial_radius = 0.0\n", "mill.vial_radius", 2),
        ("[mill]\nrpm = 300\narm_speed = 31.4\n", "mill.rpm", 2),
        ('[counting]\ndeparture_rule = "sometimes"\n', "counting.departure_rule", 2),
        ('[contact]\n\nfriction = "high"\n', "contact.friction", 3),
        ("[effects.wall_damping]\nnormal_damping = -1.0\n", "effects.wall_damping", 1),
        ("[effects.magic]\nx = 1.0\n", "effects.magic", 1),
    ],
)
def test_a_bad_value_names_the_key_and_the_line(text: str, field: str, line: int) -> None:
    with pytest.raises(InvalidParameterError) as e:
        millfile.loads(text, source="m.toml")
    assert e.value.field == field  # type: ignore[attr-defined]
    assert f"m.toml, line {line}" in str(e.value), str(e.value)


def test_malformed_toml_and_unknown_sections_are_refused(tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(InvalidParameterError, match="line 2"):
        millfile.loads("[mill]\nrpm = = 3\n")
    with pytest.raises(InvalidParameterError, match=r"\[gearbox\].*line 1"):
        millfile.loads("[gearbox]\nratio = 2\n", source="m.toml")
    with pytest.raises(InvalidParameterError, match="cannot be read"):
        millfile.load(tmp_path / "missing.toml")
    # A key left out keeps the paper's value.
    assert millfile.loads("[balls]\ncount = 12\n") == pmill_rs.Model.paper(12, 0.5)
