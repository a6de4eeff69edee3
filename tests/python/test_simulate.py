"""simulate(): the Run, its summary, maps, histograms, state; determinism; checkpoints."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import polars as pl
import pytest

import pmill_rs

SUMMARY_FIELDS = {
    "revolutions",
    "period",
    "n_balls",
    "departures",
    *(
        f"{name}{suffix}"
        for name in (
            "slip_factor",
            "energy_normal",
            "energy_tangential",
            "energy_total",
            "power_normal",
            "power_tangential",
            "power_total",
            "power_input",
            "impacts_per_rev",
        )
        for suffix in ("", "_stderr")
    ),
}


def test_run_fields(short_run: pmill_rs.Run, model: pmill_rs.Model) -> None:
    r = short_run
    assert r.model == model
    assert r.revolutions == 2 and r.warmup == 1
    sim = pmill_rs.Simulation(model)
    assert r.steps == sim.steps_for_revolutions(1) + sim.steps_for_revolutions(2)
    assert r.wall_time_s > 0 and r.steps_per_second > 0
    assert isinstance(r.events, pl.DataFrame)
    assert isinstance(r.departures, pl.DataFrame)
    assert r.departures.columns == ["ball", "time", "x", "y", "vx", "vy", "angle", "from_wall"]
    assert "events" not in repr(r)


def test_summary_fields_and_units(short_run: pmill_rs.Run) -> None:
    s = short_run.summary
    assert {f.name for f in dataclasses.fields(s)} == SUMMARY_FIELDS
    assert set(s.to_dict()) == SUMMARY_FIELDS == set(s.units())
    assert s.revolutions == 2 and s.n_balls == 8
    assert s.period == pytest.approx(short_run.model.revolution_period)
    assert 0.0 <= s.slip_factor <= 1.0
    assert s.slip_factor == pytest.approx(1 - s.departures / (s.n_balls * s.revolutions))
    assert s.energy_total == pytest.approx(s.energy_normal + s.energy_tangential, rel=1e-9)
    assert s.power_total == pytest.approx(s.energy_total / s.period)
    assert s.power_input > 0 and s.impacts_per_rev > 0
    assert s.units()["energy_normal"] == "J/rev" and s.units()["power_total"] == "W"
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.slip_factor = 0.0  # type: ignore[misc]
    text = str(s)
    for word in ("slip_factor", "energy_normal", "J/rev", "W", "power_input", "impacts_per_rev"):
        assert word in text


def test_departures_match_summary(short_run: pmill_rs.Run) -> None:
    assert short_run.departures.height == short_run.summary.departures


def test_maps_sum_to_the_impact_count(short_run: pmill_rs.Run) -> None:
    maps, ev, s = short_run.maps, short_run.events, short_run.summary
    assert ev is not None
    n = ev.height
    assert n == round(s.impacts_per_rev * s.revolutions)
    for key in ("count", "e_normal", "e_tangential"):
        a = maps[key]
        assert isinstance(a, np.ndarray) and a.dtype == np.float64 and a.shape == (41, 41)
    assert maps["count"].sum() == n
    assert maps["e_normal"].sum() == pytest.approx(ev["e_normal"].sum(), rel=1e-9)
    assert maps["e_tangential"].sum() == pytest.approx(ev["e_tangential"].sum(), rel=1e-9)
    hw = short_run.model.vial_radius
    assert maps["extent"] == (-hw, hw, -hw, hw)
    # [row = y, col = x]: the cell of each impact holds it.
    b = maps["bins"]
    ix = np.clip(np.floor((ev["impact_x"].to_numpy() + hw) / (2 * hw) * b), 0, b - 1).astype(int)
    iy = np.clip(np.floor((ev["impact_y"].to_numpy() + hw) / (2 * hw) * b), 0, b - 1).astype(int)
    counts = np.zeros((b, b))
    np.add.at(counts, (iy, ix), 1.0)
    assert np.array_equal(counts, maps["count"])


def test_histograms(short_run: pmill_rs.Run) -> None:
    h, ev = short_run.histograms, short_run.events
    assert ev is not None
    assert h["bin_width"] == 1e-3
    assert h["normal"].sum() == h["tangential"].sum() == ev.height
    assert len(h["edges"]) == len(h["normal"]) + 1 == 101
    assert h["edges"][1] == pytest.approx(1e-3)


def test_final_state(short_run: pmill_rs.Run) -> None:
    st = short_run.final_state
    n = short_run.model.n_balls
    assert st["positions"].shape == (n, 2) and st["velocities"].shape == (n, 2)
    assert st["spin"].shape == (n,)
    assert st["frame"] == "rotating"
    assert np.array_equal(st["positions"], st["raw_positions"])
    r = np.hypot(st["positions"][:, 0], st["positions"][:, 1])
    assert (r <= short_run.model.vial_radius).all()
    assert st["step"] == short_run.steps


def test_ledger(short_run: pmill_rs.Run) -> None:
    led = short_run.ledger
    assert led["work_input"] == pytest.approx(led["work_wall"] + led["work_pseudo"] + led["work_body"])
    assert led["dissipated"] > 0


def test_deterministic(model: pmill_rs.Model, short_run: pmill_rs.Run) -> None:
    again = pmill_rs.simulate(model, revolutions=2, warmup=1, keep_events=True, progress=False)
    assert again.summary == short_run.summary
    assert again.events is not None and short_run.events is not None
    assert again.events.equals(short_run.events)
    assert np.array_equal(again.final_state["raw_positions"], short_run.final_state["raw_positions"])
    # The chunking does not change the result.
    chunked = pmill_rs.simulate(model, revolutions=2, warmup=1, progress=False, chunk_steps=7_777)
    assert chunked.summary == short_run.summary
    assert chunked.events is None


def _same_state(a: pmill_rs.Simulation, b: pmill_rs.Simulation) -> None:
    sa, sb = a.state(), b.state()
    assert sa.keys() == sb.keys()
    for k in sa:
        if isinstance(sa[k], np.ndarray):
            assert np.array_equal(sa[k], sb[k]), k
        else:
            assert sa[k] == sb[k], k


def test_checkpoint_round_trip_is_bit_exact(model: pmill_rs.Model) -> None:
    k, more = 30_000, 25_000
    whole = pmill_rs.Simulation(model, record_events=True)
    whole.run(k + more)

    first = pmill_rs.Simulation(model, record_events=True)
    first.run(k)
    data = first.checkpoint()
    assert isinstance(data, bytes)
    second = pmill_rs.Simulation.restore(data)
    assert second.step == k and second.time == first.time
    _same_state(first, second)
    second.run(more)

    _same_state(whole, second)
    assert whole.summary() == second.summary() or all(
        (math.isnan(x) and math.isnan(y)) or x == y
        for x, y in zip(whole.summary().values(), second.summary().values())
    )
    assert whole.ledger() == second.ledger()
    for key in ("count", "e_normal", "e_tangential"):
        assert np.array_equal(whole.maps()[key], second.maps()[key])
    # Undrained events travel in the checkpoint.
    assert pl.DataFrame(whole.drain_events()).equals(pl.DataFrame(second.drain_events()))


def test_run_checkpoint_continues(model: pmill_rs.Model) -> None:
    run = pmill_rs.simulate(model, revolutions=0.5, warmup=0, progress=False)
    sim = pmill_rs.Simulation.restore(run.checkpoint())
    assert sim.step == run.steps
    assert sim.model == model
    sim.run(1000)
    assert sim.step == run.steps + 1000


def test_checkpoint_refuses_half_drained_events(model: pmill_rs.Model) -> None:
    sim = pmill_rs.Simulation(model, record_events=True)
    sim.run(30_000)
    assert sim.pending_events() > 2
    sim.drain_events(max_events=1)
    with pytest.raises(pmill_rs.CheckpointError, match="drain_events"):
        sim.checkpoint()
    sim.drain_events()
    pmill_rs.Simulation.restore(sim.checkpoint())


def test_simulation_pieces(model: pmill_rs.Model) -> None:
    sim = pmill_rs.Simulation(model)
    assert sim.step == 0 and sim.time == 0.0 and sim.n_balls == 8
    assert sim.model == model
    assert sim.steps_for_revolutions(1) == round(model.revolution_period / model.dt)
    sim.run(10_000)
    assert sim.step == 10_000 and sim.time == pytest.approx(0.01)
    assert sim.kinetic_energy() > 0
    assert sim.stored_energy() >= 0
    assert "Simulation(" in repr(sim)
    sim.set_trajectory_sampling(1000)
    sim.run(5000)
    tr = pl.DataFrame(sim.drain_trajectory())
    assert tr.height == 5 * 8
    assert tr.columns == ["time", "ball", "x", "y", "vx", "vy", "spin"]


def test_lab_frame_runs(model: pmill_rs.Model) -> None:
    lab = model.replace(frame="lab")
    run = pmill_rs.simulate(lab, revolutions=1, warmup=0.2, keep_events=True, progress=False)
    assert run.final_state["frame"] == "lab"
    r = np.hypot(*run.final_state["positions"].T)
    assert (r <= lab.vial_radius).all()
    assert run.events is not None and run.events.height > 0
    assert run.summary.revolutions == 1


def test_progress_bar(model: pmill_rs.Model, capsys: pytest.CaptureFixture[str]) -> None:
    pmill_rs.simulate(model, revolutions=0.3, warmup=0, progress=True)
    err = capsys.readouterr().err
    assert "rev" in err and "steps/s" in err and err.endswith("\n")
    pmill_rs.simulate(model, revolutions=0.3, warmup=0, progress=False)
    assert capsys.readouterr().err == ""
    # Default: only on a terminal (pytest's capture is not one).
    pmill_rs.simulate(model, revolutions=0.3, warmup=0)
    assert capsys.readouterr().err == ""


def test_pickle_and_deepcopy_go_through_the_checkpoint(model: pmill_rs.Model) -> None:
    import copy
    import pickle

    sim = pmill_rs.Simulation(model)
    sim.run(12_345)
    for clone in (pickle.loads(pickle.dumps(sim)), copy.deepcopy(sim)):
        _same_state(sim, clone)
        clone.run(1000)
    assert sim.step == 12_345


def test_reverse_rotation_mirrors_the_forward_run() -> None:
    # A negative arm speed turns arm and vial the other way. One ball: the exact mirror
    # image (y → −y, spin → −spin) bit for bit, the same summary.
    import numpy as np

    f = pmill_rs.Model.paper(1, 0.5)
    r = f.replace(rpm=-300.0)
    assert r.rpm == -300.0 and r.revolution_period == f.revolution_period
    a, b = pmill_rs.Simulation(f), pmill_rs.Simulation(r)
    n = a.steps_for_revolutions(2)
    a.run(n)
    b.run(n)
    sa, sb = a.state(), b.state()
    pa, pb = np.asarray(sa["positions"]), np.asarray(sb["positions"])
    assert np.array_equal(pa[:, 0], pb[:, 0]) and np.array_equal(pa[:, 1], -pb[:, 1])
    assert np.array_equal(np.asarray(sa["spin"]), -np.asarray(sb["spin"]))
    assert a.summary() == b.summary()
    # Eight balls: the runs part (the balls are numbered in another order in the mirror,
    # so sums run in another order and the chaos amplifies it), but the mill is the same
    # mill: every summary observable within 3 standard errors.
    f8, r8 = pmill_rs.Model.paper(8, 0.5), pmill_rs.Model.paper(8, 0.5, rpm=-300.0)
    s8 = [pmill_rs.simulate(m, revolutions=60, warmup=5, progress=False).summary for m in (f8, r8)]
    for k in ("power_total", "power_input", "impacts_per_rev", "slip_factor"):
        x, y = getattr(s8[0], k), getattr(s8[1], k)
        se = math.hypot(getattr(s8[0], k + "_stderr"), getattr(s8[1], k + "_stderr"))
        assert abs(x - y) <= 3 * se, (k, x, y, se)
