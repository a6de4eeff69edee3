"""Every bad input of the issue raises InvalidParameterError (a ValueError) whose message
names the field, the value and what would be valid; none reaches Python as a panic."""

from __future__ import annotations

import math
import re
from typing import Any, Callable

import pytest

import pmill_rs
from pmill_rs import InvalidParameterError, Model, PmillError

NAN, INF = math.nan, math.inf


def _check(err: InvalidParameterError, field: str, value: Any) -> None:
    msg = str(err)
    assert isinstance(err, ValueError) and isinstance(err, PmillError)
    assert err.field == field, (err.field, msg)
    assert field in msg, msg
    assert err.value is not None and err.value in msg, (err.value, msg)
    assert err.expected, msg
    if isinstance(value, float) and math.isnan(value):
        assert "nan" in err.value.lower()
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        assert float(err.value) == pytest.approx(value), (err.value, value)


# Non-positive or non-finite sizes, masses (density), speeds and coefficients.
FIELD_CASES = [
    ("ball_radius", 0.0),
    ("ball_radius", -6.35e-3),
    ("ball_radius", NAN),
    ("ball_radius", INF),
    ("vial_radius", 0.0),
    ("vial_radius", NAN),
    ("arm_radius", -0.1),
    ("arm_radius", INF),
    ("ball_density", 0.0),
    ("ball_density", -7800.0),
    ("ball_density", NAN),
    ("arm_speed", 0.0),
    ("arm_speed", NAN),
    ("arm_speed", INF),
    ("speed_ratio", 1.0),
    ("speed_ratio", NAN),
    ("spin_up_time", -1.0),
    ("normal_stiffness", 0.0),
    ("normal_stiffness", -1.0),
    ("normal_stiffness", NAN),
    ("normal_damping", -1.0),
    ("normal_damping", INF),
    ("tangential_stiffness", 0.0),
    ("tangential_stiffness", NAN),
    ("tangential_damping", -460.0),
    ("friction", -0.1),
    ("friction", NAN),
    ("dt", 0.0),
    ("dt", -1e-6),
    ("dt", NAN),
    ("departure_min_flight", 0.0),
    ("departure_rearm_time", -1.0),
    ("departure_rearm_angle", -0.1),
    ("departure_rearm_angle", NAN),
    ("histogram_bin", 0.0),
    ("max_overlap_fraction", 0.0),
    ("max_overlap_fraction", 2.0),
    ("map_bins", 0),
    ("histogram_bins", 0),
]


@pytest.mark.parametrize(("field", "value"), FIELD_CASES)
def test_out_of_range_field(field: str, value: float) -> None:
    with pytest.raises(InvalidParameterError) as ei:
        Model(**{field: value})
    _check(ei.value, field, value)
    # The same through replace() and the preset.
    with pytest.raises(InvalidParameterError):
        Model().replace(**{field: value})
    with pytest.raises(InvalidParameterError):
        Model.paper(n_balls=4, **{field: value})


def test_rpm_non_finite() -> None:
    with pytest.raises(InvalidParameterError, match="arm_speed"):
        Model(rpm=NAN)


@pytest.mark.parametrize("n", [0, 20, 50])
def test_too_many_balls_names_the_maximum(n: int) -> None:
    with pytest.raises(InvalidParameterError) as ei:
        Model.paper(n_balls=n)
    _check(ei.value, "n_balls", n)
    assert "19" in str(ei.value)


def test_negative_ball_count() -> None:
    with pytest.raises(InvalidParameterError) as ei:
        Model(n_balls=-3)
    _check(ei.value, "n_balls", -3)


def test_maximum_depends_on_the_geometry() -> None:
    m = Model(ball_radius=3e-3)
    with pytest.raises(InvalidParameterError) as ei:
        m.replace(n_balls=m.max_balls + 1)
    assert str(m.max_balls) in str(ei.value)


@pytest.mark.parametrize("radius", [0.032, 0.04])
def test_ball_too_big_for_the_vial(radius: float) -> None:
    with pytest.raises(InvalidParameterError) as ei:
        Model(ball_radius=radius)
    _check(ei.value, "ball_radius", radius)
    assert "vial_radius" in str(ei.value)


def test_time_step_too_large_says_what_is_stable() -> None:
    with pytest.raises(InvalidParameterError) as ei:
        Model(dt=1e-4)
    err = ei.value
    assert err.field == "dt"
    msg = str(err)
    assert "dt" in msg and "1e-4" in msg
    assert "dt <=" in msg
    named = float(re.search(r"dt <= ([0-9.e+-]+) s", msg).group(1))  # type: ignore[union-attr]
    assert named == pytest.approx(Model().max_time_step, rel=1e-3)
    # The value it names is accepted.
    Model(dt=named * 0.999)


@pytest.mark.parametrize(
    ("call", "field", "value"),
    [
        (lambda: Model(frame="inertial"), "frame", "inertial"),
        (lambda: pmill_rs.drop_test(Model(), 2.0, "floor"), "surface", "floor"),
        (lambda: Model(colour="red"), "Model field", "colour"),
        (lambda: Model.paper(restitution=0.4), "restitution", 0.4),
    ],
    ids=["frame", "surface", "field", "restitution-preset"],
)
def test_unknown_names(call: Callable[[], Any], field: str, value: Any) -> None:
    with pytest.raises(InvalidParameterError) as ei:
        call()
    err = ei.value
    assert err.field == field
    assert str(value) in str(err)
    assert err.expected


