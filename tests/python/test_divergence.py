"""A diverging run stops with SimulationDiverged naming the step and the ball; the events
streamed before it are valid (identical to those of a run that does not stop)."""

from __future__ import annotations

import math

import polars as pl
import pytest

import pmill_rs

# Overlap guard at 0.4 % of R (25 µm): the first hard wall impacts (27 µm at 2 m/s) trip it
# after a few dozen gentler contacts.
FRACTION = 4e-3


def test_simulate_raises_with_step_and_ball(model: pmill_rs.Model) -> None:
    m = model.replace(max_overlap_fraction=FRACTION)
    with pytest.raises(pmill_rs.SimulationDiverged) as ei:
        pmill_rs.simulate(m, revolutions=1, warmup=0, progress=False)
    e = ei.value
    assert isinstance(e, RuntimeError) and isinstance(e, pmill_rs.PmillError)
    assert isinstance(e.step, int) and e.step > 0
    assert isinstance(e.ball, int) and 0 <= e.ball < m.n_balls
    assert e.time == pytest.approx(e.step * m.dt)
    assert e.reason is not None and "overlap" in e.reason
    assert f"step {e.step}" in str(e) and f"ball {e.ball}" in str(e)


def test_events_streamed_before_divergence_are_valid(model: pmill_rs.Model) -> None:
    m = model.replace(max_overlap_fraction=FRACTION)
    got: list[pl.DataFrame] = []
    with pytest.raises(pmill_rs.SimulationDiverged) as ei:
        for batch in pmill_rs.stream(m, revolutions=1, warmup=0, batch_size=8, progress=False):
            got.append(pl.DataFrame(batch))
    e = ei.value
    assert e.time is not None
    streamed = pl.concat(got)
    assert streamed.height > 8, "the test needs events before the divergence"
    assert all(df.height <= 8 for df in got)
    assert (streamed["start_time"] + streamed["duration"] <= e.time + 1e-12).all()
    # The same events as a run without the tight guard, up to the divergence.
    reference = pmill_rs.simulate(
        model, revolutions=e.time / model.revolution_period + 0.01, warmup=0, keep_events=True, progress=False
    )
    assert reference.events is not None
    assert streamed.equals(reference.events.head(streamed.height))
    assert not math.isnan(streamed["e_normal"].sum())


def test_simulation_run_raises_and_keeps_its_state(model: pmill_rs.Model) -> None:
    sim = pmill_rs.Simulation(model.replace(max_overlap_fraction=FRACTION), record_events=True)
    with pytest.raises(pmill_rs.SimulationDiverged) as ei:
        sim.run(1_000_000)
    assert sim.step == ei.value.step
    assert sim.drain_events().num_rows > 0
