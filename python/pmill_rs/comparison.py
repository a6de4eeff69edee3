"""Compare a model with measurements: predictions with their uncertainty, residuals,
scores, where the model fails, plots and a report.

>>> import pmill_rs.comparison                                          # doctest: +SKIP
>>> comp = pmill_rs.compare(pmill_rs.Model.paper(), "mill.csv")     # doctest: +SKIP
>>> comp.scores; comp.worst(5); comp.report("out/")                 # doctest: +SKIP

``pmill_rs.compare`` is :func:`compare`; this module holds it with its results and tools.

Predictions (:func:`predict`, :class:`DEM`)
    Every distinct mill condition (``n_balls``, ``rpm``, ``restitution_preset``) of the
    measurement table is simulated once, and every distinct drop test (``impact_speed``,
    ``surface``) is run once; the rows share them. Mill conditions run in parallel threads
    (the engine releases the GIL). Each prediction carries its simulation uncertainty:

    - slip factor, powers, impacts per revolution: the run's batch-means standard error
      over revolutions (``Run.summary`` ``<name>_stderr``);
    - ``impact_histogram``: Poisson, sqrt(max(count, 1)) / revolutions (a bin the run never
      filled still carries one count's uncertainty; impacts come in bursts, so this is a
      lower bound);
    - ``departure_angle``: the larger of the circular standard error of the mean direction
      over the departures, sqrt(δ/n) with δ = (1 - ρ₂) / (2 R̄²) (R̄ the mean resultant
      length, ρ₂ the mean of cos 2(θ - θ̄)), and the batch-means standard error over
      revolutions (when at least 4 revolutions have departures), since departures of one
      revolution are correlated;
    - drop tests: 0 (the drop test is deterministic).

    The DEM is deterministic: the same model and conditions always give the same numbers,
    so repeated evaluations are identical (the common random numbers of calibration). Runs
    are cached by (model, conditions, revolutions, warm-up).

The kinetic law for ``reaction_fraction``
    The paper's Fig 1 measures the remaining Ni fraction f_Ni after milling; the paper
    links it to the dissipated energy. The comparison uses first-order kinetics in the
    energy dissipated per kilogram of powder,

        f = exp(-k E),   E = P_total x t / m_powder   (J/kg),

    with P_total the predicted ``power_total`` (W) at the row's mill condition, t =
    ``time_s`` and m_powder = ``powder_mass_kg``. The rate constant k (kg/J) belongs to the
    chemistry, not to the DEM model: it is fitted by least squares over the
    ``reaction_fraction`` rows (one degree of freedom less), unless ``rate_constant`` is
    given. Its value and standard error are in ``Comparison.fitted``. The prediction's σ
    is the simulation uncertainty of P_total propagated through the law, k f σ_E.

Scores
    residual = value - prediction; z = residual / sqrt(σ_pred² + σ²). Per observable and
    overall: χ² = Σ z², dof = rows - fitted parameters, χ²/dof, its p-value, and the
    normalised RMSE, sqrt(mean(residual²)) / sqrt(mean(value²)) (by the RMS of σ instead
    if every value is 0; overall: the RMS over rows of residual / that observable's
    scale). Rows a model cannot predict (e.g. a
    drop test for the kinematic baseline, a departure angle of a charge that never
    tumbles) are kept in the table with a ``note`` and left out of the scores.

Models
    :func:`compare` accepts a :class:`pmill_rs.Model` (simulated by :class:`DEM`) or any
    object with a ``predict(measurements) -> DataFrame`` method returning, for every
    ``row`` of the validated table, ``prediction`` and ``prediction_sigma`` (null where it
    cannot predict, optionally with a ``note``), and for ``reaction_fraction`` rows
    either a prediction or ``specific_energy`` / ``specific_energy_sigma`` (J/kg) for the
    kinetic law. :class:`pmill_rs.kinematic.Kinematic` is such a model.
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Protocol, Sequence, runtime_checkable

import numpy as np
import polars as pl

from . import _core, _exact
from ._runner import accepts_run_options, advance, cache_name, run_pool
from . import measurements as _meas
from .errors import InvalidParameterError, invalid
from .measurements import CONDITIONS, DROP_CONDITIONS, MILL_CONDITIONS, OBSERVABLES

__all__ = [
    "compare",
    "predict",
    "predict_many",
    "DEM",
    "Comparison",
    "Predictor",
    "history",
    "mill_model",
    "PAPER_DAMPING_RATIO",
    "PREDICTION_COLUMNS",
    "clear_cache",
    "EnsembleInfo",
    "ensemble_info",
    "member_revolutions",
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

# Summary fields that are observables as such.
_SUMMARY_OBSERVABLES = ("slip_factor", "power_normal", "power_tangential", "power_total", "power_input", "impacts_per_rev")
#: Observables of the mill's motion (camera tracks): the model states them exactly.
KINEMATIC_OBSERVABLES = ("arm_speed", "wall_speed")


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
    model: Any, n_balls: int, rpm: float = 300.0, restitution_preset: float = 0.5, counting_rule: str | None = None, histogram_bins: int | None = None, start: int | None = None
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
        raise invalid("restitution_preset", restitution_preset, "must be 0.5 or 0.3 (the paper's restitution presets)")
    if histogram_bins is not None and histogram_bins > model.histogram_bins:
        fields["histogram_bins"] = int(histogram_bins)
    return model.replace(**fields)


MillKey = tuple[int, float, float, "str | None"]


def _mill_key(r: dict[str, Any]) -> MillKey:
    return (int(r["n_balls"]), float(r["rpm"]), float(r["restitution_preset"]), r.get("counting_rule"))


def _drop_key(r: dict[str, Any]) -> tuple[float, str]:
    return (float(r["impact_speed"]), str(r["surface"]))


# ---------------------------------------------------------------------------------------
# One mill condition
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MillRun:
    """What a prediction keeps of one simulated mill condition (SI units)."""

    summary: dict[str, Any]
    """``Simulation.summary()``: estimates and their batch-means standard errors."""
    histogram_normal: np.ndarray
    """Impacts per 1 mJ bin of normal dissipated energy, over the whole recorded run."""
    histogram_bin: float
    """Bin width (J)."""
    departure_angles: np.ndarray
    """Angle of each departure point from +x (rad)."""
    departure_revolution: np.ndarray
    """Recorded revolution (0-based) in which each departure started."""
    revolutions: int
    """Recorded vial revolutions."""
    wall_time_s: float


def _circular_mean(a: np.ndarray) -> tuple[float, float, float]:
    """(mean direction, mean resultant length R̄, ρ₂ = mean cos 2(θ - θ̄))."""
    c, s = _exact.mean(_exact.cos(a)), _exact.mean(_exact.sin(a))
    mu = math.atan2(s, c)
    rbar = math.hypot(c, s)
    rho2 = _exact.mean(_exact.cos(2.0 * (a - mu)))
    return mu, rbar, rho2


def departure_angle(run: MillRun) -> tuple[float, float, str | None]:
    """The mean departure point as an elevation up the wall (deg; 0 at the bottom of the
    charge, +x, 180 at the top) with its standard error (deg), or NaN and why."""
    a = run.departure_angles
    if a.size == 0:
        return math.nan, math.nan, "no departures: the charge does not tumble"
    if a.size < 2:
        return math.nan, math.nan, f"only {a.size} departure: too few for a mean and its uncertainty"
    mu, rbar, rho2 = _circular_mean(a)
    elevation = abs(math.degrees(mu))
    if rbar <= 1e-9:
        return math.nan, math.nan, "departures spread evenly round the wall: no mean direction"
    delta = (1.0 - rho2) / (2.0 * rbar * rbar)
    se = math.sqrt(max(delta, 0.0) / a.size)
    # Batch means over revolutions: departures within a revolution are correlated.
    revs = np.unique(run.departure_revolution)
    if revs.size >= 4:
        means = np.array([_circular_mean(a[run.departure_revolution == r])[0] for r in revs])
        # Each revolution's offset from the mean direction, wrapped to (-π, π].
        d = np.array([math.atan2(math.sin(x), math.cos(x)) for x in (means - mu).tolist()])
        se = max(se, float(np.std(d, ddof=1) / math.sqrt(revs.size)))
    return elevation, math.degrees(se), None


class _Stop(Exception):
    pass


def _run_mill(model: Any, revolutions: float, warmup: float, counter: list[int], lock: threading.Lock, stop: threading.Event) -> MillRun:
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


def _run_many(jobs: list[Any], revolutions: float | Sequence[float], warmup: float, workers: int, progress: bool | None) -> list[MillRun]:
    """Simulate each model in ``jobs`` (cached ones are not rerun), ``workers`` at a time,
    for ``revolutions`` recorded revolutions (one figure, or one per job)."""
    revs = [float(revolutions)] * len(jobs) if isinstance(revolutions, (int, float)) else [float(x) for x in revolutions]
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
        order = sorted(distinct.items(), key=lambda kv: -(kv[1][1].n_balls + 4) * (revs[kv[1][0]] + warmup) / kv[1][1].rpm)
        total = int(sum((revs[i] + warmup) * m.revolution_period / m.dt for _, (i, m) in order))
        per_rev = sum(m.revolution_period / m.dt for _, (_, m) in order) / len(order)
        tasks = {key: (lambda sh, m=m, r=revs[i]: _run_mill(m, r, warmup, sh.counter, sh.lock, sh.stop)) for key, (i, m) in order}
        weights = {key: (revs[i] + warmup) * m.revolution_period / m.dt for key, (i, m) in order}
        names = {key: cache_name("mill_run", m, revolutions=revs[i], warmup=float(warmup)) for key, (i, m) in order}
        done = run_pool(tasks, workers=workers, total_steps=total, steps_per_rev=per_rev * len(order), progress=progress, weights=weights, names=names)
        with _CACHE_LOCK:
            for key, run in done.items():
                _CACHE[key] = run
                _CACHE.move_to_end(key)
            while len(_CACHE) > _CACHE_SIZE:
                _CACHE.popitem(last=False)
        for i, m in todo:
            results[i] = done[_cache_key(m, revs[i], warmup)]
    return [results[i] for i in range(len(jobs))]


# ---------------------------------------------------------------------------------------
# Predictions
# ---------------------------------------------------------------------------------------


def _check_run_args(revolutions: Any, warmup: Any, workers: Any) -> tuple[float, float, int]:
    if isinstance(revolutions, bool) or not isinstance(revolutions, (int, float)) or not math.isfinite(revolutions) or revolutions < 2:
        raise invalid("revolutions", revolutions, "must be finite and >= 2 vial revolutions (batch means need two)")
    if isinstance(warmup, bool) or not isinstance(warmup, (int, float)) or not math.isfinite(warmup) or warmup < 0:
        raise invalid("warmup", warmup, "must be finite and >= 0 vial revolutions")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise invalid("workers", workers, "must be an integer >= 1")
    return float(revolutions), float(warmup), workers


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


def _mill_variants(model: Any, meas: pl.DataFrame, keys: dict[int, MillKey] | None = None) -> dict[MillKey, Any]:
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
            f"measurement rows {rows} ask for a mill condition (n_balls, rpm, restitution_preset, counting_rule) = {key} this model cannot run: {first}"
        )
        err.field, err.value, err.expected = first.field, first.value, first.expected
        err.row = rows[0]  # type: ignore[attr-defined]
        raise err
    return out


def _mill_prediction(r: dict[str, Any], run: MillRun) -> tuple[float, float, float | None, float | None, str | None]:
    """(prediction, σ, specific energy, its σ, note) of one mill row."""
    obs = r["observable"]
    s = run.summary
    if obs in _SUMMARY_OBSERVABLES:
        return float(s[obs]), float(s[f"{obs}_stderr"]), None, None, None
    if obs == "impact_histogram":
        k = int(r["energy_bin_mj"])
        scale = 1e-3 / run.histogram_bin
        if abs(scale - round(scale)) > 1e-9:
            return math.nan, math.nan, None, None, f"the run's histogram bins are {run.histogram_bin} J, not 1 mJ"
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
        return None, None, float(s["power_total"]) * per_kg, float(s["power_total_stderr"]) * per_kg, None  # type: ignore[return-value]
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
        raise invalid("ensemble", ensemble, "must be an integer >= 1 (starts for every mill condition) or a dict {(n_balls, rpm, restitution_preset): starts}")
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
    starts (1 + 1/K), floored at the starts' own mean squared standard error / K)."""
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
        var = max(float(np.var(e, ddof=1)) * (1 + 1 / k), float(np.mean(es**2)) / k)
        return None, None, float(np.mean(e)), math.sqrt(var), None
    if ok.sum() < max(2, (len(members) + 1) // 2):
        return math.nan, math.nan, None, None, note or f"predicted by only {int(ok.sum())} of {len(members)} starts"
    p, se = p[ok], se[ok]
    k = p.size
    var = max(float(np.var(p, ddof=1)) * (1 + 1 / k), float(np.mean(np.nan_to_num(se) ** 2)) / k)
    return float(np.mean(p)), math.sqrt(var), None, None, None


@dataclass(frozen=True)
class EnsembleInfo:
    """What an ensemble of starts says about one mill condition."""

    key: tuple[Any, ...]
    """(n_balls, rpm, restitution_preset, counting_rule)."""
    starts: int
    slip_factor: np.ndarray
    power_input: np.ndarray
    impacts_per_rev: np.ndarray
    regimes: list[tuple[float, float, float]]
    """(fraction of starts, mean slip factor, mean power input W) of each regime."""
    summaries: list[dict[str, Any]] = field(default_factory=list, repr=False)
    """Each start's run summary."""
    labels: list[int] = field(default_factory=list, repr=False)
    """Each start's regime (0 or 1)."""

    def spread(self) -> dict[str, float]:
        """Half the distance between the two regimes' means, per summary observable (empty
        for one regime): how far a realisation of this condition can sit from a prediction
        made in the other regime. The diagnosis floors the σ of a multistable condition's
        rows with it for every candidate, since a few starts cannot tell whether a nearby
        parameter value has moved the regimes' fractions or only not sampled one."""
        if not self.multistable:
            return {}
        lab = np.array(self.labels)
        out = {}
        for name in _SUMMARY_OBSERVABLES:
            v = np.array([float(sm[name]) for sm in self.summaries])
            out[name] = 0.5 * abs(float(np.mean(v[lab == 0])) - float(np.mean(v[lab == 1])))
        return out

    @property
    def multistable(self) -> bool:
        return len(self.regimes) > 1

    def describe(self) -> str:
        n, rpm, pre, rule = self.key
        where = f"N = {n}, {rpm:g} rpm" + (f", e preset {pre:g}" if pre != 0.5 else "")
        if not self.multistable:
            return f"{where}: {self.starts} starts, one regime (f_s {np.mean(self.slip_factor):.2f}, P_in {np.mean(self.power_input):.3g} W)"
        parts = [f"{w:.0%} with f_s {fs:.2f}, P_in {pw:.3g} W" for w, fs, pw in self.regimes]
        return f"{where}: multistable over {self.starts} starts: " + "; ".join(parts)


def regimes_of(slip: np.ndarray, power: np.ndarray, impacts: np.ndarray, se: np.ndarray, *, separation: float = 6.0) -> list[int]:
    """Regime label (0, 1) of each start: split at the widest gap of the standardised
    power and impact rate (first principal direction) when that gap is at least
    ``separation`` pooled standard errors and wider than every spread within the two
    sides; otherwise all 0. ``se``: (starts, 2) standard errors of power and impacts."""
    k = power.size
    if k < 2:
        return [0] * k
    x = np.column_stack([power, impacts]) / np.maximum(np.sqrt(np.mean(se**2, axis=0)), 1e-300)
    x = x - x.mean(axis=0)
    if not np.all(np.isfinite(x)):
        return [0] * k
    u, sv, vt = _exact.svd(x)
    proj = _exact.matvec(x, vt[0])
    order = np.argsort(proj)
    gaps = np.diff(proj[order])
    j = int(np.argmax(gaps))
    gap = float(gaps[j])
    lo, hi = proj[order[: j + 1]], proj[order[j + 1 :]]
    inner = max(float(np.ptp(lo)) if lo.size else 0.0, float(np.ptp(hi)) if hi.size else 0.0)
    if gap < separation or gap < inner:
        return [0] * k
    labels = np.zeros(k, dtype=int)
    labels[order[j + 1 :]] = 1
    return labels.tolist()


def ensemble_info(key: tuple[Any, ...], runs: list[MillRun]) -> EnsembleInfo:
    """:class:`EnsembleInfo` of the runs of one condition's starts."""
    g = lambda name: np.array([float(r.summary[name]) for r in runs])  # noqa: E731
    slip, power, imp = g("slip_factor"), g("power_input"), g("impacts_per_rev")
    se = np.column_stack([g("power_input_stderr"), g("impacts_per_rev_stderr")])
    labels = np.array(regimes_of(slip, power, imp, np.nan_to_num(se, nan=0.0)))
    regimes = []
    for lab in sorted(set(labels.tolist())):
        sel = labels == lab
        regimes.append((float(sel.mean()), float(np.mean(slip[sel])), float(np.mean(power[sel]))))
    regimes.sort(key=lambda t: -t[1])
    return EnsembleInfo(key=key, starts=len(runs), slip_factor=slip, power_input=power, impacts_per_rev=imp, regimes=regimes, summaries=[r.summary for r in runs], labels=labels.tolist())


def predict_many(
    models: Sequence[Any],
    measurements: _meas.Source,
    revolutions: float = 50,
    warmup: float = 5,
    *,
    workers: int = 2,
    progress: bool | None = None,
    ensemble: int | Ensemble | None = None,
    ensembles_out: list[dict[Any, EnsembleInfo]] | None = None,
    spread: dict[tuple[int, float, float], dict[str, float]] | None = None,
) -> list[pl.DataFrame]:
    """:func:`predict` for several models at once, all their mill conditions sharing one
    pool of ``workers`` threads (e.g. the perturbed models of a sensitivity).

    ``ensemble``: starts per mill condition (an integer for all, or a dict
    {(n_balls, rpm, restitution_preset): starts}; default 1, the lattice start). A
    condition with K > 1 starts runs starts 0..K-1 (``Model.start``) for
    :func:`member_revolutions` each and predicts every row as the moment-matched mixture of
    its starts, so that a condition whose starts split into regimes (rolling or tumbling)
    carries that spread in its σ. ``ensembles_out``: a list that receives, per model, the
    :class:`EnsembleInfo` of each ensemble condition. ``spread``: per condition
    (n_balls, rpm, restitution_preset), a floor on the prediction σ of each summary
    observable (:meth:`EnsembleInfo.spread`)."""
    revolutions, warmup, workers = _check_run_args(revolutions, warmup, workers)
    ens = _check_ensemble(ensemble)
    meas = _meas.load(measurements)
    rows = meas.to_dicts()
    keys = _row_keys(meas)
    variants = [_mill_variants(m, meas, keys) for m in models]
    jobs: list[tuple[int, MillKey, int, Any, float]] = []
    for mi, vs in enumerate(variants):
        for key, v in vs.items():
            k = _starts(ens, key)
            jobs += [(mi, key, st, v if st == 0 else v.replace(start=st), member_revolutions(revolutions, k)) for st in range(k)]
    runs = _run_many([j[3] for j in jobs], [j[4] for j in jobs], warmup, workers, progress)
    by: dict[tuple[int, MillKey], list[MillRun]] = {}
    for (mi, key, _, _, _), run in zip(jobs, runs):
        by.setdefault((mi, key), []).append(run)
    if ensembles_out is not None:
        for mi in range(len(models)):
            ensembles_out.append({key: ensemble_info(key, rs) for (m2, key), rs in by.items() if m2 == mi and len(rs) > 1})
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
    from ._api import drop_test

    return drop_test(model, impact_speed=speed, surface=surface)


def predict(
    model: Any,
    measurements: _meas.Source,
    revolutions: float = 50,
    warmup: float = 5,
    *,
    workers: int = 2,
    progress: bool | None = None,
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
    return predict_many([model], measurements, revolutions, warmup, workers=workers, progress=progress, ensemble=ensemble)[0]


class DEM:
    """The PMILL DEM as a :class:`Predictor`: ``model`` simulated for ``revolutions``
    recorded vial revolutions after ``warmup``, on ``workers`` threads."""

    def __init__(
        self, model: Any, revolutions: float = 50, warmup: float = 5, *, workers: int = 2, progress: bool | None = None, name: str | None = None, ensemble: int | Ensemble | None = None
    ) -> None:
        if not isinstance(model, _core.Model):
            raise invalid("model", type(model).__name__, "must be a pmill_rs.Model")
        self.model = model
        self.ensemble = ensemble
        _check_ensemble(ensemble)
        self.revolutions, self.warmup, self.workers = _check_run_args(revolutions, warmup, workers)
        self.progress = progress
        effects = getattr(model, "effects", None) or {}
        self.name = name or ("PMILL DEM" + (" + " + " + ".join(effects) if effects else ""))

    def predict(self, measurements: _meas.Source) -> pl.DataFrame:
        """See :func:`predict`."""
        return predict(self.model, measurements, self.revolutions, self.warmup, workers=self.workers, progress=self.progress, ensemble=self.ensemble)

    def with_params(self, values: dict[str, float]) -> DEM:
        """The same runs of the model with parameters set (see :func:`pmill_rs.calibration.set_params`)."""
        from .params import set_params

        return DEM(set_params(self.model, values), self.revolutions, self.warmup, workers=self.workers, progress=self.progress, name=self.name, ensemble=self.ensemble)

    def __repr__(self) -> str:
        return f"DEM(revolutions={self.revolutions:g}, warmup={self.warmup:g})"


# ---------------------------------------------------------------------------------------
# The kinetic law of reaction_fraction
# ---------------------------------------------------------------------------------------


def _kinetic_chi2(k: float, f: np.ndarray, sig: np.ndarray, e: np.ndarray, se: np.ndarray) -> float:
    p = _exact.exp(-k * e)
    var = sig**2 + (k * p * se) ** 2
    return _exact.fsum(((f - p) ** 2 / var).tolist())


def fit_rate_constant(f: np.ndarray, sigma: np.ndarray, energy: np.ndarray, energy_sigma: np.ndarray) -> tuple[float, float]:
    """Least-squares rate constant k (kg/J) of f = exp(-k E) and its standard error, from
    measured fractions ``f`` ± ``sigma`` and specific energies ``energy`` ± ``energy_sigma``
    (J/kg). A coarse scan in log k over k E from 1e-4 to 30, then a bounded refinement
    (χ²(k) can have a second local minimum when the fractions are noisy)."""
    from scipy.optimize import minimize_scalar

    e_pos = energy[energy > 0]
    if e_pos.size == 0:
        return math.nan, math.nan
    lo, hi = math.log(1e-4 / float(e_pos.max())), math.log(30.0 / float(e_pos.min()))
    grid = np.linspace(lo, hi, 121)
    vals = [_kinetic_chi2(math.exp(g), f, sigma, energy, energy_sigma) for g in grid]
    j = int(np.argmin(vals))
    a, b = grid[max(j - 1, 0)], grid[min(j + 1, grid.size - 1)]
    res = minimize_scalar(lambda g: _kinetic_chi2(math.exp(g), f, sigma, energy, energy_sigma), bounds=(a, b), method="bounded", options={"xatol": 1e-10})
    k = math.exp(float(res.x))
    # Curvature of χ²(k): σ_k² = 2 / (d²χ²/dk²).
    h = 1e-3 * k
    c0 = _kinetic_chi2(k, f, sigma, energy, energy_sigma)
    cp = _kinetic_chi2(k + h, f, sigma, energy, energy_sigma)
    cm = _kinetic_chi2(max(k - h, 0.0), f, sigma, energy, energy_sigma)
    curv = (cp - 2 * c0 + cm) / (h * h)
    return k, math.sqrt(2.0 / curv) if curv > 0 else math.nan


# ---------------------------------------------------------------------------------------
# Comparison
# ---------------------------------------------------------------------------------------

#: Columns of ``Comparison.table`` after the conditions.
RESULT_COLUMNS = ("unit", "value", "sigma", "prediction", "prediction_sigma", "residual", "combined_sigma", "z", "used", "note")


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x * x))) if x.size else math.nan


