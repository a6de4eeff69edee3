"""The camera tracks as an experiment of their own weight (pmill_rs.diagnosis.camera): a
candidate whose force the tracks cannot show at any value is refuted, a contact effect is
refuted beside a body force the tracks show and another candidate explains, and a drag's
value is measured by the tracks."""

from __future__ import annotations

import functools
import math
from types import SimpleNamespace

import polars as pl
import pytest

import pmill_rs
from pmill_rs import synthetic
from pmill_rs.diagnosis import camera, rivals
from pmill_rs.diagnosis.candidates import candidate_specs

MODEL = pmill_rs.Model.paper()
SPECS = {s.effect: s for s in candidate_specs(MODEL, None, False)}


@functools.cache
def tracks_with(effect: str | None, value: float = 0.0) -> pl.DataFrame:
    """0.25 s at 10 kHz of 6 and 10 balls at 250 rpm, 20 µm noise, with a hidden catalog
    effect (None: the plain model)."""
    parts = []
    for n in (6, 10):
        m = pmill_rs.Model.paper(n_balls=n, rpm=250.0)
        hidden = None if effect is None else (lambda mm, e=effect, v=value: _with(mm, e, v))
        t = synthetic.trajectory(
            m, hidden, revolutions=0.25 / m.revolution_period, warmup=3, position_noise=20e-6, seed=n
        )
        parts.append(t.with_columns(pl.lit(n).alias("n_balls"), pl.lit(250.0).alias("rpm")))
    return pl.concat(parts)


def _with(m, effect: str, value: float):
    param = {"viscous_drag": "coefficient", "floor_friction": "friction"}[effect]
    return m.with_effect(effect, **{param: value})


def candidate(effect: str, value: float, error: float) -> SimpleNamespace:
    return SimpleNamespace(effect=effect, spec=SPECS[effect], value=value, error=error, refined=True)


def test_a_drag_is_measured_and_a_floor_friction_refuted_by_tracks_of_a_drag() -> None:
    tr = tracks_with("viscous_drag", 0.1)
    out = camera.track_tests(
        tr,
        MODEL,
        [
            candidate("floor_friction", 0.5, 0.3),
            candidate("viscous_drag", 0.07, 0.02),
            candidate("rolling_resistance", 0.05, 0.02),
        ],
    )
    drag, floor, roll = out["viscous_drag"], out["floor_friction"], out["rolling_resistance"]
    # The drag at its mill value (−30 %) leaves a force; the tracks' value is the truth.
    assert drag.seen and not drag.refuted
    assert drag.value == pytest.approx(0.1, rel=0.02) and 0 < drag.error < 0.005
    # No floor friction makes a force linear in the slip over the tracks' speeds.
    assert floor.seen and floor.refuted.startswith("the camera tracks refute it") and floor.left
    # A rolling resistance acts only in contact: it cannot make the force the drag explains.
    assert not roll.seen and "viscous_drag explains" in roll.refuted


def test_a_floor_friction_is_explained_and_a_drag_refuted_by_tracks_of_a_floor_friction() -> None:
    tr = tracks_with("floor_friction", 0.5)
    out = camera.track_tests(
        tr, MODEL, [candidate("floor_friction", 0.4, 0.1), candidate("viscous_drag", 0.05, 0.02)]
    )
    floor, drag = out["floor_friction"], out["viscous_drag"]
    assert floor.seen and not floor.refuted and floor.best == pytest.approx(0.5, rel=0.05)
    assert drag.seen and drag.refuted and "|u|u" in drag.left
    # The friction's force is linear in μ, and so is the u term of the regression: the tracks
    # measure μ where that term vanishes (checked: the regression there selects nothing).
    assert floor.value == pytest.approx(0.5, rel=0.05) and 0 < floor.error < 0.1


def test_plain_tracks_put_a_drag_claim_at_its_null_and_leave_contact_effects_alone() -> None:
    tr = tracks_with(None)
    out = camera.track_tests(
        tr, MODEL, [candidate("viscous_drag", 0.05, 0.02), candidate("wall_friction", 0.4, 0.1)]
    )
    drag, wall = out["viscous_drag"], out["wall_friction"]
    assert drag.seen and not drag.refuted and drag.value == 0.0 and 0 < drag.error < 0.005
    assert not wall.seen and not wall.refuted
    # The tracks alone put it at its null, however far the mill fit: its gain comes from
    # something else. A drag the tracks measure at 0.2 is not at its null.
    rec = SimpleNamespace(error_scale=1.0)
    assert camera.at_null(drag, SimpleNamespace(value=0.05, error=0.02, robustness=rec), 0.0)
    assert camera.at_null(drag, SimpleNamespace(value=0.3, error=0.01, robustness=rec), 0.0)
    measured = camera.TrackTest("viscous_drag", seen=True, best=0.2, value=0.2, error=0.0003)
    assert not camera.at_null(measured, SimpleNamespace(value=0.149, error=0.034, robustness=rec), 0.0)
    # Without tracks nothing is tested.
    assert camera.track_tests(None, MODEL, [candidate("viscous_drag", 0.05, 0.02)]) == {}


def test_two_measurements_combine_by_precision_and_disagreeing_ones_do_not() -> None:
    v, e = camera.combined(0.149, 0.034, 0.2, 0.0003)
    assert v == pytest.approx(0.2 - 0.051 * 0.0003**2 / (0.034**2 + 0.0003**2), rel=1e-12)
    assert e == pytest.approx(1 / math.sqrt(1 / 0.034**2 + 1 / 0.0003**2), rel=1e-12)
    assert camera.combined(0.10, 0.01, 0.2, 0.0003) is None  # 10 errors apart
    assert camera.combined(0.1, 0.0, 0.2, 0.01) is None and camera.combined(math.nan, 1, 0.2, 0.01) is None


def test_claim_values_take_the_tracks_measurement_and_say_so() -> None:
    t = camera.TrackTest("viscous_drag", seen=True, best=0.2, value=0.2, error=0.0003)
    c = SimpleNamespace(
        effect="viscous_drag", path="viscous_drag.coefficient", robustness=SimpleNamespace(camera=t)
    )
    values, errors = {c.path: 0.149}, {c.path: 0.034}
    clauses = camera.with_track_values([c], values, errors)
    assert values[c.path] == pytest.approx(0.2, abs=1e-5) and errors[c.path] < 0.0003
    assert clauses[c.path] == (
        "; viscous_drag's value is the camera tracks' (0.2 ± 0.0003) and the mill rows'"
        " (0.149 ± 0.034) together"
    )
    values, errors = {c.path: 0.10}, {c.path: 0.01}
    assert "more than 3 errors apart" in camera.with_track_values([c], values, errors)[c.path]
    assert values[c.path] == 0.10


def test_a_rival_the_tracks_refute_is_no_a_or_b_with_the_lead() -> None:
    def rec(passes: bool, refuted: str = "") -> SimpleNamespace:
        return SimpleNamespace(passes=passes, refuted_by_tracks=bool(refuted), jitter=1.0)

    lead = SimpleNamespace(effect="viscous_drag", robustness=rec(True))
    fragile = SimpleNamespace(effect="floor_friction", robustness=rec(False))
    refuted = SimpleNamespace(effect="floor_friction", robustness=rec(False, "refuted"))
    gain = {id(lead): 25.0, id(fragile): 25.3, id(refuted): 25.3}.__getitem__

    def g(c):
        return gain(id(c))

    assert rivals.outranked(lead, [lead, fragile], g) == [fragile]
    assert rivals.outranked(lead, [lead, refuted], g) == []
