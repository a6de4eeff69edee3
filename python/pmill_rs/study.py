"""The paper's numerical study as a feature: filling-fraction sweeps and the claims report.

``sweep()`` reruns the paper's trials (N = 3..16 balls, n_v = N/19, e = 0.5 and 0.3,
5 warm-up + 500 counted vial revolutions at 300 rpm) in parallel over the machine's cores
and returns one Polars table with a simulation uncertainty (standard error from batch
means over revolutions) for every figure, plus the 41×41 maps, 1 mJ histograms and
departure records of every condition.

``claims()`` checks MODEL.md's claims C1–C10 against a sweep table with rules written
here, in code, and ``write_report()`` writes the table, the figures and ``claims.md``.

Angles: ``shoulder_angle`` and ``toe_angle`` are elevations up the wall, in degrees: the
angle at the vial centre between the point and the bottom of the charge (+x, the
direction of the centrifugal field, away from the mill axis), from 0° (bottom) to 180°
(top, towards the mill axis), on either side. The shoulder is the circular mean of
departure points; the toe is the circular mean of ball-wall impact points weighted by
their normal energy.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Iterable, Sequence

import numpy as np
import polars as pl

from . import _core
from ._runner import accepts_run_options, advance, cache_name, run_pool
from .errors import invalid

#: The paper's normal dashpot coefficient Ĉn (N s m^-3) by coefficient of restitution.
#: Ĉn (N s m^-3) of the paper's restitution presets, from the core.
PAPER_DAMPING = {e: _core.paper_damping(e) for e in (0.5, 0.3)}
#: The experiment's optimum (Fig 1): the CuO/Ni reaction is fastest at this filling.
REACTION_OPTIMUM_NV = 0.42


@dataclass
class ConditionResult:
    """Everything kept for one condition of a sweep."""

    row: dict[str, Any]
    maps: dict[str, Any]
    histograms: dict[str, Any]
    departures: pl.DataFrame
    trajectory: pl.DataFrame | None = None


@dataclass
class Sweep:
    """The result of :func:`sweep`.

    ``table`` has one row per condition (see :data:`TABLE_COLUMNS`); ``maps``,
    ``histograms``, ``departures`` and ``trajectories`` are keyed by
    ``(n_balls, restitution, frame)``.
    """

    table: pl.DataFrame
    maps: dict[tuple[int, float, str], dict[str, Any]] = field(default_factory=dict)
    histograms: dict[tuple[int, float, str], dict[str, Any]] = field(default_factory=dict)
    departures: dict[tuple[int, float, str], pl.DataFrame] = field(default_factory=dict)
    trajectories: dict[tuple[int, float, str], pl.DataFrame] = field(default_factory=dict)
    wall_time_s: float = 0.0

    def condition(self, n_balls: int, restitution: float = 0.5, frame: str = "rotating") -> dict[str, Any]:
        """The table row of one condition, as a dict."""
        rows = self.table.filter(
            (pl.col("n_balls") == n_balls)
            & (pl.col("restitution") == restitution)
            & (pl.col("frame") == frame)
        )
        if rows.height == 0:
            raise KeyError(
                f"no condition n_balls={n_balls}, restitution={restitution}, frame={frame!r} in this sweep"
            )
        return rows.row(0, named=True)


def _elevation_deg(angles: np.ndarray, weights: np.ndarray | None) -> float:
    """Elevation up the wall (degrees, 0 at the bottom +x, 180 at the top) of the circular
    mean of ``angles`` (rad, from +x)."""
    if angles.size == 0:
        return float("nan")
    w = np.ones_like(angles) if weights is None else weights
    if not np.any(w > 0):
        return float("nan")
    c = float(np.sum(w * np.cos(angles)))
    s = float(np.sum(w * np.sin(angles)))
    return abs(math.degrees(math.atan2(s, c)))


def _batch_stderr(values: np.ndarray) -> float:
    """Standard error of the mean from up to 20 batch means of consecutive revolutions (the
    core's own estimate, as in its summaries)."""
    return float(_core.batch_estimate(np.asarray(values, dtype=float).tolist())[1])


def _run_condition(
    model: Any,
    revolutions: float,
    warmup: float,
    counter: list[int],
    lock: threading.Lock,
    trajectory_every: int,
    stop: threading.Event,
) -> ConditionResult:
    t0 = time.perf_counter()
    sim = _core.Simulation(model, record_events=False)
    parts: list[pl.DataFrame] = []

    def drain() -> None:
        # Events leave the engine in bounded batches, chunk by chunk.
        if sim.pending_events() > 0:
            parts.append(pl.DataFrame(sim.drain_events()))

    advance(sim, sim.steps_for_revolutions(warmup), counter=counter, lock=lock, stop=stop)
    sim.reset_observers()
    sim.set_record_events(True)
    if trajectory_every > 0:
        sim.set_trajectory_sampling(trajectory_every)
    advance(
        sim, sim.steps_for_revolutions(revolutions), counter=counter, lock=lock, stop=stop, after_chunk=drain
    )
    events = pl.concat(parts) if parts else pl.DataFrame(sim.drain_events())
    s = sim.summary()
    deps = pl.DataFrame(sim.departures())
    e_n = events["e_normal"].to_numpy()
    e_t = events["e_tangential"].to_numpy()
    e_tot = e_n + e_t + (events["e_rolling"] + events["e_cohesion"] + events["e_other"]).to_numpy()
    wall = events.filter(pl.col("kind") == "ball-wall")
    toe = _elevation_deg(
        np.arctan2(wall["impact_y"].to_numpy(), wall["impact_x"].to_numpy()), wall["e_normal"].to_numpy()
    )
    shoulder = _elevation_deg(deps["angle"].to_numpy(), None)

    # The paper's bookkeeping: PMILL wrote each contact's energy to file when the contact
    # ended, so a contact that never ends (a stably rolling charge) never shows up. These
    # columns book the events that ended within the counted revolutions, by revolution.
    period = s["period"]
    t_start = sim.time - s["revolutions"] * period
    ends = (events["start_time"] + events["duration"]).to_numpy()
    rev_index = np.floor((ends - t_start) / period).astype(int)
    n_rev = int(s["revolutions"])
    keep = (rev_index >= 0) & (rev_index < n_rev)

    def per_rev(values: np.ndarray) -> tuple[float, float]:
        if n_rev == 0:
            return float("nan"), float("nan")
        sums = np.bincount(rev_index[keep], weights=values[keep], minlength=n_rev)[:n_rev]
        return float(sums.mean()), _batch_stderr(sums)

    def pct(a: np.ndarray, q: float) -> float:
        return float(np.percentile(a, q)) if a.size else float("nan")

    row: dict[str, Any] = {
        "n_balls": model.n_balls,
        "filling_fraction": model.filling_fraction,
        "restitution": None,
        "normal_damping": model.normal_damping,
        "frame": model.frame,
        "rpm": model.rpm,
        "dt": model.dt,
        "revolutions": s["revolutions"],
        "period": s["period"],
        "warmup": warmup,
        "departure_rearm_angle": model.departure_rearm_angle,
    }
    for key in (
        "slip_factor",
        "energy_normal",
        "energy_tangential",
        "energy_total",
        "power_normal",
        "power_tangential",
        "power_total",
        "power_input",
        "impacts_per_rev",
    ):
        row[key] = s[key]
        row[f"{key}_stderr"] = s[f"{key}_stderr"]
    for key, values in (
        ("energy_normal_events", e_n),
        ("energy_tangential_events", e_t),
        ("energy_total_events", e_tot),
    ):
        row[key], row[f"{key}_stderr"] = per_rev(values)
    row["departures"] = s["departures"]
    row["impacts"] = int(events.height)
    row["impact_energy_mean"] = float(e_tot.mean()) if e_tot.size else float("nan")
    row["impact_energy_p50"] = pct(e_tot, 50)
    row["impact_energy_p90"] = pct(e_tot, 90)
    row["impact_energy_p99"] = pct(e_tot, 99)
    row["normal_energy_mean"] = float(e_n.mean()) if e_n.size else float("nan")
    row["normal_energy_p99"] = pct(e_n, 99)
    row["normal_energy_max"] = float(e_n.max()) if e_n.size else float("nan")
    row["tangential_energy_mean"] = float(e_t.mean()) if e_t.size else float("nan")
    row["shoulder_angle"] = shoulder
    row["toe_angle"] = toe
    row["wall_time_s"] = time.perf_counter() - t0
    traj = None
    if trajectory_every > 0:
        traj = pl.DataFrame(sim.drain_trajectory())
    return ConditionResult(
        row=row, maps=sim.maps(), histograms=sim.histograms(), departures=deps, trajectory=traj
    )


@accepts_run_options
def sweep(
    model: Any = None,
    n_balls: Iterable[int] = range(3, 17),
    restitution: Sequence[float] = (0.5, 0.3),
    revolutions: float = 500,
    warmup: float = 5,
    *,
    frames: Sequence[str] = ("rotating",),
    workers: int = 2,
    progress: bool | None = None,
    trajectory_every: int = 0,
) -> Sweep:
    """Run the paper's trials: every ``n_balls`` × ``restitution`` × ``frames`` condition.

    ``model`` is the base model (default: the paper's P5 preset); each condition replaces
    its ball count and its normal dashpot Ĉn by the paper's value for that restitution
    (0.5 → 700e6, 0.3 → 1800e6 N s m^-3). ``revolutions`` are the counted vial revolutions
    after ``warmup`` discarded ones (the paper: 500 after 5). Conditions run in parallel on
    ``workers`` threads (the engine releases the GIL). ``trajectory_every`` > 0 also keeps
    the vial-frame trajectory sampled every that many steps.
    """
    base = model if model is not None else _core.Model.paper()
    ns = list(n_balls)
    es = list(restitution)
    for e in es:
        if e not in PAPER_DAMPING:
            raise invalid("restitution", e, "the paper's presets are 0.5 and 0.3")
    for n in ns:
        if not isinstance(n, int) or n < 1 or n > base.max_balls:
            raise invalid("n_balls", n, f"must be integers between 1 and N_b,max = {base.max_balls}")
    if not (isinstance(revolutions, (int, float)) and math.isfinite(revolutions) and revolutions > 0):
        raise invalid("revolutions", revolutions, "must be finite and > 0")
    if not (isinstance(warmup, (int, float)) and math.isfinite(warmup) and warmup >= 0):
        raise invalid("warmup", warmup, "must be finite and >= 0")
    if not isinstance(workers, int) or workers < 1:
        raise invalid("workers", workers, "must be an integer >= 1")
    conditions = []
    for frame in frames:
        for e in es:
            for n in ns:
                conditions.append(
                    (n, e, frame, base.replace(n_balls=n, normal_damping=PAPER_DAMPING[e], frame=frame))
                )
    # Longest runs first, so the two workers finish together.
    conditions.sort(key=lambda c: -c[0])
    per_rev = base.revolution_period / base.dt
    total = int(sum((revolutions + warmup) * per_rev for _ in conditions))
    t0 = time.perf_counter()
    jobs = {
        (n, e, f): (
            lambda sh, m=m: _run_condition(
                m, revolutions, warmup, sh.counter, sh.lock, trajectory_every, sh.stop
            )
        )
        for n, e, f, m in conditions
    }
    names = {
        (n, e, f): cache_name(
            "condition",
            m,
            revolutions=float(revolutions),
            warmup=float(warmup),
            trajectory_every=int(trajectory_every),
        )
        for n, e, f, m in conditions
    }
    results = run_pool(
        jobs,
        workers=workers,
        total_steps=total,
        steps_per_rev=per_rev * max(len(conditions), 1),
        progress=progress,
        poll=0.05,
        names=names,
    )
    for key, res in results.items():
        res.row["restitution"] = key[1]
    keys = sorted(results, key=lambda k: (k[2], -k[1], k[0]))
    table = pl.DataFrame([results[k].row for k in keys])
    out = Sweep(table=table, wall_time_s=time.perf_counter() - t0)
    for k in keys:
        out.maps[k] = results[k].maps
        out.histograms[k] = results[k].histograms
        out.departures[k] = results[k].departures
        if results[k].trajectory is not None:
            out.trajectories[k] = results[k].trajectory
    return out


# ----------------------------------------------------------------------------------------
# Claims C1–C10
# ----------------------------------------------------------------------------------------

REPRODUCED = "reproduced"
PARTLY = "partly"
NOT_REPRODUCED = "not reproduced"
NOT_TESTED = "not tested"


@dataclass
class Claim:
    """One claim's check: the paper's statement, what this run shows, the verdict."""

    id: str
    statement: str
    paper: str
    found: str
    verdict: str
    rule: str


def _series(
    table: pl.DataFrame, restitution: float, column: str, frame: str = "rotating"
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = table.filter((pl.col("restitution") == restitution) & (pl.col("frame") == frame)).sort("n_balls")
    err_col = f"{column}_stderr"
    err = t[err_col].to_numpy() if err_col in t.columns else np.zeros(t.height)
    return t["filling_fraction"].to_numpy(), t[column].to_numpy(), np.nan_to_num(err, nan=0.0)


def peak_location(
    nv: np.ndarray, y: np.ndarray, err: np.ndarray, draws: int = 2000, seed: int = 1
) -> tuple[float, float]:
    """Filling of the maximum of ``y`` and its uncertainty: the standard deviation of the
    argmax over resamples of ``y`` within its standard errors (a parametric bootstrap)."""
    if nv.size == 0:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    samples = y[None, :] + rng.standard_normal((draws, y.size)) * err[None, :]
    at = nv[np.argmax(samples, axis=1)]
    return float(nv[int(np.argmax(y))]), float(np.std(at))


def _tumbling(table: pl.DataFrame, restitution: float = 0.5, threshold: float = 0.9) -> pl.DataFrame:
    t = table.filter((pl.col("restitution") == restitution) & (pl.col("frame") == "rotating")).sort("n_balls")
    return t.filter(pl.col("slip_factor") < threshold)


def _spearman(a: np.ndarray, b: np.ndarray) -> float:
    if a.size < 3:
        return float("nan")
    ra = np.argsort(np.argsort(a)).astype(float)
    rb = np.argsort(np.argsort(b)).astype(float)
    return float(np.corrcoef(ra, rb)[0, 1])


def _peak_claim(
    cid: str, statement: str, table: pl.DataFrame, column: str, paper_nv: float, label: str
) -> Claim:
    if column not in table.columns:
        return Claim(
            cid,
            statement,
            f"{label} peaks at n_v = {paper_nv:.2f}",
            f"no column {column}",
            NOT_TESTED,
            "needs the column",
        )
    nv, y, err = _series(table, 0.5, column)
    if nv.size < 3:
        return Claim(
            cid,
            statement,
            f"{label} peaks at n_v = {paper_nv:.2f}",
            "fewer than 3 fillings",
            NOT_TESTED,
            "needs ≥ 3 fillings at e = 0.5",
        )
    at, sd = peak_location(nv, y, err)
    step = 1.0 / 19.0
    tol = max(1.5 * step, 2.0 * sd)
    off = abs(at - paper_nv)
    verdict = REPRODUCED if off <= tol else PARTLY if off <= 3.5 * step + 2.0 * sd else NOT_REPRODUCED
    return Claim(
        cid,
        statement,
        f"{label} peaks at n_v = {paper_nv:.2f}",
        f"peaks at n_v = {at:.2f} ± {sd:.2f} (max {y.max():.4g} J/rev)",
        verdict,
        "reproduced if |peak − paper| ≤ max(1.5/19, 2σ); partly if ≤ 3.5/19 + 2σ (σ: bootstrap of the "
        "argmax)",
    )


def claims(table: pl.DataFrame, booking: str = "step") -> list[Claim]:
    """Check MODEL.md's claims C1–C10 against a sweep table. The verdict rules are in the
    code and in each claim's ``rule``; nothing is decided by hand.

    ``booking`` chooses the energies of C4–C8: ``"step"`` (dissipation booked as it
    happens, every contact) or ``"events"`` (the paper's way: each contact's energy when it
    ends, so contacts that never end — stable rolling — are missing)."""
    if booking not in ("step", "events"):
        raise invalid("booking", booking, "must be 'step' or 'events'")
    if booking == "events":
        table = table.with_columns(
            [
                pl.col(f"energy_{k}_events{sfx}").alias(f"energy_{k}{sfx}")
                for k in ("normal", "tangential", "total")
                for sfx in ("", "_stderr")
            ]
        )
    t5 = table.filter((pl.col("restitution") == 0.5) & (pl.col("frame") == "rotating")).sort("n_balls")
    fs = dict(zip(t5["n_balls"].to_list(), t5["slip_factor"].to_list()))
    return [
        *_rolling_claims(table, fs),
        *_energy_claims(table),
        _damping_claim(table, t5),
        *_impact_claims(table),
    ]


def _rolling_claims(table: pl.DataFrame, fs: dict[int, float]) -> list[Claim]:
    """C1–C3: rolling at low filling, tumbling above, the slip factor's fall with the filling
    (``fs``: the slip factor per ball count at e = 0.5, rotating frame)."""
    out: list[Claim] = []
    # C1: rolling without tumbling at 3 and 4 balls.
    low = [n for n in (3, 4) if n in fs]
    if low:
        ok = [fs[n] >= 0.95 for n in low]
        verdict = REPRODUCED if all(ok) else PARTLY if any(ok) else NOT_REPRODUCED
        found = ", ".join(f"f_s({n}) = {fs[n]:.3f}" for n in low)
    else:
        verdict, found = NOT_TESTED, "3 and 4 balls not run"
    out.append(
        Claim(
            "C1",
            "3 and 4 balls roll at the bottom of the charge, no tumbling",
            "f_s ≈ 1 at n_v = 0.16, 0.21",
            found,
            verdict,
            "reproduced if f_s ≥ 0.95 for both; partly if for one",
        )
    )

    # C2: continuous tumbling above n_v = 0.21.
    high = [n for n in fs if n >= 5]
    if high:
        tumbling = [n for n in high if fs[n] < 0.9]
        frac = len(tumbling) / len(high)
        verdict = REPRODUCED if frac == 1.0 else PARTLY if frac >= 0.75 else NOT_REPRODUCED
        found = (
            f"{len(tumbling)} of {len(high)} fillings with n_v > 0.21 tumble (f_s < 0.9); f_s range "
            f"{min(fs[n] for n in high):.3f}–{max(fs[n] for n in high):.3f}"
        )
    else:
        verdict, found = NOT_TESTED, "no filling above 4 balls"
    out.append(
        Claim(
            "C2",
            "n_v > 0.21: continuous tumbling",
            "tumbling at every filling above 4 balls",
            found,
            verdict,
            "reproduced if every N ≥ 5 has f_s < 0.9; partly if ≥ 75 %",
        )
    )

    # C3: f_s linear in n_v over the tumbling range.
    tt = _tumbling(table)
    if tt.height >= 3:
        x = tt["filling_fraction"].to_numpy()
        y = tt["slip_factor"].to_numpy()
        slope, icpt = np.polyfit(x, y, 1)
        r2 = 1.0 - np.sum((y - (slope * x + icpt)) ** 2) / max(np.sum((y - y.mean()) ** 2), 1e-300)
        verdict = (
            REPRODUCED if slope < 0 and r2 >= 0.9 else PARTLY if slope < 0 and r2 >= 0.6 else NOT_REPRODUCED
        )
        found = f"f_s = {icpt:.2f} {slope:+.2f}·n_v over n_v {x.min():.2f}–{x.max():.2f}, R² = {r2:.3f}"
    else:
        verdict, found = NOT_TESTED, "fewer than 3 tumbling fillings"
    out.append(
        Claim(
            "C3",
            "f_s falls linearly with n_v over the tumbling range",
            "linear decrease",
            found,
            verdict,
            "linear fit over fillings with f_s < 0.9: reproduced if slope < 0 and R² ≥ 0.9; partly if R² ≥ "
            "0.6",
        )
    )

    return out


def _energy_claims(table: pl.DataFrame) -> list[Claim]:
    """C4–C7: the peaks of the normal, tangential and total energies per revolution and the
    crossover of tangential and normal energy."""
    out: list[Claim] = []
    out.append(
        _peak_claim(
            "C4", "normal energy rises with n_v to a maximum", table, "energy_normal", 0.63, "normal energy"
        )
    )
    c5 = _peak_claim(
        "C5",
        "tangential energy peaks, then tapers off",
        table,
        "energy_tangential",
        0.37,
        "tangential energy",
    )
    nv, y, _ = _series(table, 0.5, "energy_tangential")
    if nv.size >= 3 and c5.verdict == REPRODUCED and not (y[-1] < 0.8 * y.max()):
        c5.verdict = PARTLY
        c5.found += "; no taper at the highest filling"
    c5.rule += "; and the last filling is < 80 % of the peak (taper), else at most partly"
    out.append(c5)
    out.append(
        _peak_claim(
            "C6",
            "total energy is greatest at an intermediate filling",
            table,
            "energy_total",
            0.58,
            "total energy",
        )
    )

    # C7: tangential dominates up to ~0.5, normal above.
    nv, en, _ = _series(table, 0.5, "energy_normal")
    _, et, _ = _series(table, 0.5, "energy_tangential")
    if nv.size >= 3:
        tumb = _tumbling(table)["filling_fraction"].to_list()
        mask = np.isin(nv, tumb) if tumb else np.ones_like(nv, dtype=bool)
        x, d = nv[mask], (et - en)[mask]
        cross = float("nan")
        for k in range(len(x) - 1):
            if d[k] > 0 >= d[k + 1]:
                cross = float(x[k] + (x[k + 1] - x[k]) * d[k] / (d[k] - d[k + 1]))
                break
        below = np.mean(d[x < 0.5] > 0) if np.any(x < 0.5) else float("nan")
        above = np.mean(d[x > 0.55] < 0) if np.any(x > 0.55) else float("nan")
        if math.isnan(cross):
            verdict = NOT_REPRODUCED
            found = "tangential − normal never changes sign from + to − over the tumbling range"
        else:
            off = abs(cross - 0.5)
            verdict = REPRODUCED if off <= 0.08 else PARTLY if off <= 0.16 else NOT_REPRODUCED
            found = (
                f"crossover at n_v = {cross:.2f}; tangential > normal at {below:.0%} of tumbling fillings "
                f"below 0.5, normal > tangential at {above:.0%} above 0.55"
            )
    else:
        verdict, found = NOT_TESTED, "fewer than 3 fillings"
    out.append(
        Claim(
            "C7",
            "tangential energy dominates up to n_v ≈ 0.5, normal energy above",
            "crossover at n_v ≈ 0.5",
            found,
            verdict,
            "interpolated crossover of (tangential − normal) over tumbling fillings: reproduced within "
            "±0.08 of 0.5, partly within ±0.16",
        )
    )

    return out


def _damping_claim(table: pl.DataFrame, t5: pl.DataFrame) -> Claim:
    """C8: what a higher damping (e = 0.3 against ``t5``, the e = 0.5 rotating-frame runs)
    does to slip, energies and the total energy's peak."""
    # C8: higher damping (e = 0.3): lower slip, more normal, less tangential, total peak left.
    t3 = table.filter((pl.col("restitution") == 0.3) & (pl.col("frame") == "rotating")).sort("n_balls")
    common = sorted(set(t3["n_balls"].to_list()) & set(t5["n_balls"].to_list()))
    if common:
        a = t5.filter(pl.col("n_balls").is_in(common)).sort("n_balls")
        b = t3.filter(pl.col("n_balls").is_in(common)).sort("n_balls")
        d_slip = float(np.mean(b["slip_factor"].to_numpy() - a["slip_factor"].to_numpy()))
        d_norm = float(np.mean(b["energy_normal"].to_numpy() - a["energy_normal"].to_numpy()))
        d_tan = float(np.mean(b["energy_tangential"].to_numpy() - a["energy_tangential"].to_numpy()))
        parts = [d_slip < 0, d_norm > 0, d_tan < 0]
        found = (
            f"over N = {common}: mean Δf_s = {d_slip:+.3f}, Δnormal = {d_norm:+.4f} J/rev, Δtangential = "
            f"{d_tan:+.4f} J/rev"
        )
        if len(common) >= 3:
            p5, _ = peak_location(
                *_series(table.filter(pl.col("n_balls").is_in(common)), 0.5, "energy_total")
            )
            p3, _ = peak_location(
                *_series(table.filter(pl.col("n_balls").is_in(common)), 0.3, "energy_total")
            )
            parts.append(p3 <= p5)
            found += (
                f"; total peak n_v {p5:.2f} → {p3:.2f} "
                f"({'left' if p3 < p5 else 'unmoved at this resolution' if p3 == p5 else 'right'})"
            )
        score = sum(parts)
        verdict = REPRODUCED if score == len(parts) else PARTLY if score >= len(parts) / 2 else NOT_REPRODUCED
    else:
        verdict, found = NOT_TESTED, "no e = 0.3 runs"
    return Claim(
        "C8",
        "e = 0.3: lower slip, more normal and less tangential energy, total peak shifts left",
        "all four shifts",
        found,
        verdict,
        "each sub-claim as a sign of the mean difference over common fillings, and the total peak not to "
        "the right: reproduced if all hold, partly if at least half",
    )


def _impact_claims(table: pl.DataFrame) -> list[Claim]:
    """C9–C10: impact energies and counts along the filling; shoulder and toe against the
    slip factor, over the tumbling fillings."""
    out: list[Claim] = []
    # C9: few high-energy impacts at low filling → many low-energy ones at high filling.
    tt = _tumbling(table)
    if tt.height >= 3:
        x = tt["filling_fraction"].to_numpy()
        rho_mean = _spearman(x, tt["normal_energy_mean"].to_numpy())
        rho_count = _spearman(x, tt["impacts_per_rev"].to_numpy())
        top = tt["normal_energy_p99"].to_numpy()
        top_at = float(x[int(np.argmax(top))])
        lowest = float(x.min())
        parts = [rho_mean <= -0.5, rho_count >= 0.5, top_at <= lowest + 1.5 / 19]
        found = (
            f"Spearman ρ(n_v, mean normal energy per impact) = {rho_mean:+.2f}, ρ(n_v, impacts/rev) = "
            f"{rho_count:+.2f}; highest 99th-percentile normal impact energy at n_v = {top_at:.2f} (lowest "
            f"tumbling filling {lowest:.2f})"
        )
        score = sum(parts)
        verdict = REPRODUCED if score == 3 else PARTLY if score >= 2 else NOT_REPRODUCED
    else:
        verdict, found = NOT_TESTED, "fewer than 3 tumbling fillings"
    out.append(
        Claim(
            "C9",
            "impacts shift from few high-energy to many low-energy ones as n_v grows; the highest "
            "normal-energy impacts at the lowest tumbling filling",
            "trend and location",
            found,
            verdict,
            "three sub-claims (ρ_mean ≤ −0.5, ρ_count ≥ 0.5, top impacts within 1.5/19 of the lowest "
            "tumbling filling): reproduced if all, partly if two",
        )
    )

    # C10: shoulder and toe move up the wall as f_s decreases.
    if tt.height >= 3:
        f = tt["slip_factor"].to_numpy()
        rho_sh = _spearman(f, tt["shoulder_angle"].to_numpy())
        rho_toe = _spearman(f, tt["toe_angle"].to_numpy())
        parts = [rho_sh <= -0.5, rho_toe <= -0.5]
        found = (
            f"Spearman ρ(f_s, shoulder angle) = {rho_sh:+.2f}, ρ(f_s, toe angle) = {rho_toe:+.2f}; shoulder "
            f"{tt['shoulder_angle'].min():.0f}°–{tt['shoulder_angle'].max():.0f}°, toe "
            f"{tt['toe_angle'].min():.0f}°–{tt['toe_angle'].max():.0f}° up the wall"
        )
        verdict = REPRODUCED if all(parts) else PARTLY if any(parts) else NOT_REPRODUCED
    else:
        verdict, found = NOT_TESTED, "fewer than 3 tumbling fillings"
    out.append(
        Claim(
            "C10",
            "the shoulder and toe of the charge move up the wall as f_s decreases",
            "both rise",
            found,
            verdict,
            "Spearman ρ between f_s and each angle over tumbling fillings: reproduced if both ≤ −0.5, "
            "partly if one",
        )
    )
    return out


def frame_agreement(
    table: pl.DataFrame,
    columns: Sequence[str] = ("slip_factor", "power_total", "power_input", "impacts_per_rev"),
) -> pl.DataFrame:
    """Rotating-frame vs lab-frame runs of the same conditions: the difference of each
    figure and its z-score (difference / combined standard error)."""
    rot = table.filter(pl.col("frame") == "rotating")
    lab = table.filter(pl.col("frame") == "lab")
    rows = []
    for r in lab.iter_rows(named=True):
        match = rot.filter((pl.col("n_balls") == r["n_balls"]) & (pl.col("restitution") == r["restitution"]))
        if match.height == 0:
            continue
        q = match.row(0, named=True)
        for c in columns:
            se = math.hypot(q[f"{c}_stderr"] or 0.0, r[f"{c}_stderr"] or 0.0)
            diff = r[c] - q[c]
            rows.append(
                {
                    "n_balls": r["n_balls"],
                    "restitution": r["restitution"],
                    "figure": c,
                    "rotating": q[c],
                    "lab": r[c],
                    "difference": diff,
                    "combined_stderr": se,
                    "z": diff / se if se > 0 else (0.0 if diff == 0 else float("inf")),
                }
            )
    return pl.DataFrame(rows)