@dataclass(eq=False)
class Comparison:
    """The result of :func:`compare` (all quantities in each row's unit, SI)."""

    model_name: str
    """Which model made the predictions."""
    table: pl.DataFrame = field(repr=False)
    """One row per measurement: ``row``, ``observable``, the conditions, ``unit``,
    ``value``, ``sigma``, ``prediction``, ``prediction_sigma``, ``residual`` (value -
    prediction), ``combined_sigma``, ``z``, ``used`` (in the scores) and ``note``."""
    fitted: dict[str, tuple[float, float]]
    """Parameters of the comparison fitted here, name -> (value, standard error):
    ``rate_constant`` (kg/J) of the kinetic law when fitted."""
    n_fitted: int
    """Model parameters fitted to these measurements elsewhere (e.g. by calibration),
    subtracted from the degrees of freedom."""
    predictions: pl.DataFrame = field(repr=False)
    """The predictor's raw output."""
    wall_time_s: float = 0.0
    """Wall time of the predictions (s)."""

    # ----------------------------------------------------------------- scores

    @property
    def used(self) -> pl.DataFrame:
        """The rows in the scores."""
        return self.table.filter(pl.col("used"))

    @property
    def unpredicted(self) -> pl.DataFrame:
        """The rows the model could not predict, with the reason in ``note``."""
        return self.table.filter(~pl.col("used"))

    def _n_params(self, observable: str | None) -> int:
        nuis = sum(1 for name in self.fitted if observable in (None, "reaction_fraction"))
        return nuis + (self.n_fitted if observable is None else 0)

    @property
    def scores(self) -> pl.DataFrame:
        """Per observable, then ``overall``: ``n`` (rows scored), ``unpredicted``, ``dof``,
        ``chi2``, ``chi2_dof``, ``p_value`` (of χ² at dof), ``nrmse``. Per-observable dof
        subtract only the kinetic rate constant (from ``reaction_fraction``); the overall
        dof also subtract ``n_fitted``."""
        from scipy.stats import chi2 as chi2_dist

        rows = []
        t = self.table
        names = [o for o in OBSERVABLES if o in set(t["observable"].to_list())]
        scaled: list[np.ndarray] = []
        for name in names + [None]:
            sub = t if name is None else t.filter(pl.col("observable") == name)
            u = sub.filter(pl.col("used"))
            z = u["z"].to_numpy()
            n = int(u.height)
            dof = n - self._n_params(name)
            chi2 = _exact.sum_sq(z)
            if name is not None:
                res, val = u["residual"].to_numpy(), u["value"].to_numpy()
                # Normalised by the RMS of the measured values; by the RMS of their σ
                # when every value is 0 (e.g. a slip factor of 0 throughout).
                scale = _rms(val)
                if not scale > 0:
                    scale = _rms(u["sigma"].to_numpy())
                nrmse = _rms(res) / scale if scale > 0 else math.nan
                if scale > 0:
                    scaled.append(res / scale)
            else:
                nrmse = _rms(np.concatenate(scaled)) if scaled else math.nan
            rows.append(
                {
                    "observable": name if name is not None else "overall",
                    "n": n,
                    "unpredicted": int(sub.height - n),
                    "dof": dof,
                    "chi2": chi2,
                    "chi2_dof": chi2 / dof if dof > 0 else math.nan,
                    "p_value": float(chi2_dist.sf(chi2, dof)) if dof > 0 else math.nan,
                    "nrmse": nrmse,
                }
            )
        return pl.DataFrame(rows, schema={"observable": pl.Utf8, "n": pl.Int64, "unpredicted": pl.Int64, "dof": pl.Int64, "chi2": pl.Float64, "chi2_dof": pl.Float64, "p_value": pl.Float64, "nrmse": pl.Float64})

    def score(self, observable: str = "overall") -> dict[str, Any]:
        """One row of :attr:`scores` as a dict."""
        s = self.scores.filter(pl.col("observable") == observable)
        if s.height == 0:
            raise KeyError(f"no observable {observable!r} in this comparison (have: {', '.join(self.scores['observable'].to_list())})")
        return s.row(0, named=True)

    @property
    def chi2(self) -> float:
        """Overall χ² = Σ z² over the scored rows."""
        return _exact.sum_sq(self.used["z"].to_numpy())

    @property
    def dof(self) -> int:
        """Overall degrees of freedom: scored rows - fitted parameters."""
        return int(self.used.height - self._n_params(None))

    @property
    def chi2_dof(self) -> float:
        """Overall χ²/dof (NaN without degrees of freedom)."""
        return self.chi2 / self.dof if self.dof > 0 else math.nan

    @property
    def nrmse(self) -> float:
        """Overall normalised RMSE (see :attr:`scores`)."""
        return float(self.score()["nrmse"])

    @property
    def n_parameters(self) -> int:
        """Parameters fitted to these data: model parameters plus the comparison's own."""
        return self._n_params(None)

    @property
    def aic(self) -> float:
        """Akaike information criterion χ² + 2 p (p = :attr:`n_parameters`)."""
        return self.chi2 + 2.0 * self.n_parameters

    @property
    def bic(self) -> float:
        """Bayesian information criterion χ² + p ln n (n scored rows)."""
        n = max(self.used.height, 1)
        return self.chi2 + self.n_parameters * math.log(n)

    def residual_vector(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(row ids, residuals, combined σ) of the scored rows, in table order: the pieces
        of χ² for fits and sensitivities."""
        u = self.used
        return u["row"].to_numpy(), u["residual"].to_numpy(), u["combined_sigma"].to_numpy()

    def worst(self, k: int = 10) -> pl.DataFrame:
        """The ``k`` scored rows with the largest |z|: where the model fails, by observable
        and condition (only the conditions that observable uses are shown)."""
        u = self.used.with_columns(pl.col("z").abs().alias("abs_z")).sort("abs_z", descending=True).head(k)
        conds = []
        for r in u.iter_rows(named=True):
            o = OBSERVABLES.get(r["observable"])
            cs = o.conditions if o else ()
            conds.append(", ".join(f"{c}={_fmt(r[c])}" for c in cs if r.get(c) is not None))
        return u.select(
            "row",
            "observable",
            pl.Series("conditions", conds, dtype=pl.Utf8),
            "value",
            "sigma",
            "prediction",
            "prediction_sigma",
            "residual",
            "z",
            "unit",
        )

    def by_condition(self, condition: str) -> pl.DataFrame:
        """χ² and mean z of the scored rows grouped by observable and one condition column:
        a quick look at where along a condition axis the misfit sits."""
        if condition not in CONDITIONS:
            raise invalid("condition", condition, f"must be one of: {', '.join(CONDITIONS)}")
        return (
            self.used.filter(pl.col(condition).is_not_null())
            .group_by("observable", condition, maintain_order=True)
            .agg(pl.len().alias("n"), (pl.col("z") ** 2).sum().alias("chi2"), pl.col("z").mean().alias("mean_z"))
            .sort("observable", condition)
        )

    # ----------------------------------------------------------------- output

    def condition_axes(self) -> list[str]:
        """Condition columns that take at least two values among the scored rows of some
        observable that uses them (the axes :meth:`plot_vs` can draw)."""
        axes = []
        for c in CONDITIONS:
            for name in sorted(set(self.table["observable"].to_list())):
                o = OBSERVABLES[name]
                if c not in o.conditions:
                    continue
                sub = self.table.filter((pl.col("observable") == name) & pl.col(c).is_not_null())
                if sub[c].n_unique() >= 2:
                    axes.append(c)
                    break
        return axes

    def plot_vs(self, condition: str, path: str | Path | None = None, *, observables: Sequence[str] | None = None) -> Any:
        """Measured (points, ±σ) and predicted (line, ±σ_pred) against ``condition`` for every
        observable that uses it, one panel each; saved to ``path`` if given. Returns the
        matplotlib Figure."""
        from .plot import measured_vs_predicted

        return measured_vs_predicted(self, condition, path, observables=observables)

    def plot_residuals(self, path: str | Path | None = None) -> Any:
        """z of every scored row, by observable, with the ±1, ±2, ±3 bands."""
        from .plot import residuals

        return residuals(self, path)

    def report(self, directory: str | Path, *, history: Any = None, title: str | None = None, worst: int = 10) -> Path:
        """Write ``report.md`` with the scores, the worst rows, the unpredicted rows and the
        figures (``figures/vs_<condition>.png``, ``figures/residuals.png``, and with
        ``history`` — a :func:`history` table or a list of (label, Comparison) — the score
        history table and ``figures/error_history.png``), plus ``comparison.csv`` and
        ``scores.csv``, in ``directory``, and ``report.html``: the same page with the figures
        embedded, to open in a browser or send alone. Returns the path of ``report.md``."""
        from .plot import write_report

        return write_report(self, Path(directory), history=history, title=title, worst=worst)

    def summary(self) -> str:
        """The scores as text."""
        s = self.scores
        lines = [f"{self.model_name}: χ²/dof = {self.chi2_dof:.3g} (χ² = {self.chi2:.4g}, dof = {self.dof}), NRMSE = {self.nrmse:.3g}"]
        for name, (v, e) in self.fitted.items():
            lines.append(f"  fitted {name} = {v:.4g} ± {e:.2g}")
        w = max(len(o) for o in s["observable"].to_list())
        for r in s.iter_rows(named=True):
            lines.append(f"  {r['observable']:<{w}}  n={r['n']:<4d} χ²/dof={_fmt(r['chi2_dof']):>9}  NRMSE={_fmt(r['nrmse'])}" + (f"  ({r['unpredicted']} unpredicted)" if r["unpredicted"] else ""))
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()


def _fmt(x: Any) -> str:
    if x is None:
        return "–"
    if isinstance(x, float):
        if math.isnan(x):
            return "nan"
        return f"{x:.4g}"
    return str(x)


def _predictions_of(model: Any, meas: pl.DataFrame, revolutions: float, warmup: float, workers: int, progress: bool | None, ensemble: Any = None) -> tuple[pl.DataFrame, str]:
    if isinstance(model, _core.Model):
        d = DEM(model, revolutions, warmup, workers=workers, progress=progress, ensemble=ensemble)
        return d.predict(meas), d.name
    if isinstance(model, Predictor):
        name = getattr(model, "name", None) or type(model).__name__
        return model.predict(meas), str(name)
    raise invalid("model", type(model).__name__, "must be a pmill_rs.Model or an object with a predict(measurements) -> DataFrame method")


def _check_predictions(p: Any, meas: pl.DataFrame, name: str) -> pl.DataFrame:
    if not isinstance(p, pl.DataFrame):
        raise invalid("predictions", type(p).__name__, f"{name}.predict must return a polars DataFrame")
    for c in ("row", "prediction", "prediction_sigma"):
        if c not in p.columns:
            raise invalid("predictions", c, f"{name}.predict must return the column `{c}` (has: {', '.join(p.columns)})")
    cols = ["row", *(c for c in PREDICTION_COLUMNS if c in p.columns)]
    p = p.select(cols)
    for c, dt in PREDICTION_COLUMNS.items():
        if c not in p.columns:
            p = p.with_columns(pl.lit(None, dtype=dt).alias(c))
        else:
            p = p.with_columns(pl.col(c).cast(dt))
    p = p.with_columns(pl.col("row").cast(pl.Int64))
    missing = set(meas["row"].to_list()) - set(p["row"].to_list())
    if missing:
        raise invalid("predictions", sorted(missing)[:10], f"{name}.predict returned no row for these measurement rows")
    if p["row"].n_unique() != p.height:
        raise invalid("predictions", "duplicate rows", f"{name}.predict must return one row per measurement row")
    return p


@accepts_run_options
def compare(
    model: Any,
    measurements: _meas.Source,
    *,
    revolutions: float = 50,
    warmup: float = 5,
    workers: int = 2,
    progress: bool | None = None,
    rate_constant: float | None = None,
    n_fitted: int = 0,
    name: str | None = None,
    predictions: pl.DataFrame | None = None,
    ensemble: int | Ensemble | None = None,
    tracks: pl.DataFrame | None = None,
) -> Comparison:
    """Compare ``model`` with ``measurements`` and return a :class:`Comparison`.

    ``model``: a :class:`pmill_rs.Model` (simulated with :class:`DEM` for ``revolutions``
    recorded vial revolutions after ``warmup``, on ``workers`` threads, ``progress`` bar on
    stderr) or any :class:`Predictor` (e.g. :class:`pmill_rs.kinematic.Kinematic`).
    ``measurements``: a path (CSV, Parquet) or DataFrame, validated by
    :func:`pmill_rs.measurements.load`. ``rate_constant`` (kg/J) fixes k of the kinetic law
    of ``reaction_fraction`` (default: fitted). ``n_fitted``: model parameters already
    fitted to these measurements (lowers the dof). ``predictions``: reuse a predictor's
    output instead of predicting again. ``ensemble``: starts per mill condition (see
    :func:`predict_many`; the diagnosis finds where they are needed with
    :func:`pmill_rs.diagnosis.probe_multistable`). ``tracks``: camera tracks beside the
    table; the speeds they show (:func:`pmill_rs.tracks.observables`: ``arm_speed``,
    ``wall_speed``) join it as rows (read with ``model``'s geometry).
    """
    if tracks is not None:
        from .tracks import with_tracks

        measurements = with_tracks(measurements, tracks, model if isinstance(model, _core.Model) else getattr(model, "model", None))
    if rate_constant is not None and not (isinstance(rate_constant, (int, float)) and math.isfinite(rate_constant) and rate_constant >= 0):
        raise invalid("rate_constant", rate_constant, "must be None (fitted) or finite and >= 0 (kg/J)")
    if isinstance(n_fitted, bool) or not isinstance(n_fitted, int) or n_fitted < 0:
        raise invalid("n_fitted", n_fitted, "must be an integer >= 0")
    meas = _meas.load(measurements, model)
    t0 = time.perf_counter()
    if predictions is None:
        raw, default_name = _predictions_of(model, meas, revolutions, warmup, workers, progress, ensemble)
    else:
        raw = predictions
        default_name = DEM(model).name if isinstance(model, _core.Model) else (getattr(model, "name", None) or type(model).__name__)
    wall = time.perf_counter() - t0
    mname = name or default_name
    p = _check_predictions(raw, meas, mname)
    t = meas.join(p, on="row", how="left", maintain_order="left")

    # The kinetic law: reaction rows whose prediction is left to it.
    fitted: dict[str, tuple[float, float]] = {}
    kin = (
        (pl.col("observable") == "reaction_fraction")
        & (pl.col("prediction").is_null() | pl.col("prediction").is_nan())
        & pl.col("specific_energy").is_not_null()
        & pl.col("specific_energy").is_finite()
    )
    rsub = t.filter(kin)
    if rsub.height:
        f, sig = rsub["value"].to_numpy(), rsub["sigma"].to_numpy()
        e, se = rsub["specific_energy"].to_numpy(), np.nan_to_num(rsub["specific_energy_sigma"].fill_null(0.0).to_numpy(), nan=0.0)
        if rate_constant is None:
            k, sk = fit_rate_constant(f, sig, e, se)
            fitted["rate_constant"] = (k, sk)
        else:
            k = float(rate_constant)
        kp = _exact.exp(-k * e)
        upd = pl.DataFrame({"row": rsub["row"], "_p": kp, "_ps": k * kp * se}, schema={"row": pl.Int64, "_p": pl.Float64, "_ps": pl.Float64})
        t = (
            t.join(upd, on="row", how="left", maintain_order="left")
            .with_columns(
                pl.when(pl.col("_p").is_not_null()).then(pl.col("_p")).otherwise(pl.col("prediction")).alias("prediction"),
                pl.when(pl.col("_p").is_not_null()).then(pl.col("_ps")).otherwise(pl.col("prediction_sigma")).alias("prediction_sigma"),
            )
            .drop("_p", "_ps")
        )
    t = t.with_columns(
        pl.when(pl.col("note").is_null() & (pl.col("prediction").is_null() | pl.col("prediction").is_nan()))
        .then(pl.lit("no prediction"))
        .otherwise(pl.col("note"))
        .alias("note"),
        pl.col("prediction_sigma").fill_nan(None).fill_null(0.0).alias("prediction_sigma"),
    )
    t = t.with_columns(
        (pl.col("value") - pl.col("prediction")).alias("residual"),
        (pl.col("sigma") ** 2 + pl.col("prediction_sigma") ** 2).sqrt().alias("combined_sigma"),
    )
    t = t.with_columns(
        (pl.col("residual") / pl.col("combined_sigma")).alias("z"),
        (pl.col("prediction").is_not_null() & pl.col("prediction").is_finite()).alias("used"),
    )
    base = [c for c in _meas.COLUMNS if c not in ("unit", "value", "sigma")]
    extra = [c for c in meas.columns if c not in _meas.COLUMNS]
    t = t.select(*base, *RESULT_COLUMNS, *extra)
    return Comparison(model_name=mname, table=t, fitted=fitted, n_fitted=n_fitted, predictions=p, wall_time_s=wall)


# ---------------------------------------------------------------------------------------
# Score history ("watch the error fall")
# ---------------------------------------------------------------------------------------


def history(entries: Iterable[tuple[str, Comparison]]) -> pl.DataFrame:
    """A score history across model versions, e.g. ``[("kinematic", c0), ("PMILL", c1),
    ("+ rolling resistance", c2), ("calibrated", c3)]``: one row per version and observable
    (``overall`` included) with ``step`` (0, 1, ...), ``version``, ``model``,
    ``observable``, ``n``, ``dof``, ``chi2``, ``chi2_dof``, ``nrmse``. Plot it with
    :func:`pmill_rs.plot.error_history`."""
    frames = []
    for i, (label, comp) in enumerate(entries):
        if not isinstance(comp, Comparison):
            raise invalid("history", type(comp).__name__, "entries must be (label, Comparison) pairs")
        s = comp.scores.select("observable", "n", "dof", "chi2", "chi2_dof", "nrmse")
        frames.append(s.with_columns(pl.lit(i, dtype=pl.Int64).alias("step"), pl.lit(str(label)).alias("version"), pl.lit(comp.model_name).alias("model")))
    if not frames:
        raise invalid("history", [], "needs at least one (label, Comparison) entry")
    return pl.concat(frames).select("step", "version", "model", "observable", "n", "dof", "chi2", "chi2_dof", "nrmse")
