"""Measurement tables from a model carrying a hidden effect — data to test a diagnosis on.

>>> from pmill_rs import synthetic
>>> meas = synthetic.measurements(hidden={"mill_speed_factor": {"factor": 0.9}},
...                               n_balls=(6, 9, 12), noise=0.03, seed=1)   # doctest: +SKIP

The "truth" is ``model`` (default: the paper's preset) with ``hidden`` applied: a dict
``{effect: {param: value}}`` of catalog effects, or any callable ``Model -> Model`` (e.g.
``lambda m: m.with_expression("saddle", fx="-k*mass*y", fy="-k*mass*x", k=1000.0)`` for an
effect the catalog lacks). Each row's value is the truth's prediction plus Gaussian noise of
standard deviation ``noise`` × |prediction| (a relative measurement error), combined with
the truth run's own simulation uncertainty; ``sigma`` is the standard deviation used (at
least the observable's absolute floor :data:`ABSOLUTE_SIGMA`, e.g. 0.01 for a slip factor).

Real measurements never come from the model that analyses them: the truth runs
``revolutions`` (default 60) recorded revolutions after a warm-up of ``warmup`` (default
3.5) revolutions, so its trajectories differ from the analysing runs (typically 10–30
revolutions after a whole number of warm-up revolutions) by the chaos of the ball motion,
as an independent experiment would. Rows the truth cannot predict (a departure angle of a
charge that never tumbles) are left out.

:func:`trajectory` samples ball positions over time, as high-speed video through a
transparent lid would (5–10 kHz), for :mod:`pmill_rs.trajectory`.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping, Sequence, Union

import numpy as np
import polars as pl

from . import _core
from . import measurements as _meas
from .comparison import predict
from .errors import invalid

__all__ = [
    "measurements",
    "measurement_set",
    "truth",
    "trajectory",
    "MILL_OBSERVABLES",
    "DROP_OBSERVABLES",
    "ABSOLUTE_SIGMA",
]

Hidden = Union[None, Mapping[str, Mapping[str, float]], Callable[[Any], Any]]

#: Mill observables of the default measurement set.
MILL_OBSERVABLES: tuple[str, ...] = (
    "slip_factor",
    "power_total",
    "power_normal",
    "power_tangential",
    "impacts_per_rev",
)
#: Drop-test observables of the default measurement set.
DROP_OBSERVABLES: tuple[str, ...] = ("restitution", "contact_duration", "peak_force")
#: Smallest σ of a row, by observable (absolute, canonical unit).
ABSOLUTE_SIGMA: dict[str, float] = {
    "slip_factor": 0.01,
    "departure_angle": 1.0,
    "impact_histogram": 0.05,
    "reaction_fraction": 0.005,
}

_UNITS = {name: o.unit for name, o in _meas.OBSERVABLES.items()}


def truth(model: Any = None, hidden: Hidden = None) -> Any:
    """``model`` (default: the paper's preset) with the ``hidden`` effect(s) applied."""
    m = _core.Model.paper() if model is None else model
    if hidden is None:
        return m
    if callable(hidden):
        return hidden(m)
    if not isinstance(hidden, Mapping):
        raise invalid(
            "hidden", hidden, "must be None, a dict {effect: {param: value}} or a callable Model -> Model"
        )
    for name, params in hidden.items():
        m = m.with_effect(str(name), **{k: float(v) for k, v in dict(params or {}).items()})
    return m


def measurement_set(
    *,
    n_balls: Sequence[int] = (6, 9, 12),
    mill_observables: Sequence[str] = MILL_OBSERVABLES,
    impact_speeds: Sequence[float] = (0.5, 1.0, 2.0, 4.0),
    surfaces: Sequence[str] = ("wall", "ball"),
    drop_observables: Sequence[str] = DROP_OBSERVABLES,
    rpm: Sequence[float] = (300.0,),
) -> pl.DataFrame:
    """The rows of a measurement set (conditions and units; ``value`` and ``sigma`` are
    placeholders): every mill observable at every (``n_balls``, ``rpm``), every drop-test
    observable at every (``impact_speed``, ``surface``). Validated."""
    rows: list[dict[str, Any]] = []
    for n in n_balls:
        for r in rpm:
            for o in mill_observables:
                rows.append(
                    {
                        "observable": o,
                        "n_balls": int(n),
                        "rpm": float(r),
                        "value": 1.0,
                        "sigma": 1.0,
                        "unit": _UNITS[o],
                    }
                )
    for v in impact_speeds:
        for s in surfaces:
            for o in drop_observables:
                rows.append(
                    {
                        "observable": o,
                        "impact_speed": float(v),
                        "surface": s,
                        "value": 1.0,
                        "sigma": 1.0,
                        "unit": _UNITS[o],
                    }
                )
    if not rows:
        raise invalid("measurement_set", "empty", "give at least one condition and observable")
    return _meas.load(pl.DataFrame(rows))


def measurements(
    model: Any = None,
    hidden: Hidden = None,
    *,
    template: _meas.Source | None = None,
    n_balls: Sequence[int] = (6, 9, 12),
    mill_observables: Sequence[str] = MILL_OBSERVABLES,
    impact_speeds: Sequence[float] = (0.5, 1.0, 2.0, 4.0),
    surfaces: Sequence[str] = ("wall", "ball"),
    drop_observables: Sequence[str] = DROP_OBSERVABLES,
    rpm: Sequence[float] = (300.0,),
    noise: float = 0.03,
    seed: int = 0,
    revolutions: float = 60,
    warmup: float = 3.5,
    workers: int = 2,
    progress: bool | None = None,
) -> pl.DataFrame:
    """A measurement table made by the truth (``model`` with ``hidden``, see the module
    docstring): the rows of ``template`` (any measurement table; its values are ignored)
    or of :func:`measurement_set` with the given conditions, each value the truth's
    prediction with relative Gaussian noise ``noise`` (seeded by ``seed``), ``sigma`` the
    noise's standard deviation combined with the truth run's simulation uncertainty.
    Returns a validated long-form table (``pmill_rs.measurements``), with rows renumbered
    from 0."""
    if not (isinstance(noise, (int, float)) and math.isfinite(noise) and noise >= 0):
        raise invalid("noise", noise, "must be a finite relative error >= 0 (e.g. 0.03 for 3 %)")
    if template is None:
        table = measurement_set(
            n_balls=n_balls,
            mill_observables=mill_observables,
            impact_speeds=impact_speeds,
            surfaces=surfaces,
            drop_observables=drop_observables,
            rpm=rpm,
        )
    else:
        table = _meas.load(template)
    m = truth(model, hidden)
    p = predict(m, table, revolutions, warmup, workers=workers, progress=progress)
    rng = np.random.default_rng(seed)
    out: list[dict[str, Any]] = []
    keep = [c for c in _meas.COLUMNS if c not in ("row", "value", "sigma")]
    for r in p.iter_rows(named=True):
        obs = r["observable"]
        if obs == "reaction_fraction":
            raise invalid(
                "template", obs, "reaction_fraction needs a rate constant: synthetic data do not make it"
            )
        y, sy = r["prediction"], r["prediction_sigma"]
        if y is None or not math.isfinite(y):
            continue
        sy = 0.0 if sy is None or not math.isfinite(sy) else float(sy)
        s_noise = max(noise * abs(y), ABSOLUTE_SIGMA.get(obs, 0.0))
        value = y + s_noise * float(rng.standard_normal())
        if obs in ("slip_factor", "impact_histogram", "impacts_per_rev") and value < 0:
            value = 0.0
        sigma = math.sqrt(s_noise**2 + sy**2)
        if not sigma > 0:
            sigma = max(1e-12, 1e-6 * abs(y))
        rec = {c: r[c] for c in keep}
        rec.update({"value": value, "sigma": sigma})
        out.append(rec)
    df = pl.DataFrame(
        out, schema={c: table.schema[c] for c in keep} | {"value": pl.Float64, "sigma": pl.Float64}
    )
    return _meas.load(df.select([c for c in _meas.COLUMNS if c != "row"]))


def trajectory(
    model: Any = None,
    hidden: Hidden = None,
    *,
    n_balls: int | None = None,
    revolutions: float = 3.0,
    warmup: float = 2.0,
    rate_hz: float = 10_000.0,
    position_noise: float = 0.0,
    seed: int = 0,
    spin: bool = False,
) -> pl.DataFrame:
    """Ball positions over time from the truth (``model`` with ``hidden``; ``n_balls``
    overrides its ball count), sampled at ``rate_hz`` (5–10 kHz: high-speed video) for
    ``revolutions`` vial revolutions after ``warmup``: columns ``time`` (s), ``ball``,
    ``x``, ``y`` (m, vial frame: origin at the vial centre, axes turning with the arm, +x
    away from the mill axis). ``position_noise`` (m) adds Gaussian noise to the positions
    (a camera's tracking error). ``spin``: also a ``spin`` column (rad/s, about +z in the
    same frame; marked balls), noise-free."""
    m = truth(model, hidden)
    if n_balls is not None:
        m = m.replace(n_balls=int(n_balls))
    every = int(round(1.0 / (rate_hz * m.dt)))
    if every < 1:
        raise invalid("rate_hz", rate_hz, f"must be at most 1/dt = {1.0 / m.dt:g} Hz")
    sim = _core.Simulation(m)
    sim.run(sim.steps_for_revolutions(warmup))
    sim.set_trajectory_sampling(every)
    steps = sim.steps_for_revolutions(revolutions)
    frames = []
    done = 0
    while done < steps:
        n = min(200_000, steps - done)
        sim.run(n)
        done += n
        frames.append(pl.DataFrame(sim.drain_trajectory()))
    df = pl.concat(frames).select("time", "ball", "x", "y", *(["spin"] if spin else [])).sort("ball", "time")
    if position_noise > 0:
        rng = np.random.default_rng(seed)
        df = df.with_columns(
            (pl.col("x") + pl.Series(rng.normal(0.0, position_noise, df.height))).alias("x"),
            (pl.col("y") + pl.Series(rng.normal(0.0, position_noise, df.height))).alias("y"),
        )
    return df
