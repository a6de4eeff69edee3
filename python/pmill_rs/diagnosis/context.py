"""The state a diagnosis carries through its stages (:class:`_Context`: the model, the
table, the settings, the run options, the multistable probes, timings, counters, the log),
and step 0, the probes of every mill condition (:func:`probe_multistable`)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import polars as pl

from .. import measurements as _meas
from .._progress import Log
from ..comparison import (
    Comparison,
    EnsembleInfo,
    _mill_variants,
    _run_many,
    compare,
    ensemble_info,
    predict_many,
)
from ..errors import invalid
from ..measurements import OBSERVABLES
from ..options import RunOptions
from .scoring import _DiscSettings, _Score
from .settings import DiagnoseSettings

__all__ = ["probe_multistable"]


def _comparisons(
    models: list[Any],
    meas: pl.DataFrame,
    revolutions: float,
    warmup: float,
    workers: int,
    progress: bool | None,
    rate_constant: float | None,
    n_fitted: int = 0,
    ensemble: Any = None,
    infos: dict[Any, EnsembleInfo] | None = None,
) -> list[Comparison]:
    spread = {k[:3]: e.spread() for k, e in (infos or {}).items() if e.multistable}
    preds = predict_many(
        models,
        meas,
        revolutions,
        warmup,
        workers=workers,
        progress=progress,
        ensemble=ensemble,
        spread=spread,
    )
    return [
        compare(m, meas, predictions=p, rate_constant=rate_constant, n_fitted=n_fitted)
        for m, p in zip(models, preds)
    ]


def probe_multistable(
    model: Any,
    measurements: _meas.Source,
    *,
    starts: int = 6,
    revolutions: float = 4,
    warmup: float = 5,
    workers: int = 2,
    progress: bool | None = None,
) -> dict[Any, EnsembleInfo]:
    """Short probes of every mill condition of ``measurements`` from ``starts`` starts
    (``Model.start`` 0..starts-1), ``revolutions`` recorded revolutions each after
    ``warmup``: which conditions' outcome depends on the start. Returns the
    :class:`~pmill_rs.comparison.EnsembleInfo` of each condition, by (n_balls, rpm,
    restitution_preset, counting_rule); ``.multistable`` marks those whose starts split into
    regimes (rolling or tumbling at 5–6 balls). A probe costs ``starts`` × (``warmup`` +
    ``revolutions``) revolutions per condition, about as much as two 20-revolution runs."""
    if isinstance(starts, bool) or not isinstance(starts, int) or starts < 2:
        raise invalid("probe_starts", starts, "must be an integer >= 2 (starts to tell regimes apart)")
    meas = _meas.load(measurements)
    variants = _mill_variants(model, meas)
    jobs = [(key, v.replace(start=k)) for key, v in variants.items() for k in range(starts)]
    runs = _run_many([m for _, m in jobs], float(revolutions), float(warmup), workers, progress)
    by: dict[Any, list[Any]] = {}
    for (key, _), r in zip(jobs, runs):
        by.setdefault(key, []).append(r)
    return {key: ensemble_info(key, rs) for key, rs in by.items()}


@dataclass
class _Context:
    """What every stage of a diagnosis reads, and the counters and timings they add to."""

    model: Any
    meas: pl.DataFrame
    settings: DiagnoseSettings
    run: RunOptions
    say: Log
    disc: _DiscSettings
    t0: float = field(default_factory=time.perf_counter)
    infos: dict[Any, EnsembleInfo] = field(default_factory=dict)
    """The probe of each mill condition's starts (step 0)."""
    ens: dict[tuple[int, float, float], int] = field(default_factory=dict)
    """Starts each multistable condition is predicted from (the others: one)."""
    has_mill: bool = False
    n_runs_per_variant: int = 0
    timings: dict[str, float] = field(default_factory=dict)
    variants: int = 0
    """Model variants simulated, each on every mill condition (its ensemble of starts where
    multistable) and every drop test of the table: the diagnosis's cost."""
    runs: int = 0
    """Mill simulations those variants took."""
    temper: float = 1.0
    """κ of the robustness stage (the largest of the rounds'): the score read as divided by
    κ in the probabilities (:mod:`pmill_rs.diagnosis.robustness`)."""
    tracks: pl.DataFrame | None = None
    """The camera tracks given with the table (:mod:`pmill_rs.diagnosis.camera` tests the
    candidates against them); None without."""

    #: The phase messages are the progress; the runs' own bars would interleave.
    bars = False

    def comparisons(self, models: list[Any], n_fitted: int = 0) -> list[Comparison]:
        """Every simulation of the diagnosis goes through here (and is counted)."""
        self.variants += len(models)
        self.runs += len(models) * self.n_runs_per_variant
        r = self.run
        return _comparisons(
            models,
            self.meas,
            r.revolutions,
            r.warmup,
            r.workers,
            self.bars,
            self.settings.rate_constant,
            n_fitted=n_fitted,
            ensemble=self.ens,
            infos=self.infos,
        )

    def score(self, comp: Comparison, scored: np.ndarray) -> _Score:
        """The score of a comparison over the scored rows (the settings' floors or
        discrepancy)."""
        s = self.settings
        return _Score.of(comp, s.floor, scored, s.floors, self.disc)

    def lap(self, phase: str, since: float) -> None:
        """Add the time since ``since`` to the phase's timing."""
        self.timings[phase] = self.timings.get(phase, 0.0) + time.perf_counter() - since


def probe_step(ctx: _Context) -> None:
    """Step 0: which conditions are multistable: short probes from several starts, once,
    for the model as given; those conditions are then predicted from an ensemble of starts
    by the baseline and every candidate alike."""
    s, meas, model = ctx.settings, ctx.meas, ctx.model
    ensemble = s.ensemble
    ctx.has_mill = any(OBSERVABLES[o].kind == "mill" for o in meas["observable"].to_list())
    if ensemble == "auto":
        if ctx.has_mill and s.ensemble_size > 1:
            ctx.say(
                f"probing every mill condition from {s.probe_starts} starts"
                f" ({s.probe_revolutions:g} revolutions each)"
            )
            ctx.infos = probe_multistable(
                model,
                meas,
                starts=s.probe_starts,
                revolutions=s.probe_revolutions,
                warmup=ctx.run.warmup,
                workers=ctx.run.workers,
                progress=ctx.bars,
            )
            ctx.ens = {k[:3]: s.ensemble_size for k, e in ctx.infos.items() if e.multistable}
            for e in ctx.infos.values():
                if e.multistable:
                    ctx.say("  " + e.describe())
    elif isinstance(ensemble, int) and ensemble > 1:
        ctx.ens = {k[:3]: ensemble for k in _mill_variants(model, meas)}
    elif isinstance(ensemble, dict):
        ctx.ens = {(int(k[0]), float(k[1]), float(k[2])): int(v) for k, v in ensemble.items()}
    ctx.timings["probe"] = time.perf_counter() - ctx.t0
    ctx.n_runs_per_variant = (
        sum(ctx.ens.get(k[:3], 1) for k in _mill_variants(model, meas)) if ctx.has_mill else 0
    )
