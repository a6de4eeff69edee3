"""simulate_many: one Run per model, in order, each equal bit for bit to simulate()'s for
that model alone, with lone mills on threads and with mills stepped together in SIMD lanes
(pmill_rs.Batch); a diverging model and Ctrl-C inside a batch."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import pmill_rs
from pmill_rs import Batch, Model, Simulation, SimulationDiverged


def _models() -> list[Model]:
    base = Model.paper(n_balls=6)
    return [
        base,
        base.with_effect("wall_friction", friction=0.3),
        Model.paper(n_balls=9).with_effect("viscous_drag", coefficient=0.02),
        base.with_effect("rolling_resistance", coefficient=0.02),  # a lane cannot take it
        base.replace(frame="lab"),
        base.with_effect("mill_speed_factor", factor=0.95),
    ]


def _same(a: pmill_rs.Run, b: pmill_rs.Run) -> None:
    assert a.model == b.model and a.steps == b.steps
    assert a.summary == b.summary
    assert a.ledger == b.ledger
    assert a.events is not None and b.events is not None and a.events.height > 0
    assert a.events.equals(b.events)
    assert a.departures.equals(b.departures)
    for name in a.maps:
        assert np.array_equal(np.asarray(a.maps[name]), np.asarray(b.maps[name])), name
    for name in a.histograms:
        assert np.array_equal(np.asarray(a.histograms[name]), np.asarray(b.histograms[name])), name
    for name in a.final_state:
        assert np.array_equal(np.asarray(a.final_state[name]), np.asarray(b.final_state[name])), name


@pytest.fixture(scope="module")
def alone() -> list[pmill_rs.Run]:
    return [
        pmill_rs.simulate(m, revolutions=2, warmup=0.5, keep_events=True, progress=False) for m in _models()
    ]


@pytest.mark.parametrize("lanes", [False, True])
def test_each_run_equals_the_lone_run(alone: list[pmill_rs.Run], lanes: bool) -> None:
    runs = pmill_rs.simulate_many(
        _models(), revolutions=2, warmup=0.5, keep_events=True, progress=False, workers=2, lanes=lanes
    )
    assert len(runs) == len(alone)
    for a, b in zip(runs, alone):
        _same(a, b)


def test_lane_refusal_names_the_reason() -> None:
    sim = Simulation(Model.paper(n_balls=6).with_effect("rolling_resistance", coefficient=0.02))
    assert "rolling" in (Batch.refusal(sim) or "")
    assert Batch.refusal(Simulation(Model.paper(n_balls=6))) is None
    assert Batch.lane_width() in (1, 4, 8)
    with pytest.raises(pmill_rs.InvalidParameterError, match="ball count"):
        Batch([Simulation(Model.paper(n_balls=6)), Simulation(Model.paper(n_balls=7))])


@pytest.mark.parametrize("lanes", [False, True])
def test_a_diverging_model_raises_with_its_index(lanes: bool) -> None:
    base = Model.paper(n_balls=6)
    bad = base.replace(max_overlap_fraction=1e-4)  # the first impact trips the guard
    with pytest.raises(SimulationDiverged) as info:
        pmill_rs.simulate_many([base, bad, base], revolutions=1, warmup=0, progress=False, lanes=lanes)
    assert info.value.step > 0
    assert any("models[1]" in n for n in getattr(info.value, "__notes__", []))


def test_bad_arguments_name_the_field() -> None:
    with pytest.raises(pmill_rs.InvalidParameterError, match="models"):
        pmill_rs.simulate_many([])
    with pytest.raises(pmill_rs.InvalidParameterError, match="workers"):
        pmill_rs.simulate_many([Model.paper()], workers=0)
    with pytest.raises(pmill_rs.InvalidParameterError, match="model"):
        pmill_rs.simulate_many([Model.paper(), "not a model"])  # type: ignore[list-item]


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_sigint_inside_a_batch_raises_keyboard_interrupt() -> None:
    code = (
        "import pmill_rs\n"
        "m = pmill_rs.Model.paper(n_balls=8)\n"
        "pmill_rs.simulate_many([m, m.with_effect('wall_friction', friction=0.3)], revolutions=2000,"
        " progress=False, workers=1, lanes=True)\n"
    )
    p = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        time.sleep(3.0)
        assert p.poll() is None, "the run ended before the signal"
        t0 = time.perf_counter()
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=5.0)
        waited = time.perf_counter() - t0
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode != 0
    assert "KeyboardInterrupt" in err, err
    assert "PanicException" not in err
    assert waited < 3.0
