"""Property-based tests (hypothesis) of every input a user gives: Model fields, effect
parameters, expressions, measurement tables, checkpoints and mill files. The property: a
valid result, or an ``InvalidParameterError`` / ``CheckpointError`` naming the problem —
never another exception, a Rust panic, a hang or a crash.

The CI runs a bounded budget (profile ``ci``, 60 examples per test); the documented
command runs the thorough one (2 000 per test, more than 10 000 in all) and prints how
many ran::

    PMILL_HYPOTHESIS_PROFILE=thorough python -m pytest tests/python/test_properties.py \
        -p no:cacheprovider --hypothesis-show-statistics
"""

from __future__ import annotations

import math
import os

import polars as pl
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import pmill_rs  # noqa: E402
from pmill_rs import measurements, millfile  # noqa: E402
from pmill_rs.errors import CheckpointError, InvalidParameterError, PmillError  # noqa: E402

settings.register_profile(
    "ci", max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)
settings.register_profile(
    "thorough", max_examples=2000, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile(os.environ.get("PMILL_HYPOTHESIS_PROFILE", "ci"))

FIELDS = [k for k in pmill_rs.Model.field_units() if k not in ("effects", "expressions")]

#: Anything a user might pass: numbers of every kind and size, NaN, inf, strings, None,
#: containers, bools.
anything = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.booleans(),
    st.none(),
    st.text(max_size=12),
    st.lists(st.floats(), max_size=3),
    st.dictionaries(st.text(max_size=5), st.floats(), max_size=2),
    st.sampled_from([1e300, -1e300, 5e-324, -0.0, 0.0, 1, -1, 19, 20, 1e-6, 3e-6]),
)


def _ok_or_invalid(fn, *args, **kwargs):  # type: ignore[no-untyped-def]
    try:
        return fn(*args, **kwargs)
    except InvalidParameterError as e:
        # The error names the problem: a field and what would be valid.
        assert getattr(e, "field", None), e
        assert str(e), e
        return None


@given(field=st.sampled_from(FIELDS), value=anything)
def test_model_fields(field: str, value: object) -> None:
    m = _ok_or_invalid(pmill_rs.Model, **{field: value})
    if m is not None:
        assert isinstance(m, pmill_rs.Model)
        assert pmill_rs.Model(**m.to_dict()) == m


@given(fields=st.dictionaries(st.sampled_from(FIELDS), anything, max_size=4))
def test_model_field_combinations(fields: dict[str, object]) -> None:
    m = _ok_or_invalid(pmill_rs.Model.paper, **fields)
    if m is not None:
        assert m.dt <= m.max_time_step


EFFECTS = {e.name: list(e.params) for e in pmill_rs.effects.catalog()}


@given(effect=st.sampled_from(sorted(EFFECTS)), data=st.data())
def test_effect_parameters(effect: str, data: st.DataObject) -> None:
    names = EFFECTS[effect] + ["not_a_parameter"]
    params = data.draw(st.dictionaries(st.sampled_from(names), anything, max_size=3))
    m = _ok_or_invalid(pmill_rs.Model.paper().with_effect, effect, **params)
    if m is not None:
        assert effect in m.effects


@given(
    expr=st.text(alphabet="xyrvuspinmadt0123456789.+-*/^()e, _", max_size=30),
    kind=st.sampled_from(["body", "contact"]),
)
def test_expressions(expr: str, kind: str) -> None:
    m = pmill_rs.Model.paper(3, 0.5)
    terms = {"fx": expr} if kind == "body" else {"normal": expr}
    out = _ok_or_invalid(m.with_expression, "e", **terms)
    if out is not None:
        # A valid expression runs, or stops with an error naming step and ball.
        sim = pmill_rs.Simulation(out)
        try:
            sim.run(200)
        except PmillError as e:
            assert "step" in str(e), e


OBSERVABLES = sorted(measurements.OBSERVABLES)
COLUMNS = ["row", "observable", *measurements.CONDITIONS, "value", "sigma", "unit"]
cell = st.one_of(
    st.none(),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-5, 50),
    st.text(max_size=6),
    st.sampled_from(OBSERVABLES + ["W", "-", "1/rev", "s", "us", "deg", "wall", "ball", "flight"]),
)


