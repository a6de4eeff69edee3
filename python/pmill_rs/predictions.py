"""Predictions of the DEM for a measurement table: every distinct mill condition
(``n_balls``, ``rpm``, ``restitution_preset``, ``counting_rule``) simulated once, every
distinct drop test (``impact_speed``, ``surface``) run once, and the kinetic law of the
``reaction_fraction`` rows (:func:`fit_rate_constant`).

Mill conditions run in parallel threads (the engine releases the GIL; :mod:`pmill_rs._runner`).
Each prediction carries its simulation uncertainty:

- slip factor, powers, impacts per revolution: the run's batch-means standard error over
  revolutions (``Run.summary`` ``<name>_stderr``);
- ``impact_histogram``: Poisson, sqrt(max(count, 1)) / revolutions (a bin the run never
  filled still carries one count's uncertainty; impacts come in bursts, so this is a lower
  bound);
- ``departure_angle``: :func:`pmill_rs.observables.departure_angle`;
- drop tests: 0 (the drop test is deterministic).

The DEM is deterministic: the same model and conditions always give the same numbers, so
repeated evaluations are identical (the common random numbers of calibration). Runs are
cached in memory by (model, conditions, revolutions, warm-up), and on disk inside
``cache_dir=`` (:func:`pmill_rs._runner.using_cache`).

How the runs are run (revolutions, warm-up, workers, progress, Dask client, cache
directory) is one :class:`pmill_rs.options.RunOptions`.
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from typing import Any, Protocol, Sequence, runtime_checkable

import numpy as np
import polars as pl

from . import _core, _exact
from . import measurements as _meas
from ._api import drop_test
from ._runner import advance, cache_name, run_pool
from .errors import InvalidParameterError, invalid
from .measurements import OBSERVABLES
from .observables import (
    KINEMATIC_OBSERVABLES,
    SUMMARY_OBSERVABLES,
    EnsembleInfo,
    MillRun,
    departure_angle,
    ensemble_info,
)
from .options import RunOptions, takes_run_options
from .params import set_params

__all__ = [
    "predict",
    "predict_many",
    "DEM",
    "Predictor",
    "mill_model",
    "fit_rate_constant",
    "member_revolutions",
    "clear_cache",
    "PAPER_DAMPING_RATIO",
    "PREDICTION_COLUMNS",
    "ENSEMBLE_FRACTION",
]

#: Ĉn(e = 0.3) / Ĉn(e = 0.5) in the paper: 1800e6 / 700e6 N s m^-3.
PAPER_DAMPING_RATIO = _core.paper_damping(0.3) / _core.paper_damping(0.5)

#: Columns a predictor adds to the measurement table (see the module docstring).
PREDICTION_COLUMNS: dict[str, Any] = {
    "prediction": pl.Float64,
    "prediction_sigma": pl.Float64,
    "specific_energy": pl.Float64,
    "specific_energy_sigma": pl.Float64,
    "note": pl.Utf8,
}


def _kinematic_prediction(r: dict[str, Any], model: Any) -> tuple[float, float, None, None, None]:
    """The arm speed Ω (times the model's ``mill_speed_factor``) or the wall's speed in the
    arm frame, (k − 1) Ω, of the condition's model: no simulation noise."""
    omega, w_rel = _core.running_speeds(model)
    value = omega if r["observable"] == "arm_speed" else w_rel
    return value, 0.0, None, None, None


@runtime_checkable
class Predictor(Protocol):
    """Anything :func:`compare` accepts besides a :class:`pmill_rs.Model`."""

    def predict(self, measurements: pl.DataFrame) -> pl.DataFrame:
        """Predictions for the validated table (see the module docstring)."""
        ...


# ---------------------------------------------------------------------------------------
# Conditions → models
# ---------------------------------------------------------------------------------------


def mill_model(
    model: Any,
    n_balls: int,
    rpm: float = 300.0,
    restitution_preset: float = 0.5,
    counting_rule: str | None = None,
    histogram_bins: int | None = None,
    start: int | None = None,
) -> Any:
    """The model of one mill condition: ``model`` with ``n_balls`` balls at ``rpm`` (arm
    speed, rev/min), and for ``restitution_preset`` = 0.3 its normal dashpot Ĉn raised by
    the paper's factor 1800e6 / 700e6 (the paper's e = 0.3 sensitivity case; 0.5 keeps
    the model's own Ĉn, the paper's e = 0.5 characterisation). Calibrating Ĉn therefore
    moves both presets together (an effect's own dashpot, e.g. ``wall_damping`` or
    ``hertz``, is left as it is). The impact-energy histogram is set to 1 mJ bins, at least
    ``histogram_bins`` of them (only the observers change, not the dynamics). A
    ``counting_rule`` (:data:`pmill_rs.measurements.COUNTING_RULES`; None: the model's
    own) sets the departure rule, also only in the observers. ``start``: the ensemble
    start (``Model.start``; None keeps the model's)."""
    fields: dict[str, Any] = {"n_balls": int(n_balls), "histogram_bin": 1e-3}
    if counting_rule is not None:
        if counting_rule not in _meas.COUNTING_RULES:
            raise invalid("counting_rule", counting_rule, f"must be one of {', '.join(_meas.COUNTING_RULES)}")
        fields.update(_meas.COUNTING_RULES[counting_rule])
    if start is not None:
        fields["start"] = int(start)
    if abs(model.rpm - rpm) > 1e-12 * max(rpm, 1.0):
        fields["rpm"] = float(rpm)
    if restitution_preset == 0.3:
        fields["normal_damping"] = model.normal_damping * PAPER_DAMPING_RATIO
    elif restitution_preset != 0.5:
        raise invalid(
            "restitution_preset", restitution_preset, "must be 0.5 or 0.3 (the paper's restitution presets)"
        )
    if histogram_bins is not None and histogram_bins > model.histogram_bins:
        fields["histogram_bins"] = int(histogram_bins)
    return model.replace(**fields)


MillKey = tuple[int, float, float, "str | None"]


def _mill_key(r: dict[str, Any]) -> MillKey:
    return (int(r["n_balls"]), float(r["rpm"]), float(r["restitution_preset"]), r.get("counting_rule"))


def _drop_key(r: dict[str, Any]) -> tuple[float, str]:
    return (float(r["impact_speed"]), str(r["surface"]))


# ---------------------------------------------------------------------------------------
# Running the mills
# ---------------------------------------------------------------------------------------


class _Stop(Exception):
    pass


def _run_mill(
    model: Any,
    revolutions: float,
    warmup: float,
    counter: list[int],
    lock: threading.Lock,
    stop: threading.Event,
) -> MillRun:
    t0 = time.perf_counter()
    sim = _core.Simulation(model, record_events=False)
    advance(sim, sim.steps_for_revolutions(warmup), counter=counter, lock=lock, stop=stop, stopped=_Stop)
    sim.reset_observers()
    t_start = sim.time
    advance(sim, sim.steps_for_revolutions(revolutions), counter=counter, lock=lock, stop=stop, stopped=_Stop)
    s = sim.summary()
    h = sim.histograms()
    deps = pl.DataFrame(sim.departures())
    revs = int(s["revolutions"])
    period = float(s["period"])
    times = deps["time"].to_numpy() if deps.height else np.zeros(0)
    rev_idx = np.clip(np.floor((times - t_start) / period), 0, max(revs - 1, 0)).astype(np.int64)
    return MillRun(
        summary=dict(s),
        histogram_normal=np.asarray(h["normal"], dtype=float),
        histogram_bin=float(h["bin_width"]),
        departure_angles=deps["angle"].to_numpy() if deps.height else np.zeros(0),
        departure_revolution=rev_idx,
        revolutions=revs,
        wall_time_s=time.perf_counter() - t0,
    )


# Cache of mill runs: the DEM is deterministic, so a (model, revolutions, warm-up) triple
# always gives the same run. Bounded, least recently used out first.
_CACHE: OrderedDict[tuple[Any, ...], MillRun] = OrderedDict()
_CACHE_SIZE = 2048
_CACHE_LOCK = threading.Lock()


def _cache_key(model: Any, revolutions: float, warmup: float) -> tuple[Any, ...]:
    # The model's own equality decides; its effects are added explicitly so that two
    # models differing only in effects can never share a run.
    return (model, repr(getattr(model, "effects", None)), float(revolutions), float(warmup))


def clear_cache() -> None:
    """Forget every cached mill run."""
    with _CACHE_LOCK:
        _CACHE.clear()


def _run_mills(jobs: list[Any], revolutions: float | Sequence[float], run: RunOptions) -> list[MillRun]:
    """Simulate each model in ``jobs`` (cached ones are not rerun), ``run.workers`` at a
    time, for ``revolutions`` recorded revolutions (one figure, or one per job: an
    ensemble's starts run shorter) after ``run.warmup``."""
    warmup, workers, progress = float(run.warmup), run.workers, run.progress
    revs = (
        [float(revolutions)] * len(jobs)
        if isinstance(revolutions, (int, float))
        else [float(x) for x in revolutions]
    )
    results: dict[int, MillRun] = {}
    todo: list[tuple[int, Any]] = []
    with _CACHE_LOCK:
        for i, m in enumerate(jobs):
            hit = _CACHE.get(_cache_key(m, revs[i], warmup))
            if hit is not None:
                _CACHE.move_to_end(_cache_key(m, revs[i], warmup))
                results[i] = hit
            else:
                todo.append((i, m))
    # One simulation per distinct model among those left.
    distinct: dict[tuple[Any, ...], tuple[int, Any]] = {}
    for i, m in todo:
        distinct.setdefault(_cache_key(m, revs[i], warmup), (i, m))
    if distinct:
        # Cost ∝ steps × (balls + contacts overhead): longest first, so workers end together.
        order = sorted(
            distinct.items(),
            key=lambda kv: -(kv[1][1].n_balls + 4) * (revs[kv[1][0]] + warmup) / kv[1][1].rpm,
        )
        total = int(sum((revs[i] + warmup) * m.revolution_period / m.dt for _, (i, m) in order))
        per_rev = sum(m.revolution_period / m.dt for _, (_, m) in order) / len(order)
        tasks = {
            key: (lambda sh, m=m, r=revs[i]: _run_mill(m, r, warmup, sh.counter, sh.lock, sh.stop))
            for key, (i, m) in order
        }
        weights = {key: (revs[i] + warmup) * m.revolution_period / m.dt for key, (i, m) in order}
        names = {
            key: cache_name("mill_run", m, revolutions=revs[i], warmup=float(warmup)) for key, (i, m) in order
        }
        done = run_pool(
            tasks,
            workers=workers,
            total_steps=total,
            steps_per_rev=per_rev * len(order),
            progress=progress,
            weights=weights,
            names=names,
        )
        with _CACHE_LOCK:
            for key, run in done.items():
                _CACHE[key] = run
                _CACHE.move_to_end(key)
            while len(_CACHE) > _CACHE_SIZE:
                _CACHE.popitem(last=False)
        for i, m in todo:
            results[i] = done[_cache_key(m, revs[i], warmup)]
    return [results[i] for i in range(len(jobs))]


def _run_many(
    jobs: list[Any], revolutions: float | Sequence[float], warmup: float, workers: int, progress: bool | None
) -> list[MillRun]:
    """:func:`_run_mills` with the run options as arguments (the diagnosis's ensemble
    probe calls it so)."""
    return _run_mills(jobs, revolutions, RunOptions(warmup=warmup, workers=workers, progress=progress))


def _histogram_bins_needed(meas: pl.DataFrame) -> int | None:
    h = meas.filter(pl.col("observable") == "impact_histogram")
    if h.height == 0:
        return None
    # Two bins past the highest requested one, so that it is never the overflow bin.
    return int(h["energy_bin_mj"].max()) + 2  # type: ignore[arg-type, operator]


def _row_keys(meas: pl.DataFrame) -> dict[int, MillKey]:
    """Each mill row's simulation key. The counting rule changes only the observers, so the
    rows of one condition that state no rule share the run of the rule its other rows
    state (when they state exactly one): one simulation per condition, not one per rule."""
    stated: dict[tuple[int, float, float], set[str]] = {}
    rows = [r for r in meas.iter_rows(named=True) if OBSERVABLES[r["observable"]].kind == "mill"]
    for r in rows:
        k = _mill_key(r)
        if k[3] is not None:
            stated.setdefault(k[:3], set()).add(k[3])
    out: dict[int, MillKey] = {}
    for r in rows:
        k = _mill_key(r)
        if k[3] is None and len(stated.get(k[:3], ())) == 1:
            k = (*k[:3], next(iter(stated[k[:3]])))
        out[int(r["row"])] = k
    return out


def _mill_variants(
    model: Any, meas: pl.DataFrame, keys: dict[int, MillKey] | None = None
) -> dict[MillKey, Any]:
    bins = _histogram_bins_needed(meas)
    out: dict[MillKey, Any] = {}
    bad: dict[MillKey, tuple[list[int], InvalidParameterError]] = {}
    keys = _row_keys(meas) if keys is None else keys
    for r in meas.iter_rows(named=True):
        if OBSERVABLES[r["observable"]].kind != "mill":
            continue
        key = keys[int(r["row"])]
        if key in out:
            continue
        if key in bad:
            bad[key][0].append(r["row"])
            continue
        try:
            out[key] = mill_model(model, *key, histogram_bins=bins)
        except InvalidParameterError as e:
            bad[key] = ([r["row"]], e)
    if bad:
        key, (rows, first) = next(iter(bad.items()))
        err = InvalidParameterError(
            f"measurement rows {rows} ask for a mill condition (n_balls, rpm, restitution_preset, "
            f"counting_rule) = {key} this model cannot run: {first}"
        )
        err.field, err.value, err.expected = first.field, first.value, first.expected
        err.row = rows[0]  # type: ignore[attr-defined]
        raise err
    return out


def _mill_prediction(
    r: dict[str, Any], run: MillRun
) -> tuple[float, float, float | None, float | None, str | None]:
    """(prediction, σ, specific energy, its σ, note) of one mill row."""
    obs = r["observable"]
    s = run.summary
    if obs in SUMMARY_OBSERVABLES:
        return float(s[obs]), float(s[f"{obs}_stderr"]), None, None, None
    if obs == "impact_histogram":
        k = int(r["energy_bin_mj"])
        scale = 1e-3 / run.histogram_bin
        if abs(scale - round(scale)) > 1e-9:
            return (
                math.nan,
                math.nan,
                None,
                None,
                f"the run's histogram bins are {run.histogram_bin} J, not 1 mJ",
            )
        counts = run.histogram_normal
        c = float(counts[k]) if k < counts.size - 1 else math.nan
        if math.isnan(c):
            return math.nan, math.nan, None, None, f"bin {k} mJ is beyond the run's histogram"
        return c / run.revolutions, math.sqrt(max(c, 1.0)) / run.revolutions, None, None, None
    if obs == "departure_angle":
        a, se, note = departure_angle(run)
        return a, se, None, None, note
    if obs == "reaction_fraction":
        per_kg = float(r["time_s"]) / float(r["powder_mass_kg"])
        # The kinetic law (in compare) turns the specific energy into a fraction.
        energy, energy_se = float(s["power_total"]) * per_kg, float(s["power_total_stderr"]) * per_kg
        return None, None, energy, energy_se, None  # type: ignore[return-value]
    raise AssertionError(obs)


def _drop_prediction(r: dict[str, Any], d: Any) -> tuple[float, float, None, None, None]:
    return float(getattr(d, r["observable"])), 0.0, None, None, None


def _attach(meas: pl.DataFrame, preds: list[tuple[Any, ...]]) -> pl.DataFrame:
    cols = list(PREDICTION_COLUMNS)
    data = {c: [p[i] for p in preds] for i, c in enumerate(cols)}
    return pl.concat([meas, pl.DataFrame(data, schema=PREDICTION_COLUMNS)], how="horizontal")


Ensemble = dict[tuple[int, float, float], int]
"""Starts per mill condition (n_balls, rpm, restitution_preset); conditions not named run
one start."""


def _check_ensemble(ensemble: Any) -> Ensemble:
    if ensemble is None:
        return {}
    if isinstance(ensemble, bool) or not isinstance(ensemble, (int, dict)):
        raise invalid(
            "ensemble",
            ensemble,
            "must be an integer >= 1 (starts for every mill condition) or a dict "
            "{(n_balls, rpm, restitution_preset): starts}",
        )
    if isinstance(ensemble, int):
        if ensemble < 1:
            raise invalid("ensemble", ensemble, "must be >= 1 (the number of starts per mill condition)")
        return {"*": ensemble}  # type: ignore[dict-item]
    out: Ensemble = {}
    for k, v in ensemble.items():
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise invalid(f"ensemble[{k!r}]", v, "must be an integer >= 1 (the number of starts)")
        if not (isinstance(k, tuple) and len(k) == 3):
            raise invalid("ensemble", k, "keys must be (n_balls, rpm, restitution_preset) tuples")
        out[(int(k[0]), float(k[1]), float(k[2]))] = v
    return out


def _starts(ens: Ensemble, key: MillKey) -> int:
    return ens.get(key[:3], ens.get("*", 1))  # type: ignore[call-overload, no-any-return]


#: Each start of an ensemble runs this fraction of ``revolutions`` (at least 4): the spread
#: between starts, not each start's own noise, is what an ensemble is for, and the K starts
#: together still record more than one full-length run (K/4 of it; 1.5× at K = 6).
ENSEMBLE_FRACTION = 0.25


def member_revolutions(revolutions: float, starts: int) -> float:
    """Recorded revolutions of each start of a ``starts``-member ensemble."""
    return float(revolutions) if starts <= 1 else max(4.0, float(revolutions) * ENSEMBLE_FRACTION)


def _combine(members: list[tuple[float, float, float | None, float | None, str | None]]) -> tuple[Any, ...]:
    """One row's prediction from the starts of an ensemble: the moment-matched mixture of
    the starts (a realisation drawn from the ensemble: mean over starts, variance over
    starts (1 + 1/K), floored at the starts' own mean squared standard error / K). Every sum
    is exactly rounded (:mod:`pmill_rs._exact`), not numpy's SIMD-dependent reductions."""
    if len(members) == 1:
        return members[0]
    p = np.array([m[0] if m[0] is not None else math.nan for m in members], dtype=float)
    se = np.array([m[1] if m[1] is not None else math.nan for m in members], dtype=float)
    ok = np.isfinite(p)
    note = next((m[4] for m in members if m[4]), None)
    if members[0][2] is not None:  # reaction rows: the specific energy is combined instead
        e = np.array([m[2] for m in members], dtype=float)
        es = np.array([m[3] for m in members], dtype=float)
        k = e.size
        var = max(_exact.var(e, ddof=1) * (1 + 1 / k), _exact.sum_sq(es) / k / k)
        return None, None, _exact.mean(e), math.sqrt(var), None
    if ok.sum() < max(2, (len(members) + 1) // 2):
        return (
            math.nan,
            math.nan,
            None,
            None,
            note or f"predicted by only {int(ok.sum())} of {len(members)} starts",
        )
    p, se = p[ok], se[ok]
    k = p.size
    var = max(_exact.var(p, ddof=1) * (1 + 1 / k), _exact.sum_sq(np.nan_to_num(se)) / k / k)
    return _exact.mean(p), math.sqrt(var), None, None, None


@takes_run_options(revolutions=50, warmup=5, workers=2, positional=("revolutions", "warmup"))
def predict_many(
    models: Sequence[Any],
    measurements: _meas.Source,
    *,
    run: RunOptions,
    ensemble: int | Ensemble | None = None,
    ensembles_out: list[dict[Any, EnsembleInfo]] | None = None,
    spread: dict[tuple[int, float, float], dict[str, float]] | None = None,
) -> list[pl.DataFrame]:
    """:func:`predict` for several models at once, all their mill conditions sharing one
    pool of ``run.workers`` threads (e.g. the perturbed models of a sensitivity).

    ``ensemble``: starts per mill condition (an integer for all, or a dict
    {(n_balls, rpm, restitution_preset): starts}; default 1, the lattice start). A
    condition with K > 1 starts runs starts 0..K-1 (``Model.start``) for
    :func:`member_revolutions` each and predicts every row as the moment-matched mixture of
    its starts, so that a condition whose starts split into regimes (rolling or tumbling)
    carries that spread in its σ. ``ensembles_out``: a list that receives, per model, the
    :class:`EnsembleInfo` of each ensemble condition. ``spread``: per condition
    (n_balls, rpm, restitution_preset), a floor on the prediction σ of each summary
    observable (:meth:`EnsembleInfo.spread`)."""
    revolutions = float(run.revolutions)
    ens = _check_ensemble(ensemble)
    meas = _meas.load(measurements)
    rows = meas.to_dicts()
    keys = _row_keys(meas)
    variants = [_mill_variants(m, meas, keys) for m in models]
    jobs: list[tuple[int, MillKey, int, Any, float]] = []
    for mi, vs in enumerate(variants):
        for key, v in vs.items():
            k = _starts(ens, key)
            jobs += [
                (mi, key, st, v if st == 0 else v.replace(start=st), member_revolutions(revolutions, k))
                for st in range(k)
            ]
    runs = _run_mills([j[3] for j in jobs], [j[4] for j in jobs], run)
    by: dict[tuple[int, MillKey], list[MillRun]] = {}
    for (mi, key, _, _, _), run in zip(jobs, runs):
        by.setdefault((mi, key), []).append(run)
    if ensembles_out is not None:
        for mi in range(len(models)):
            ensembles_out.append(
                {key: ensemble_info(key, rs) for (m2, key), rs in by.items() if m2 == mi and len(rs) > 1}
            )
    out = []
    for mi, model in enumerate(models):
        drops: dict[tuple[float, str], Any] = {}
        preds: list[tuple[Any, ...]] = []
        for r in rows:
            o = OBSERVABLES[r["observable"]]
            if o.kind == "drop":
                key = _drop_key(r)
                if key not in drops:
                    drops[key] = _drop(model, *key)
                preds.append(_drop_prediction(r, drops[key]))
            elif r["observable"] in KINEMATIC_OBSERVABLES:
                preds.append(_kinematic_prediction(r, variants[mi][keys[int(r["row"])]]))
            else:
                pr = _combine([_mill_prediction(r, run) for run in by[(mi, keys[int(r["row"])])]])
                fl = (spread or {}).get(keys[int(r["row"])][:3], {}).get(r["observable"], 0.0)
                if fl > 0 and pr[1] is not None and math.isfinite(pr[1]) and pr[1] < fl:
                    pr = (pr[0], fl, *pr[2:])
                preds.append(pr)
        out.append(_attach(meas, preds))
    return out


def _drop(model: Any, speed: float, surface: str) -> Any:
    return drop_test(model, impact_speed=speed, surface=surface)


@takes_run_options(revolutions=50, warmup=5, workers=2, positional=("revolutions", "warmup"))
def predict(
    model: Any,
    measurements: _meas.Source,
    *,
    run: RunOptions,
    ensemble: int | Ensemble | None = None,
) -> pl.DataFrame:
    """The DEM's predictions for every row of ``measurements`` (a path or DataFrame,
    validated by :func:`pmill_rs.measurements.load`).

    Each distinct mill condition is simulated once with :func:`mill_model` for
    ``revolutions`` recorded vial revolutions (>= 2) after ``warmup`` discarded ones, on
    ``workers`` threads; each distinct drop test runs once. Returns the measurement table
    with :data:`PREDICTION_COLUMNS` added: ``prediction`` and ``prediction_sigma`` (the
    simulation's standard error, in the row's unit), ``specific_energy`` and
    ``specific_energy_sigma`` (J/kg, ``reaction_fraction`` rows, whose ``prediction`` is
    left to the kinetic law of :func:`compare`) and a ``note`` where a row has no
    prediction. ``ensemble``: starts per condition, see :func:`predict_many`."""
    return predict_many([model], measurements, run=run, ensemble=ensemble)[0]


class DEM:
    """The PMILL DEM as a :class:`Predictor`: ``model`` simulated for ``revolutions``
    recorded vial revolutions after ``warmup``, on ``workers`` threads."""

    def __init__(
        self,
        model: Any,
        revolutions: float = 50,
        warmup: float = 5,
        *,
        workers: int = 2,
        progress: bool | None = None,
        name: str | None = None,
        ensemble: int | Ensemble | None = None,
    ) -> None:
        if not isinstance(model, _core.Model):
            raise invalid("model", type(model).__name__, "must be a pmill_rs.Model")
        self.model = model
        self.ensemble = ensemble
        _check_ensemble(ensemble)
        self.run = RunOptions(revolutions=revolutions, warmup=warmup, workers=workers, progress=progress)
        self.revolutions, self.warmup, self.workers = float(revolutions), float(warmup), workers
        self.progress = progress
        effects = getattr(model, "effects", None) or {}
        self.name = name or ("PMILL DEM" + (" + " + " + ".join(effects) if effects else ""))

    def predict(self, measurements: _meas.Source) -> pl.DataFrame:
        """See :func:`predict`."""
        return predict(self.model, measurements, run=self.run, ensemble=self.ensemble)

    def with_params(self, values: dict[str, float]) -> DEM:
        """The same runs of the model with parameters set (see :func:`pmill_rs.calibration.set_params`)."""
        return DEM(
            set_params(self.model, values),
            self.revolutions,
            self.warmup,
            workers=self.workers,
            progress=self.progress,
            name=self.name,
            ensemble=self.ensemble,
        )

    def __repr__(self) -> str:
        return f"DEM(revolutions={self.revolutions:g}, warmup={self.warmup:g})"


# ---------------------------------------------------------------------------------------
# The kinetic law of reaction_fraction
# ---------------------------------------------------------------------------------------


def _kinetic_chi2(k: float, f: np.ndarray, sig: np.ndarray, e: np.ndarray, se: np.ndarray) -> float:
    p = _exact.exp(-k * e)
    var = sig**2 + (k * p * se) ** 2
    return _exact.fsum(((f - p) ** 2 / var).tolist())


def fit_rate_constant(
    f: np.ndarray, sigma: np.ndarray, energy: np.ndarray, energy_sigma: np.ndarray
) -> tuple[float, float]:
    """Least-squares rate constant k (kg/J) of f = exp(-k E) and its standard error, from
    measured fractions ``f`` ± ``sigma`` and specific energies ``energy`` ± ``energy_sigma``
    (J/kg). A coarse scan in log k over k E from 1e-4 to 30, then a bounded refinement
    (χ²(k) can have a second local minimum when the fractions are noisy)."""
    e_pos = energy[energy > 0]
    if e_pos.size == 0:
        return math.nan, math.nan
    lo, hi = math.log(1e-4 / float(e_pos.max())), math.log(30.0 / float(e_pos.min()))
    grid = np.linspace(lo, hi, 121)
    vals = [_kinetic_chi2(math.exp(g), f, sigma, energy, energy_sigma) for g in grid]
    j = int(np.argmin(vals))
    a, b = grid[max(j - 1, 0)], grid[min(j + 1, grid.size - 1)]
    from scipy.optimize import minimize_scalar  # lazy: scipy costs ~0.5 s at import

    res = minimize_scalar(
        lambda g: _kinetic_chi2(math.exp(g), f, sigma, energy, energy_sigma),
        bounds=(a, b),
        method="bounded",
        options={"xatol": 1e-10},
    )
    k = math.exp(float(res.x))
    # Curvature of χ²(k): σ_k² = 2 / (d²χ²/dk²).
    h = 1e-3 * k
    c0 = _kinetic_chi2(k, f, sigma, energy, energy_sigma)
    cp = _kinetic_chi2(k + h, f, sigma, energy, energy_sigma)
    cm = _kinetic_chi2(max(k - h, 0.0), f, sigma, energy, energy_sigma)
    curv = (cp - 2 * c0 + cm) / (h * h)
    return k, math.sqrt(2.0 / curv) if curv > 0 else math.nan
