"""The user API above the compiled core: ``simulate``, ``stream``, ``drop_test`` and their
results. All quantities are SI (m, kg, s, N, J, W, rad)."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Generator, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import polars as pl

from . import _validate
from ._core import Model, Simulation, SimulationDiverged
from ._core import drop_test as _core_drop_test
from ._progress import Progress

__all__ = ["simulate", "stream", "drop_test", "Run", "Summary", "DropTestResult", "EventStream"]

# Wall time aimed at for one chunk between progress updates and signal checks (s).
_CHUNK_TARGET_S = 0.1
_CHUNK_MIN = 1_000
_CHUNK_MAX = 20_000_000


# --------------------------------------------------------------------------- summary


_ESTIMATES: dict[str, str] = {
    "slip_factor": "-",
    "energy_normal": "J/rev",
    "energy_tangential": "J/rev",
    "energy_total": "J/rev",
    "power_normal": "W",
    "power_tangential": "W",
    "power_total": "W",
    "power_input": "W",
    "impacts_per_rev": "1/rev",
}


@dataclass(frozen=True)
class Summary:
    """The paper's run-level figures over the completed revolutions after the warm-up.

    Estimates are means over revolutions with a standard error from batch means
    (``<name>_stderr``; NaN with fewer than two revolutions).
    """

    revolutions: int
    """Completed vial revolutions counted (rotating frame)."""
    period: float
    """One vial revolution in the rotating frame (s)."""
    n_balls: int
    """Number of balls N_b."""
    departures: int
    """Total departures D_actual (contact-free flights of at least ``departure_min_flight``)."""
    slip_factor: float
    """f_s = 1 - D_actual / (N_b x revolutions) (Eqn 3) (-)."""
    slip_factor_stderr: float
    energy_normal: float
    """Energy dissipated in the normal dashpots per revolution (J)."""
    energy_normal_stderr: float
    energy_tangential: float
    """Energy dissipated tangentially (dashpot + slider) per revolution (J)."""
    energy_tangential_stderr: float
    energy_total: float
    """Total energy dissipated per revolution (J)."""
    energy_total_stderr: float
    power_normal: float
    """Normal dissipation rate (W)."""
    power_normal_stderr: float
    power_tangential: float
    """Tangential dissipation rate (W)."""
    power_tangential_stderr: float
    power_total: float
    """Total dissipation rate (W)."""
    power_total_stderr: float
    power_input: float
    """Work rate of the vial (wall, pseudo-forces, effects) on the charge (W)."""
    power_input_stderr: float
    impacts_per_rev: float
    """Collision events per revolution (1/rev)."""
    impacts_per_rev_stderr: float

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Summary:
        """From ``Simulation.summary()``."""
        return cls(**{f.name: d[f.name] for f in dataclasses.fields(cls)})

    def to_dict(self) -> dict[str, Any]:
        """All fields as a dict."""
        return dataclasses.asdict(self)

    def units(self) -> dict[str, str]:
        """Unit of each field (``-`` for dimensionless)."""
        u = {"revolutions": "-", "period": "s", "n_balls": "-", "departures": "-"}
        for name, unit in _ESTIMATES.items():
            u[name] = unit
            u[f"{name}_stderr"] = unit
        return u

    def __str__(self) -> str:
        rows = [
            ("revolutions", f"{self.revolutions}", "", "-"),
            ("period", f"{self.period:.6g}", "", "s"),
            ("n_balls", f"{self.n_balls}", "", "-"),
            ("departures", f"{self.departures}", "", "-"),
        ]
        for name, unit in _ESTIMATES.items():
            v, e = getattr(self, name), getattr(self, f"{name}_stderr")
            rows.append((name, f"{v:.6g}", "" if math.isnan(e) else f"± {e:.2g}", unit))
        w0 = max(len(r[0]) for r in rows)
        w1 = max(len(r[1]) for r in rows)
        w2 = max(len(r[2]) for r in rows)
        lines = [f"{'quantity':<{w0}}  {'value':>{w1}}  {'stderr':<{w2}}  unit"]
        lines += [f"{a:<{w0}}  {b:>{w1}}  {c:<{w2}}  {d}" for a, b, c, d in rows]
        return "\n".join(lines)


# --------------------------------------------------------------------------- stepping


def _advance(sim: Simulation, steps: int, chunk_steps: int | None, bar: Progress, done: int) -> Iterator[int]:
    """Run ``steps`` steps in chunks of about 0.1 s of work (or ``chunk_steps``), yielding
    the number of steps taken so far after each chunk. ``Simulation.run`` releases the GIL
    and checks for signals, so Ctrl-C raises KeyboardInterrupt within a chunk."""
    chunk = chunk_steps or 20_000
    left = steps
    while left > 0:
        n = min(chunk, left)
        t0 = time.perf_counter()
        sim.run(n)
        left -= n
        done += n
        if chunk_steps is None and n == chunk:
            elapsed = max(time.perf_counter() - t0, 1e-6)
            scale = min(4.0, max(0.25, _CHUNK_TARGET_S / elapsed))
            chunk = int(min(_CHUNK_MAX, max(_CHUNK_MIN, chunk * scale)))
        bar.update(done)
        yield done


@dataclass(frozen=True, eq=False)
class _Plan:
    """Checked arguments of a run, with its (new) simulation and step counts."""

    model: Model
    sim: Simulation
    revolutions: float
    warmup: float
    warmup_steps: int
    steps: int
    chunk_steps: int | None
    progress: bool | None

    @classmethod
    def make(
        cls, model: object, revolutions: object, warmup: object, progress: object, chunk_steps: object
    ) -> _Plan:
        m = _validate.model(model)
        revs = _validate.real(
            "revolutions", revolutions, minimum=0.0, inclusive=False, unit="vial revolutions"
        )
        warm = _validate.real("warmup", warmup, minimum=0.0, inclusive=True, unit="vial revolutions")
        chunk = None if chunk_steps is None else _validate.integer("chunk_steps", chunk_steps, minimum=1)
        prog = _validate.flag("progress", progress)
        sim = Simulation(m)
        # A revolution closes at the step nearest its end, so these counts complete exactly
        # `revolutions` (rounded down to whole revolutions) recorded revolutions.
        return cls(
            m, sim, revs, warm, sim.steps_for_revolutions(warm), sim.steps_for_revolutions(revs), chunk, prog
        )

    def bar(self) -> Progress:
        per_rev = self.model.revolution_period / self.model.dt
        return Progress(self.progress, self.warmup_steps + self.steps, per_rev)


# --------------------------------------------------------------------------- simulate


@dataclass(frozen=True, eq=False)
class Run:
    """The result of :func:`simulate`. All quantities SI."""

    model: Model
    """The model that was run."""
    revolutions: float
    """Vial revolutions simulated after the warm-up."""
    warmup: float
    """Warm-up revolutions (not recorded)."""
    summary: Summary
    """Slip factor, energies (J/rev), powers (W), impacts per revolution."""
    events: pl.DataFrame | None = field(repr=False)
    """One row per collision after the warm-up (see ``EVENT_COLUMNS``), or None unless
    ``keep_events=True``."""
    departures: pl.DataFrame = field(repr=False)
    """One row per departure: ball, time (s), x, y (m), vx, vy (m/s), angle (rad), from_wall."""
    maps: dict[str, Any] = field(repr=False)
    """41 x 41 maps (``count``, ``e_normal`` J, ``e_tangential`` J) indexed [y, x] over
    ``extent`` (m); see ``Simulation.maps``."""
    histograms: dict[str, Any] = field(repr=False)
    """Impacts per energy bin: ``bin_width`` (J), ``edges`` (J), ``normal``, ``tangential``."""
    ledger: dict[str, float] = field(repr=False)
    """Cumulative energy flows since t = 0, warm-up included (J)."""
    final_state: dict[str, Any] = field(repr=False)
    """Ball state at the end (see ``Simulation.state``)."""
    wall_time_s: float
    """Wall-clock time of the run (s)."""
    steps: int
    """Time steps taken, warm-up included."""
    simulation: Simulation = field(repr=False)
    """The simulation at the end of the run (can be continued or checkpointed)."""

    @property
    def steps_per_second(self) -> float:
        """Steps per wall-clock second."""
        return self.steps / self.wall_time_s if self.wall_time_s > 0 else math.inf

    def checkpoint(self) -> bytes:
        """The final simulation state as bytes (``Simulation.restore`` continues it)."""
        return self.simulation.checkpoint()


def _frames(batches: list[Any]) -> pl.DataFrame:
    frames = [pl.DataFrame(b) for b in batches]
    return frames[0] if len(frames) == 1 else pl.concat(frames)


def simulate(
    model: Model | None = None,
    revolutions: float = 505,
    warmup: float = 5,
    *,
    keep_events: bool = False,
    progress: bool | None = None,
    chunk_steps: int | None = None,
) -> Run:
    """Simulate ``model`` (default: the paper's P5 preset, 8 balls, e = 0.5) for
    ``revolutions`` vial revolutions (rotating frame) after ``warmup`` revolutions that are
    not recorded, and return a :class:`Run`.

    The observers (slip factor, energies, maps, histograms) see every event; the events
    themselves are kept as a polars DataFrame only with ``keep_events=True`` (use
    :func:`stream` to process them in bounded memory). ``progress`` draws a progress bar on
    stderr (default: only when stderr is a terminal). The run steps in chunks of about
    0.1 s of work (``chunk_steps`` fixes the chunk in steps) with the GIL released; Ctrl-C
    raises KeyboardInterrupt. A diverging run raises ``SimulationDiverged`` (with ``step``
    and ``ball``).
    """
    plan = _Plan.make(model, revolutions, warmup, progress, chunk_steps)
    if not isinstance(keep_events, bool):
        raise _validate.invalid("keep_events", keep_events, "must be True or False")
    sim = plan.sim
    bar = plan.bar()
    batches: list[Any] = []
    t0 = time.perf_counter()
    try:
        done = 0
        for done in _advance(sim, plan.warmup_steps, plan.chunk_steps, bar, 0):
            pass
        sim.reset_observers()
        sim.set_record_events(keep_events)
        for _ in _advance(sim, plan.steps, plan.chunk_steps, bar, done):
            if keep_events and sim.pending_events():
                batches.append(sim.drain_events())
        if keep_events:
            batches.append(sim.drain_events())
        bar.update(plan.warmup_steps + plan.steps, force=True)
    finally:
        bar.close()
    return _plan_run(plan, sim, batches, keep_events, time.perf_counter() - t0)


def _plan_run(plan: _Plan, sim: Simulation, batches: list[Any], keep_events: bool, wall: float) -> Run:
    """The :class:`Run` of ``plan`` once ``sim`` has run it (``batches``: its events drained)."""
    return Run(
        model=plan.model,
        revolutions=plan.revolutions,
        warmup=plan.warmup,
        summary=Summary.from_dict(sim.summary()),
        events=_frames(batches) if keep_events else None,
        departures=pl.DataFrame(sim.departures()),
        maps=sim.maps(),
        histograms=sim.histograms(),
        ledger=sim.ledger(),
        final_state=sim.state(),
        wall_time_s=wall,
        steps=sim.step,
        simulation=sim,
    )


# --------------------------------------------------------------------------- stream


class EventStream(Iterator[Any]):
    """An iterator of Arrow record batches of collision events (see :func:`stream`).

    Each batch implements the Arrow PyCapsule interface: ``polars.DataFrame(batch)`` or
    ``pyarrow.record_batch(batch)`` reads it. After the iteration, ``simulation`` holds the
    finished run (``summary()``, ``maps()``, ``checkpoint()``, ...).
    """

    def __init__(self, plan: _Plan, batch_size: int) -> None:
        self.model = plan.model
        self.batch_size = batch_size
        self.simulation = plan.sim
        self._plan = plan
        self._gen: Generator[Any, None, None] = self._batches()

    def __iter__(self) -> EventStream:
        return self

    def __next__(self) -> Any:
        return next(self._gen)

    def close(self) -> None:
        """Stop early (the simulation stays where it is)."""
        self._gen.close()

    def summary(self) -> Summary:
        """The run's summary so far."""
        return Summary.from_dict(self.simulation.summary())

    def _batches(self) -> Generator[Any, None, None]:
        sim, plan, size = self.simulation, self._plan, self.batch_size
        bar = plan.bar()
        yielded = False
        try:
            done = 0
            for done in _advance(sim, plan.warmup_steps, plan.chunk_steps, bar, 0):
                pass
            sim.reset_observers()
            sim.set_record_events(True)
            try:
                for _ in _advance(sim, plan.steps, plan.chunk_steps, bar, done):
                    while sim.pending_events() >= size:
                        yielded = True
                        yield sim.drain_events(size)
            except SimulationDiverged:
                # Events that finished before the diverged step are valid: hand them out,
                # then report the divergence.
                bar.close()
                while sim.pending_events():
                    yield sim.drain_events(size)
                raise
            bar.update(plan.warmup_steps + plan.steps, force=True)
        finally:
            bar.close()
        while sim.pending_events():
            yielded = True
            yield sim.drain_events(size)
        if not yielded:
            # No events at all: one empty batch, so that consumers still see the schema.
            yield sim.drain_events()


def stream(
    model: Model | None = None,
    revolutions: float = 505,
    warmup: float = 5,
    *,
    batch_size: int = 8192,
    progress: bool | None = None,
    chunk_steps: int | None = None,
) -> EventStream:
    """Simulate like :func:`simulate` and yield the collision events in Arrow record
    batches of exactly ``batch_size`` rows (the last one may be shorter; a run without
    events yields one empty batch with the schema). Memory stays bounded whatever the run's
    length: events are drained after each chunk of steps, and the events held at once are
    one batch and one chunk's worth (about 150 bytes each; 8 balls: 87 MB peak for 50 as
    for 2000 revolutions, ``tests/python/test_memory.py``). Warm-up events are not
    recorded.

    Arguments are checked when ``stream`` is called, not at the first ``next``. If the run
    diverges, the events that finished before the diverged step are yielded, then
    ``SimulationDiverged`` is raised; batches already yielded stay valid.
    """
    plan = _Plan.make(model, revolutions, warmup, progress, chunk_steps)
    size = _validate.integer("batch_size", batch_size, minimum=1)
    return EventStream(plan, size)


# --------------------------------------------------------------------------- drop test


@dataclass(frozen=True, eq=False)
class DropTestResult:
    """The paper's calibration experiment: one normal impact (see :func:`drop_test`)."""

    impact_speed: float
    """Impact speed (m/s)."""
    surface: str
    """"wall" (flat plate, ball-wall law) or "ball" (identical free ball, ball-ball law)."""
    restitution: float
    """Coefficient of restitution e = rebound speed / impact speed (-)."""
    contact_duration: float
    """Contact duration (s)."""
    peak_force: float
    """Peak normal force (N)."""
    max_overlap: float
    """Largest overlap (m)."""
    dissipated: float
    """Energy dissipated (J)."""
    curve: pl.DataFrame = field(repr=False)
    """The force-time curve: ``time`` (s), ``force`` (N), ``overlap`` (m)."""


def drop_test(model: Model | None = None, impact_speed: float = 2.0, surface: str = "wall") -> DropTestResult:
    """Drop one ball of ``model`` (default: the paper's preset) at ``impact_speed`` (m/s)
    on ``surface``: "wall" (the paper's experiment, a flat plate of the vial material) or
    "ball" (an identical free ball head on; ``impact_speed`` is the relative speed).
    Integrated with the model's contact law and time step, without gravity.
    At the paper's coefficients and 2 m/s: e = 0.506, contact 62.5 µs."""
    m = _validate.model(model)
    d = _core_drop_test(m, impact_speed, surface)
    curve = pl.DataFrame(
        {
            "time": np.asarray(d["time"]),
            "force": np.asarray(d["force"]),
            "overlap": np.asarray(d["overlap"]),
        }
    )
    return DropTestResult(
        impact_speed=d["impact_speed"],
        surface=d["surface"],
        restitution=d["restitution"],
        contact_duration=d["contact_duration"],
        peak_force=d["peak_force"],
        max_overlap=d["max_overlap"],
        dissipated=d["dissipated"],
        curve=curve,
    )
