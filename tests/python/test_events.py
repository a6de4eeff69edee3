"""Collision events: the columns, dtypes and units; bounded streaming that equals the
events of simulate(); Arrow ingestion by polars and pyarrow."""

from __future__ import annotations

import polars as pl
import pytest

import pmill_rs

FLOATS = [
    "start_time",
    "duration",
    "impact_x",
    "impact_y",
    "impact_normal_speed",
    "impact_tangential_speed",
    "max_overlap",
    "peak_normal_force",
    "e_normal",
    "e_tangential_dashpot",
    "e_tangential_slider",
    "e_tangential",
    "e_rolling",
    "e_cohesion",
    "e_other",
]
SCHEMA = {"kind": pl.String, "ball_i": pl.UInt32, "ball_j": pl.UInt32, **{c: pl.Float64 for c in FLOATS}}


def test_columns_and_dtypes(short_run: pmill_rs.Run) -> None:
    ev = short_run.events
    assert ev is not None and ev.height > 100
    assert dict(ev.schema) == SCHEMA
    assert list(pmill_rs.EVENT_COLUMNS) == list(SCHEMA)


def test_ball_j_is_null_exactly_for_the_wall(short_run: pmill_rs.Run) -> None:
    ev = short_run.events
    assert ev is not None
    assert set(ev["kind"].unique()) == {"ball-ball", "ball-wall"}
    wall = ev["kind"] == "ball-wall"
    assert (ev["ball_j"].is_null() == wall).all()
    bb = ev.filter(~wall)
    assert (bb["ball_i"] < bb["ball_j"]).all()
    assert (ev["ball_i"] < short_run.model.n_balls).all()


def test_event_values_are_physical(short_run: pmill_rs.Run) -> None:
    ev = short_run.events
    assert ev is not None
    assert (ev["duration"] > 0).all()
    assert (ev["max_overlap"] > 0).all()
    assert (ev["peak_normal_force"] >= 0).all()
    assert (ev["e_normal"] >= 0).all()
    r = (ev["impact_x"] ** 2 + ev["impact_y"] ** 2).sqrt()
    assert (r <= short_run.model.vial_radius * (1 + 1e-9)).all()
    tan = ev["e_tangential_dashpot"] + ev["e_tangential_slider"]
    assert ((ev["e_tangential"] - tan).abs() <= 1e-15).all()
    # Recorded events start after the warm-up... or straddle it.
    t_warm = short_run.warmup * short_run.model.revolution_period
    assert ((ev["start_time"] + ev["duration"]) >= t_warm - 1e-9).all()


def test_units_in_arrow_metadata(model: pmill_rs.Model) -> None:
    pa = pytest.importorskip("pyarrow")
    sim = pmill_rs.Simulation(model, record_events=True)
    sim.run(20_000)
    rb = pa.record_batch(sim.drain_events())
    units = {f.name: f.metadata[b"unit"].decode() for f in rb.schema}
    assert units == pmill_rs.EVENT_COLUMNS
    assert rb.schema.field("ball_j").nullable
    assert pa.types.is_uint32(rb.schema.field("ball_i").type)


def test_empty_batch_carries_the_schema(model: pmill_rs.Model) -> None:
    sim = pmill_rs.Simulation(model, record_events=True)
    b = sim.drain_events()
    assert b.num_rows == 0
    df = pl.DataFrame(b)
    assert df.height == 0 and dict(df.schema) == SCHEMA
    pa = pytest.importorskip("pyarrow")
    assert pa.record_batch(b).num_rows == 0


def test_recording_off_keeps_nothing(model: pmill_rs.Model) -> None:
    sim = pmill_rs.Simulation(model)
    sim.run(20_000)
    assert sim.pending_events() == 0
    sim.set_record_events(True)
    sim.run(20_000)
    n = sim.pending_events()
    assert n > 0
    part = sim.drain_events(max_events=3)
    assert part.num_rows == 3 and sim.pending_events() == n - 3
    assert sim.drain_events().num_rows == n - 3
    assert sim.pending_events() == 0


def test_stream_equals_simulate_and_is_bounded(model: pmill_rs.Model, short_run: pmill_rs.Run) -> None:
    size = 100
    batches = list(pmill_rs.stream(model, revolutions=2, warmup=1, batch_size=size, progress=False))
    rows = [b.num_rows for b in batches]
    assert len(batches) > 3
    assert all(r == size for r in rows[:-1]) and 0 < rows[-1] <= size
    streamed = pl.concat([pl.DataFrame(b) for b in batches])
    assert short_run.events is not None
    assert streamed.equals(short_run.events)


def test_stream_gives_the_run_at_the_end(model: pmill_rs.Model, short_run: pmill_rs.Run) -> None:
    s = pmill_rs.stream(model, revolutions=2, warmup=1, batch_size=1 << 20, progress=False)
    assert isinstance(s, pmill_rs.EventStream)
    batches = list(s)
    assert len(batches) == 1
    assert s.summary() == short_run.summary
    assert s.simulation.step == short_run.steps


def test_stream_without_events_yields_the_schema() -> None:
    # Balls start at rest; the first wall impact comes after about 7.8 ms (0.09 rev).
    batches = list(pmill_rs.stream(revolutions=0.05, warmup=0, progress=False))
    assert sum(b.num_rows for b in batches) == 0
    assert dict(pl.DataFrame(batches[0]).schema) == SCHEMA


def test_pyarrow_reads_batches(model: pmill_rs.Model) -> None:
    pa = pytest.importorskip("pyarrow")
    batches = list(pmill_rs.stream(model, revolutions=0.5, warmup=0, batch_size=50, progress=False))
    table = pa.Table.from_batches([pa.record_batch(b) for b in batches])
    df = pl.DataFrame(batches[0])
    assert table.num_rows == sum(b.num_rows for b in batches)
    assert table.slice(0, df.height).to_pydict()["start_time"] == df["start_time"].to_list()
