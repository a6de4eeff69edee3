"""Reading camera tracks: checks of the table, its conditions (``n_balls``, ``rpm``), the
(time × ball) grid of one condition, smoothed positions and velocities (local quadratic fits),
and the free flights (samples clear of the wall and of every other ball)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import polars as pl
from numpy.lib.stride_tricks import sliding_window_view

from ..errors import invalid


def _check_tracks(tracks: Any) -> pl.DataFrame:
    if not isinstance(tracks, pl.DataFrame):
        raise invalid(
            "tracks", type(tracks).__name__, "must be a polars DataFrame with columns time, ball, x, y"
        )
    for c in ("time", "ball", "x", "y"):
        if c not in tracks.columns:
            raise invalid("tracks", c, f"the column `{c}` is missing (has: {', '.join(tracks.columns)})")
    if tracks.height == 0:
        raise invalid("tracks", 0, "holds no rows")
    for c in [c for c in ("time", "x", "y", "spin") if c in tracks.columns]:
        v = tracks[c].cast(pl.Float64, strict=False)
        bad = int(v.is_null().sum()) + int((~v.fill_null(0.0).is_finite()).sum())
        if bad:
            raise invalid(
                f"tracks.{c}",
                f"{bad} missing, NaN or infinite values",
                "must be finite numbers in every row (drop the frames a tracker lost)",
            )
    return tracks


def _conditions(tracks: pl.DataFrame) -> list[tuple[dict[str, Any], pl.DataFrame]]:
    keys: list[str] = [c for c in ("n_balls", "rpm") if c in tracks.columns]
    if not keys:
        return [({}, tracks)]
    out = []
    for part in tracks.partition_by(keys, maintain_order=True):
        out.append(({k: part[k][0] for k in keys}, part))
    return out


def _grid(part: pl.DataFrame, what: str) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray], float]:
    """Times, balls and per-column (time × ball) arrays of one condition; checks order,
    duplicates, completeness and even sampling."""
    dup = part.select("time", "ball").is_duplicated()
    if dup.any():
        r = part.filter(dup).row(0, named=True)
        raise invalid(
            f"tracks{what}",
            f"duplicate (time, ball) = ({r['time']}, {r['ball']})",
            "must hold one position per ball per frame",
        )
    for b, g in part.group_by("ball", maintain_order=True):
        t = g["time"].to_numpy()
        if t.size > 1 and not np.all(np.diff(t) > 0):
            k = int(np.argmin(np.diff(t) > 0))
            raise invalid(
                f"tracks{what}",
                f"ball {b[0]}: time {t[k + 1]} after {t[k]}",
                "times must increase within each ball's track (sort by ball, time)",
            )
    part = part.sort("time", "ball")
    times = np.unique(part["time"].to_numpy().astype(float))
    balls = np.unique(part["ball"].to_numpy())
    nt, nb = times.size, balls.size
    if part.height != nt * nb:
        raise invalid(
            f"tracks{what}",
            part.height,
            f"every ball needs a position at every frame ({nt} frames × {nb} balls = {nt * nb} rows)",
        )
    if nt < 3:
        raise invalid(f"tracks{what}", nt, "needs at least 3 frames")
    dts = np.diff(times)
    h = float(np.median(dts))
    if not np.allclose(dts, h, rtol=1e-3, atol=1e-9 * h):
        raise invalid(f"tracks{what}", "time", "frames must be evenly spaced in time")
    cols: dict[str, np.ndarray] = {
        c: part[c].cast(pl.Float64).to_numpy().reshape(nt, nb)
        for c in ("x", "y", "spin")
        if c in part.columns
    }
    return times, balls, cols, h


def _windows(window: Any) -> tuple[float, ...]:
    ws = (
        (window,)
        if isinstance(window, (int, float)) and not isinstance(window, bool)
        else tuple(window)
        if isinstance(window, (tuple, list))
        else None
    )
    if not ws or any(
        isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w) or w <= 0 for w in ws
    ):
        raise invalid("window", window, "must be a duration > 0 (s) or a non-empty tuple of them")
    return tuple(sorted(float(w) for w in ws))


def _gaps(x: np.ndarray, y: np.ndarray, R: float, Rv: float) -> tuple[np.ndarray, np.ndarray]:
    """(time × ball) gap of each centre to the wall-contact circle R_v − R (m, > 0 inside),
    and (time × ball × ball) centre distances (∞ on the diagonal)."""
    wall_gap = (Rv - R) - np.sqrt(x * x + y * y)
    d = np.sqrt((x[:, :, None] - x[:, None, :]) ** 2 + (y[:, :, None] - y[:, None, :]) ** 2)
    idx = np.arange(x.shape[1])
    d[:, idx, idx] = np.inf
    return wall_gap, d


def _free(
    x: np.ndarray, y: np.ndarray, vx: np.ndarray, vy: np.ndarray, R: float, Rv: float, margin: float, h: float
) -> np.ndarray:
    """(time × ball) whether a centre is clear of the wall and of every other ball by
    ``margin`` plus twice the distance it travels in one frame (no contact can hide
    between two frames)."""
    wall_gap, d = _gaps(x, y, R, Rv)
    return np.minimum(wall_gap, d.min(axis=2) - 2.0 * R) > margin + 2.0 * np.sqrt(vx * vx + vy * vy) * h


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of each run of True in a 1-D mask: one free flight each."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def _sg(window: int, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares quadratic filters over ``window`` samples: position and velocity at the centre."""
    m = window // 2
    tau = np.arange(-m, m + 1) * h
    p = np.linalg.pinv(np.column_stack([np.ones_like(tau), tau, tau * tau]))
    return p[0], p[1]


def _smooth(a: np.ndarray, window: int, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Smoothed value and first derivative along axis 0 (edges: the nearest full window)."""
    fp, fv = _sg(window, h)
    w = sliding_window_view(a, window, axis=0)
    p, v = w @ fp, w @ fv
    m = window // 2

    def pad(z: np.ndarray) -> np.ndarray:
        return np.concatenate([np.repeat(z[:1], m, axis=0), z, np.repeat(z[-1:], m, axis=0)], axis=0)

    return pad(p), pad(v)


def _condition_model(model: Any, cond: dict[str, Any]) -> Any:
    m = model
    if "n_balls" in cond and int(cond["n_balls"]) != model.n_balls:
        m = m.replace(n_balls=int(cond["n_balls"]))
    if "rpm" in cond and float(cond["rpm"]) != model.rpm:
        m = m.replace(rpm=float(cond["rpm"]))
    return m
