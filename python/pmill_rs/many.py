"""Many mills at once: :func:`simulate_many`, one :class:`~pmill_rs.Run` per model, each
equal bit for bit to what :func:`~pmill_rs.simulate` gives for that model alone.

The mills run on ``workers`` threads (the engine releases the GIL while it steps). With
``lanes=True``, mills of one ball count and frame are stepped together in a
:class:`~pmill_rs._core.Batch`, one SIMD lane per mill (8 lanes with AVX-512, 4 with
AVX2); each lane still gives the lone run's bits (``tests/batch.rs``). On the machines this
package is measured on, lanes are not yet faster per core than lone mills (see the
performance page), so they are off by default.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from typing import Any

from . import _validate
from ._api import Run, _Plan, _plan_run
from ._core import Batch
from ._runner import CHUNK, Shared, advance, run_pool
from .errors import invalid

__all__ = ["simulate_many"]


def _noted(k: int, e: BaseException) -> BaseException:
    e.add_note(f"in models[{k}]")
    return e


def _alone(plan: _Plan, keep_events: bool, shared: Shared) -> list[Run]:
    """One mill on its own, as :func:`simulate` runs it (events drained as it goes)."""
    t0 = time.perf_counter()
    sim = plan.sim
    batches: list[Any] = []
    advance(sim, plan.warmup_steps, counter=shared.counter, lock=shared.lock, stop=shared.stop)
    sim.reset_observers()
    sim.set_record_events(keep_events)

    def drain() -> None:
        if keep_events and sim.pending_events():
            batches.append(sim.drain_events())

    advance(sim, plan.steps, counter=shared.counter, lock=shared.lock, stop=shared.stop, after_chunk=drain)
    if keep_events:
        batches.append(sim.drain_events())
    return [_plan_run(plan, sim, batches, keep_events, time.perf_counter() - t0)]


def _together(plans: list[_Plan], index: list[int], keep_events: bool, shared: Shared) -> list[Run]:
    """Mills of one ball count and frame stepped together as the lanes of one batch."""
    t0 = time.perf_counter()
    batch = Batch([p.sim for p in plans])
    for k, p in enumerate(plans):
        batch.set_plan(k, p.warmup_steps + p.steps, reset_at=p.warmup_steps, record_events=keep_events)
    while True:
        if shared.stop.is_set():
            raise KeyboardInterrupt
        live_before = sum(batch.is_live(k) for k in range(len(plans)))
        live = batch.advance(CHUNK)
        with shared.lock:
            shared.counter[0] += CHUNK * live_before
        if not live:
            break
    wall = time.perf_counter() - t0
    out = []
    for k, p, (sim, err) in zip(index, plans, batch.simulations()):
        if err is not None:
            raise _noted(k, err)
        out.append(_plan_run(p, sim, [sim.drain_events()] if keep_events else [], keep_events, wall))
    return out


def simulate_many(
    models: Sequence[Any],
    revolutions: float = 505,
    warmup: float = 5,
    *,
    keep_events: bool = False,
    progress: bool | None = None,
    workers: int | None = None,
    lanes: bool = False,
) -> list[Run]:
    """Simulate every model of ``models`` for ``revolutions`` vial revolutions after
    ``warmup`` (as :func:`~pmill_rs.simulate` does) and return one :class:`~pmill_rs.Run`
    per model, in the order given. Each run equals, bit for bit, what ``simulate`` gives for
    that model alone (its ``wall_time_s`` aside).

    ``workers`` threads step the mills (default: the machine's cores); one progress bar
    covers them all (``progress``: default only when stderr is a terminal). With
    ``lanes=True`` mills of one ball count and frame are stepped together, one SIMD lane
    each (``Batch.lane_width()`` per batch; models a lane cannot take, see
    ``Batch.refusal``, run alone). The engine releases the GIL while it steps; Ctrl-C
    raises KeyboardInterrupt within a chunk. A diverging model raises
    ``SimulationDiverged`` (with ``step`` and ``ball``) once the running mills have
    stopped; its index in ``models`` is in the exception's notes."""
    if isinstance(models, (str, bytes)) or not isinstance(models, Sequence):
        raise invalid("models", models, "must be a sequence of pmill_rs.Model")
    if len(models) == 0:
        raise invalid("models", "[]", "must hold at least one pmill_rs.Model")
    keep = _validate.flag("keep_events", keep_events)
    if keep is None:
        raise invalid("keep_events", keep_events, "must be True or False")
    use_lanes = _validate.flag("lanes", lanes)
    if use_lanes is None:
        raise invalid("lanes", lanes, "must be True or False")
    if workers is None:
        n_workers = os.cpu_count() or 1
    else:
        n_workers = _validate.integer("workers", workers, minimum=1)
    plans = []
    for k, m in enumerate(models):
        try:
            plans.append(_Plan.make(m, revolutions, warmup, progress, None))
        except Exception as e:
            e.add_note(f"in models[{k}]")
            raise
    groups: list[list[int]] = []
    if use_lanes:
        width = Batch.lane_width()
        by_kind: dict[tuple[int, str], list[int]] = {}
        for k, p in enumerate(plans):
            if Batch.refusal(p.sim) is None:
                by_kind.setdefault((p.model.n_balls, p.model.frame), []).append(k)
            else:
                groups.append([k])
        for ks in by_kind.values():
            groups.extend(ks[i : i + width] for i in range(0, len(ks), width))
        groups.sort(key=lambda g: g[0])
    else:
        groups = [[k] for k in range(len(plans))]

    def job(g: list[int]) -> Any:
        def run(shared: Shared) -> list[Run]:
            if use_lanes and Batch.refusal(plans[g[0]].sim) is None:
                return _together([plans[k] for k in g], g, keep, shared)
            try:
                return _alone(plans[g[0]], keep, shared)
            except Exception as e:
                raise _noted(g[0], e) from None

        return run

    steps = [p.warmup_steps + p.steps for p in plans]
    # Longest first, so that the workers end together.
    order = sorted(
        range(len(groups)), key=lambda i: -max(steps[k] * (plans[k].model.n_balls + 4) for k in groups[i])
    )
    per_rev = sum(p.model.revolution_period / p.model.dt for p in plans) / len(plans)
    done = run_pool(
        {i: job(groups[i]) for i in order},
        workers=n_workers,
        total_steps=max(sum(steps), 1),
        steps_per_rev=per_rev * len(plans),
        progress=plans[0].progress,
    )
    runs: list[Run | None] = [None] * len(plans)
    for i, g in enumerate(groups):
        for k, r in zip(g, done[i]):
            runs[k] = r
    assert all(r is not None for r in runs)
    return [r for r in runs if r is not None]
