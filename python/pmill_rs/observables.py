"""Observable definitions of a simulated mill condition: the run record :class:`MillRun`,
the circular mean and the mean departure angle with its uncertainty, and the regimes of an
ensemble of starts (:class:`EnsembleInfo`).

The departure angle's standard error is the larger of the circular standard error of the
mean direction over the departures, sqrt(δ/n) with δ = (1 - ρ₂) / (2 R̄²) (R̄ the mean
resultant length, ρ₂ the mean of cos 2(θ - θ̄)), and the batch-means standard error over
revolutions (when at least 4 revolutions have departures), since departures of one
revolution are correlated.

Depends only on the exact numerics (:mod:`pmill_rs._exact`): the camera tracks
(:mod:`pmill_rs.tracks`) and the predictions (:mod:`pmill_rs.predictions`) both use it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _exact

__all__ = [
    "MillRun",
    "departure_angle",
    "EnsembleInfo",
    "ensemble_info",
    "regimes_of",
    "SUMMARY_OBSERVABLES",
    "KINEMATIC_OBSERVABLES",
]

#: Summary fields that are observables as such (``Simulation.summary()`` keys, SI units).
SUMMARY_OBSERVABLES = (
    "slip_factor",
    "power_normal",
    "power_tangential",
    "power_total",
    "power_input",
    "impacts_per_rev",
)
#: Observables of the mill's motion (camera tracks): the model states them exactly.
KINEMATIC_OBSERVABLES = ("arm_speed", "wall_speed")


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
        se = max(se, math.sqrt(_exact.var(d, ddof=1)) / math.sqrt(revs.size))
    return elevation, math.degrees(se), None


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
        for name in SUMMARY_OBSERVABLES:
            v = np.array([float(sm[name]) for sm in self.summaries])
            out[name] = 0.5 * abs(_exact.mean(v[lab == 0]) - _exact.mean(v[lab == 1]))
        return out

    @property
    def multistable(self) -> bool:
        return len(self.regimes) > 1

    def describe(self) -> str:
        n, rpm, pre, rule = self.key
        where = f"N = {n}, {rpm:g} rpm" + (f", e preset {pre:g}" if pre != 0.5 else "")
        if not self.multistable:
            fs, p_in = _exact.mean(self.slip_factor), _exact.mean(self.power_input)
            return f"{where}: {self.starts} starts, one regime (f_s {fs:.2f}, P_in {p_in:.3g} W)"
        parts = [f"{w:.0%} with f_s {fs:.2f}, P_in {pw:.3g} W" for w, fs, pw in self.regimes]
        return f"{where}: multistable over {self.starts} starts: " + "; ".join(parts)


def regimes_of(
    slip: np.ndarray, power: np.ndarray, impacts: np.ndarray, se: np.ndarray, *, separation: float = 6.0
) -> list[int]:
    """Regime label (0, 1) of each start: split at the widest gap of the standardised
    power and impact rate (first principal direction) when that gap is at least
    ``separation`` pooled standard errors and wider than every spread within the two
    sides; otherwise all 0. ``se``: (starts, 2) standard errors of power and impacts."""
    k = power.size
    if k < 2:
        return [0] * k
    rms = np.array([math.sqrt(_exact.sum_sq(col) / k) for col in np.asarray(se, dtype=float).T.tolist()])
    x = np.column_stack([power, impacts]) / np.maximum(rms, 1e-300)
    if not np.all(np.isfinite(x)):
        return [0] * k
    x = x - np.array([_exact.mean(col) for col in x.T.tolist()])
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
        regimes.append((int(sel.sum()) / sel.size, _exact.mean(slip[sel]), _exact.mean(power[sel])))
    regimes.sort(key=lambda t: -t[1])
    return EnsembleInfo(
        key=key,
        starts=len(runs),
        slip_factor=slip,
        power_input=power,
        impacts_per_rev=imp,
        regimes=regimes,
        summaries=[r.summary for r in runs],
        labels=labels.tolist(),
    )