def test_unknown_field_lists_the_valid_ones() -> None:
    with pytest.raises(InvalidParameterError) as ei:
        Model(ball_radious=6e-3)
    msg = str(ei.value)
    assert "ball_radious" in msg
    for name in ("ball_radius", "n_balls", "normal_damping", "rpm"):
        assert name in msg


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("ball_radius", "big"),
        ("ball_radius", True),
        ("ball_radius", None),
        ("dt", [1e-6]),
        ("friction", b"0.6"),
        ("n_balls", 8.5),
        ("n_balls", 8.0),
        ("n_balls", True),
        ("n_balls", "8"),
        ("map_bins", False),
        ("frame", 3),
    ],
)
def test_wrong_types(field: str, value: Any) -> None:
    with pytest.raises(InvalidParameterError) as ei:
        Model(**{field: value})
    err = ei.value
    assert err.field == field
    assert repr(value) in str(err)


def test_bad_drop_test_speed() -> None:
    for v in (0.0, -2.0, NAN, INF):
        with pytest.raises(InvalidParameterError) as ei:
            pmill_rs.drop_test(Model(), v)
        assert ei.value.field == "impact_speed"
    with pytest.raises(InvalidParameterError):
        pmill_rs.drop_test(Model(), "fast")  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError):
        pmill_rs.drop_test(Model(), 2.0, 3)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"revolutions": 0}, "revolutions"),
        ({"revolutions": -1}, "revolutions"),
        ({"revolutions": NAN}, "revolutions"),
        ({"revolutions": INF}, "revolutions"),
        ({"revolutions": "5"}, "revolutions"),
        ({"revolutions": True}, "revolutions"),
        ({"warmup": -1}, "warmup"),
        ({"warmup": NAN}, "warmup"),
        ({"chunk_steps": 0}, "chunk_steps"),
        ({"chunk_steps": 1.5}, "chunk_steps"),
        ({"progress": "yes"}, "progress"),
        ({"model": "P5"}, "model"),
    ],
)
def test_bad_run_arguments(kwargs: dict[str, Any], field: str) -> None:
    with pytest.raises(InvalidParameterError) as ei:
        pmill_rs.simulate(**kwargs)
    assert ei.value.field == field
    assert field in str(ei.value)
    # stream() checks its arguments when called, before the first batch.
    with pytest.raises(InvalidParameterError):
        pmill_rs.stream(**kwargs)


@pytest.mark.parametrize("size", [0, -1, 2.5, None])
def test_bad_batch_size(size: Any) -> None:
    with pytest.raises(InvalidParameterError) as ei:
        pmill_rs.stream(batch_size=size)
    assert ei.value.field == "batch_size"


def test_bad_simulation_calls(model: Model) -> None:
    sim = pmill_rs.Simulation(model)
    with pytest.raises(InvalidParameterError):
        sim.run(-1)
    with pytest.raises(InvalidParameterError):
        sim.steps_for_revolutions(NAN)
    with pytest.raises(InvalidParameterError):
        sim.steps_for_revolutions(-1.0)
    with pytest.raises(InvalidParameterError):
        sim.drain_events(0)
    with pytest.raises(InvalidParameterError):
        sim.set_trajectory_sampling(-5)
    with pytest.raises(TypeError):
        pmill_rs.Simulation("model")  # type: ignore[arg-type]


def test_checkpoint_errors() -> None:
    for data in (b"", b"not a checkpoint", b"PMILLCK\0\x01\x00\x00\x00garbage", b"PMILLCK\0\x63\x00\x00\x00"):
        with pytest.raises(pmill_rs.CheckpointError):
            pmill_rs.Simulation.restore(data)


def test_no_panic_reaches_python(model: Model) -> None:
    """Corrupted checkpoints, extreme but valid models: errors are PmillErrors, never panics."""
    import random

    sim = pmill_rs.Simulation(model)
    sim.run(2000)
    good = sim.checkpoint()
    rng = random.Random(1)
    for k in range(200):
        data = bytearray(good)
        for _ in range(1 + k % 4):
            data[rng.randrange(12, len(data))] = rng.randrange(256)
        if k % 5 == 0:
            data = data[: rng.randrange(12, len(data))]
        try:
            s = pmill_rs.Simulation.restore(bytes(data))
            s.run(200)
            s.summary(), s.maps(), s.state(), s.drain_events(), s.departures()
        except PmillError:
            pass
        except BaseException as e:  # noqa: BLE001 - the point is to see any escape
            assert type(e).__name__ != "PanicException", repr(e)
            raise


@pytest.mark.parametrize("detached", [False, True])
def test_a_rust_panic_becomes_pmill_error(detached: bool) -> None:
    from pmill_rs import _core

    with pytest.raises(PmillError, match="internal error.*report") as ei:
        _core._panic_for_tests(detached)
    assert type(ei.value).__name__ == "PmillError"