@given(
    rows=st.lists(
        st.dictionaries(st.sampled_from(COLUMNS), cell, min_size=0, max_size=len(COLUMNS)), max_size=6
    )
)
@settings(suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
def test_measurement_tables(rows: list[dict[str, object]]) -> None:
    # Random columns, units, missing values, duplicates, empty tables: every column as text,
    # as a CSV file would give it.
    cols = sorted({k for r in rows for k in r})
    df = pl.DataFrame(
        {c: [None if r.get(c) is None else str(r.get(c)) for r in rows] for c in cols},
        schema={c: pl.Utf8 for c in cols},
    )
    out = _ok_or_invalid(measurements.load, df, pmill_rs.Model.paper())
    if out is not None:
        assert out.height == df.height  # no row is ever dropped
        assert (out["sigma"] > 0).all() and out["value"].is_finite().all()


_CHECKPOINT = None


def _checkpoint() -> bytes:
    global _CHECKPOINT
    if _CHECKPOINT is None:
        sim = pmill_rs.Simulation(pmill_rs.Model.paper(3, 0.5).with_effect("rolling_resistance"))
        sim.run(3000)
        _CHECKPOINT = sim.checkpoint()
    return _CHECKPOINT


@given(data=st.data())
def test_checkpoints(data: st.DataObject) -> None:
    good = _checkpoint()
    how = data.draw(st.sampled_from(["random", "flip", "truncate", "splice"]))
    if how == "random":
        b = data.draw(st.binary(max_size=200))
    elif how == "flip":
        i = data.draw(st.integers(0, len(good) - 1))
        b = good[:i] + bytes([good[i] ^ data.draw(st.integers(1, 255))]) + good[i + 1 :]
    elif how == "truncate":
        b = good[: data.draw(st.integers(0, len(good) - 1))]
    else:
        i = data.draw(st.integers(0, len(good)))
        b = good[:i] + data.draw(st.binary(max_size=16)) + good[i:]
    try:
        sim = pmill_rs.Simulation.restore(b)
    except CheckpointError as e:
        assert str(e)
        return
    except InvalidParameterError as e:  # a mutated model field: named, as any bad model
        assert getattr(e, "field", None)
        return
    # A flipped bit in a ball's state can restore: it runs or stops with a clear error.
    try:
        sim.run(100)
    except PmillError as e:
        assert str(e)


section = st.sampled_from(list(millfile.SECTIONS) + ["effects.wall_damping", "effects.adhesion", "gearbox"])
toml_value = st.one_of(
    st.floats(allow_nan=False).map(repr),
    st.integers(-3, 40).map(str),
    st.text(alphabet="abcxyz_", max_size=8).map(lambda s: f'"{s}"'),
    st.sampled_from(["true", "[1, 2]", "{a = 1}", "= =", "nan", "inf"]),
)


@given(
    parts=st.lists(
        st.tuples(
            section,
            st.lists(
                st.tuples(
                    st.sampled_from(
                        sorted(
                            {k for v in millfile.SECTIONS.values() for k in v}
                            | {"normal_damping", "strength", "colour"}
                        )
                    ),
                    toml_value,
                ),
                max_size=4,
            ),
        ),
        max_size=4,
    )
)
def test_mill_files(parts: list[tuple[str, list[tuple[str, str]]]]) -> None:
    text = "\n".join(f"[{s}]\n" + "\n".join(f"{k} = {v}" for k, v in kv) for s, kv in parts)
    m = _ok_or_invalid(millfile.loads, text, source="m.toml")
    if m is not None:
        assert millfile.loads(millfile.dumps(m)) == m


def test_the_budget_is_stated() -> None:
    # The profile in use, so that a run's log says how many examples it asked for.
    p = settings.get_profile(os.environ.get("PMILL_HYPOTHESIS_PROFILE", "ci"))
    assert p.max_examples >= 60 and math.isfinite(p.max_examples)
