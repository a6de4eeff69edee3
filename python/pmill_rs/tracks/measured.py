"""The measurement rows camera tracks add to a measurement table: the arm speed and the wall's
speed per condition (:func:`observables`), appended by :func:`with_tracks`."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import polars as pl

from .. import measurements as _meas
from .grid import _check_tracks, _condition_model, _conditions
from .motion import kinematics
from .regression import TrackRegression, regress
from .weak_form import PSEUDO_TERMS


def observables(
    tracks: pl.DataFrame, model: Any, *, fit: TrackRegression | None = None, **kinematics_kw: Any
) -> pl.DataFrame:
    """Measurement rows read from camera ``tracks`` (one set per condition: ``n_balls``,
    ``rpm``): ``arm_speed`` always, ``wall_speed`` with a ``spin`` column (rad/s, with their
    standard errors as ``sigma``), in the long form :func:`pmill_rs.measurements.load`
    reads. The speeds are read against ``model`` plus the body force :func:`regress` finds
    in the same tracks. ``compare`` and ``diagnose`` take them through their ``tracks`` argument and
    concatenate them to the measurement table, where they pin the speed ratio and the arm
    speed (``diagnose(..., parameters=True)``'s ``speed_ratio`` and ``mill_speed_factor``).
    ``fit``: the regression of these tracks against ``model`` when it was run already."""
    tracks = _check_tracks(tracks)
    # The speeds are read against the model plus whatever body force the tracks show
    # (:func:`kinematics`: a missing force would bias the arm speed) — but not the terms a
    # different arm speed itself makes (PSEUDO_TERMS): a mill turning 8 % slow shows up in
    # the regression as e_x, r and z×u, and adding those back would read the arm speed as
    # nominal and hide the mis-set speed.
    fit = regress(tracks, model) if fit is None else fit
    found = replace(fit, terms={t: v for t, v in fit.terms.items() if t not in PSEUDO_TERMS}).add_to(model)
    rows: list[dict[str, Any]] = []
    for cond, part in _conditions(tracks):
        m = _condition_model(found, cond)
        kin = kinematics(part, m, **kinematics_kw)
        n = int(cond.get("n_balls", m.n_balls))
        rpm = float(cond.get("rpm", m.rpm))
        rows.append(
            {
                "observable": "arm_speed",
                "n_balls": n,
                "rpm": rpm,
                "value": kin.arm_speed[0],
                "sigma": kin.arm_speed[1],
                "unit": "rad/s",
            }
        )
        if kin.wall_speed is not None:
            rows.append(
                {
                    "observable": "wall_speed",
                    "n_balls": n,
                    "rpm": rpm,
                    "value": kin.wall_speed[0],
                    "sigma": kin.wall_speed[1],
                    "unit": "rad/s",
                }
            )
    return pl.DataFrame(
        rows,
        schema={
            "observable": pl.Utf8,
            "n_balls": pl.Int64,
            "rpm": pl.Float64,
            "value": pl.Float64,
            "sigma": pl.Float64,
            "unit": pl.Utf8,
        },
    )


def with_tracks(
    measurements: Any, tracks: pl.DataFrame | None, model: Any, *, fit: TrackRegression | None = None
) -> Any:
    """``measurements`` (a path or DataFrame) with the rows of :func:`observables` of
    ``tracks`` appended (``measurements`` itself when ``tracks`` is None); ``fit`` as there."""
    if tracks is None:
        return measurements
    base = _meas.load(measurements).drop("row")
    extra = observables(tracks, model, fit=fit)
    return pl.concat(
        [
            base,
            extra.with_columns(
                [pl.lit(None, dtype=base.schema[c]).alias(c) for c in base.columns if c not in extra.columns]
            ).select(base.columns),
        ],
        how="vertical_relaxed",
    )
