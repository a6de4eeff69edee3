"""Results of the diagnosis: each candidate's screening and fit (:class:`CandidateResult`),
the claims (:class:`Claim`), the joint refit and the :class:`Diagnosis` itself. The text
and files of the report are :mod:`pmill_rs.diagnosis.report`'s."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl

from .. import _exact
from .. import discrepancy as _disc
from ..comparison import Comparison, EnsembleInfo, history
from ..options import RunOptions
from ..params import set_params
from . import report as _report
from .candidates import Spec
from .scoring import _Score
from .settings import DiagnoseSettings

__all__ = ["Claim", "CandidateResult", "Diagnosis"]


@dataclass(frozen=True)
class Claim:
    """One claimed missing effect or mis-set parameter (SI units)."""

    effect: str
    path: str
    """The parameter's path (``effect.param``)."""
    value: float
    error: float
    """Standard error (from the score's curvature through the chaotic jitter)."""
    kind: str = "effect"
    """``"effect"`` (physics missing: add it) or ``"parameter"`` (mis-set: calibrate it)."""


@dataclass(eq=False)
class CandidateResult:
    """One candidate effect: its screening and (if refined) its full fit."""

    effect: str
    path: str
    spec: Spec
    # screening
    signature: np.ndarray = field(repr=False)
    """∂prediction/∂θ per scored row (row unit per parameter unit; for Hertz the switch)."""
    linear_value: float
    linear_error: float
    linear_delta_chi2: float
    probe: float = math.nan
    """The parameter value of the probe the screening read (the spec's probe, or its second
    probe when that secant fits better: :func:`pmill_rs.diagnosis.screening.second_probe`)."""
    # refinement
    refined: bool = False
    value: float = math.nan
    error: float = math.nan
    chi2: float = math.nan
    dof: int = 0
    n_lost: int = 0
    comparison: Comparison | None = field(default=None, repr=False)
    table: pl.DataFrame | None = field(default=None, repr=False)
    fit_points: list[tuple[float, float]] = field(default_factory=list, repr=False)
    error_points: list[tuple[float, float]] = field(default_factory=list, repr=False)
    """With the regime mixture on, (parameter value, score) the value's error is read from: the
    inliers' score at each evaluation (:func:`~pmill_rs.diagnosis.scoring.inlier_scores`).
    Empty otherwise: :attr:`fit_points` gives the error."""
    fit_comparisons: list[tuple[float, Comparison]] = field(default_factory=list, repr=False)
    """(parameter value, comparison) of every evaluation in :attr:`fit_points`: the robustness
    stage re-scores them with one condition's rows left out (the jackknife of the value)."""
    note: str = ""
    parabola_error: bool = False
    """The fit is the vertex of a parabola the score follows round it (its error the
    parabola's curvature), not the best of scattered evaluations (see
    :attr:`selection_gain`)."""
    base_chi2: float = math.nan
    n: int = 0
    score: float = math.nan
    """The discrepancy score S at the fit (:mod:`pmill_rs.discrepancy`; NaN with fixed floors)."""
    base_score: float = math.nan
    discrepancy: _disc.Fit | None = field(default=None, repr=False)
    """The discrepancy fitted with the candidate in (None with fixed floors)."""
    linear_delta_score: float = math.nan
    """The screening's Δχ² at the discrepancy fitted to the model it was screened on (the
    first-order score gain of a set never refined; with ``select=True``
    ``linear_delta_chi2`` weighs by the prior-centre discrepancy instead)."""
    robustness: Any = field(default=None, repr=False)
    """The robustness stage's record (:class:`pmill_rs.diagnosis.robustness.Robustness`:
    the score's jitter near the null, the bar, the value's distance from the null, the gain
    without each condition), or None when the candidate was not tested."""
    alternatives: list[str] = field(default_factory=list)
    """Candidates the data do not tell apart from this one ("A or B"), best first."""

    @property
    def chi2_dof(self) -> float:
        return self.chi2 / self.dof if self.dof > 0 else math.nan

    @property
    def delta_chi2(self) -> float:
        """The evidence gain before the parameter penalty: S_baseline − S_fit with the
        estimated discrepancy (−2 ln of the posterior ratio), χ²_baseline − χ²_fit with fixed
        floors (positive: the effect helps)."""
        if math.isfinite(self.score) and math.isfinite(self.base_score):
            return self.base_score - self.score
        return self.base_chi2 - self.chi2

    @property
    def delta_aic(self) -> float:
        """AIC_baseline − AIC_fit = Δχ² − 2 k (k = 1 fitted parameter)."""
        return self.delta_chi2 - 2.0

    @property
    def delta_bic(self) -> float:
        """BIC_baseline − BIC_fit = Δχ² − k ln n."""
        return self.delta_chi2 - math.log(max(self.n, 1))

    @property
    def null_z(self) -> float:
        """How many fit errors the fitted value lies from the value at which the candidate
        does nothing (its null; for a mis-set parameter its value in the model so far): NaN
        when either is unknown."""
        null = self.spec.null
        if null is None or not (math.isfinite(self.error) and self.error > 0 and math.isfinite(self.value)):
            return math.nan
        return abs(self.value - null) / self.error

    @property
    def selection_gain(self) -> float:
        """The score gain the forward selection and its probabilities credit. A fit whose
        score follows a parabola round its vertex (:attr:`parabola_error`) is credited its
        Δχ². A fit that is only the best of scattered evaluations is credited the gain of
        its better neighbour on the search axis (the nearest evaluation on either side, the
        null among them): a chaotic score can dip at one evaluation by 20–30 units — a
        13-condition run gained Δχ² 27 at rolling resistance 0.006 with neither neighbour
        lower than the model without it — while a real effect's minimum is wider than the
        evaluations' spacing (the same run: mill_speed_factor 0.876, truth 0.88, Δχ² 214)."""
        if self.parabola_error or len(self.fit_points) < 2 or not math.isfinite(self.base_score):
            return self.delta_chi2
        pts = sorted(self.fit_points)
        k = min(range(len(pts)), key=lambda i: pts[i][1])
        near = [pts[i][1] for i in (k - 1, k + 1) if 0 <= i < len(pts)]
        return min(self.delta_chi2, self.base_score - min(near))

    @property
    def selection_delta_bic(self) -> float:
        """:attr:`selection_gain` − k ln n: the forward selection's ΔBIC."""
        return self.selection_gain - math.log(max(self.n, 1))


@dataclass
class _JointFit:
    """The joint refit of a selected set (see :func:`diagnose`)."""

    paths: list[str]
    values: dict[str, float]
    errors: dict[str, float]
    covariance: np.ndarray
    """Covariance of the parameters (SI units, in ``paths`` order)."""
    correlation: np.ndarray
    score: _Score
    accepted: bool
    """The surrogate's vertex was at least as good as the design's best point; otherwise
    the sequential values stand."""
    evaluations: int
    note: str = ""
    curvature_resolved: bool = False
    """The design resolved the score's curvature above its jitter, so ``errors`` and
    ``covariance`` are the quadratic's (2 H⁻¹ round the design's centre, the sequential
    values), whether or not its vertex was accepted."""


@dataclass(eq=False)
class Diagnosis:
    """The result of :func:`diagnose` (SI units)."""

    model: Any
    measurements: pl.DataFrame = field(repr=False)
    baseline: Comparison = field(repr=False)
    baseline_table: pl.DataFrame = field(repr=False)
    baseline_chi2: float
    n: int
    """Scored rows (those the baseline predicts)."""
    candidates: list[CandidateResult] = field(repr=False)
    floor: float
    floors: dict[str, tuple[float, float]]
    """The definition-dependent observables' (relative, absolute) floors."""
    threshold: float
    acceptable: float
    best: CandidateResult | None
    """The claimed missing effect, or None."""
    verdict: str
    screened_comparison: Comparison | None = field(default=None, repr=False)
    """The best candidate at its screened (linear) value: the middle step of the history."""
    wall_time_s: float = 0.0
    timings: dict[str, float] = field(default_factory=dict)
    evaluations: int = 0
    """Model variants simulated (each on every condition of the table): the diagnosis's
    cost in simulator calls, the probes apart."""
    mill_runs: int = 0
    """Mill simulations those variants took (conditions × starts; drop tests apart)."""
    fits: bool = False
    """The model as given fits: no candidate is claimed and every discrepancy scale the
    baseline needs is plausible (:mod:`pmill_rs.discrepancy`)."""
    claimed: list[Claim] = field(default_factory=list)
    """What is claimed missing, as (effect, parameter path, value, error) records; empty
    when nothing is."""
    discrepancy: _disc.Fit | None = field(default=None, repr=False)
    """The baseline's fitted discrepancy (None with fixed floors)."""
    ensembles: dict[Any, EnsembleInfo] = field(default_factory=dict, repr=False)
    """The probe of each mill condition's starts, by (n_balls, rpm, restitution_preset,
    counting_rule)."""
    ensemble: dict[tuple[int, float, float], int] = field(default_factory=dict)
    """Starts each multistable condition was predicted from (the others: one)."""
    plausible: float = 5.0
    outside_catalog: bool = False
    """The misfit is more than the discrepancy and no candidate explains it, or the camera
    tracks show a force no catalog effect makes (:attr:`tracks_uncatalogued`)."""
    nearest: str | None = None
    """Outside the catalog, the catalog candidate nearest the data (the verdict gives its
    fitted value ± error): round 0's best refined candidate by ΔBIC, or the first of the set
    refused as a whole (a claim the tracks or the plain χ² overrule); None otherwise."""
    tracks_terms: dict[str, tuple[float, float]] | None = None
    """With ``tracks``, the terms the weak-form regression of the camera tracks selected
    (:func:`pmill_rs.tracks.regress`): term -> (coefficient, standard error), SI units (empty:
    no term); None without tracks."""
    measured: Any = None
    """With ``tracks``, an effect the camera tracks measured on their own before the rounds
    (:class:`pmill_rs.diagnosis.measured.Measured`; the first of :attr:`claimed` unless the
    mill rows refused it, :attr:`Measured.refused`); None otherwise. When it is claimed,
    :attr:`baseline` and every round are of the model with it, and :attr:`model` is the
    model as given."""
    partners: list[Any] = field(default_factory=list)
    """How the partners each claim might have widen its error
    (:class:`pmill_rs.diagnosis.partners.PartnerShare`: the conditional error, each partner's
    weight and the shift it would make); empty for a claim no later round screened on top of."""
    alternatives: list[str] = field(default_factory=list)
    """Candidates the data do not tell apart from the claim ("A or B": the claim or one of
    these), best first; with two or more claimed, each member's in the members' order (the
    verdict says which member each is an alternative to); empty when the claim is decisive
    or nothing is claimed."""
    robustness: list[Any] = field(default_factory=list, repr=False)
    """The robustness stage's records of the candidates it tested, every round in order
    (:class:`pmill_rs.diagnosis.robustness.Robustness`)."""
    selected: list[CandidateResult] = field(default_factory=list, repr=False)
    """The forward selection's choices, in order (their one-parameter fits)."""
    alternative: list[CandidateResult] = field(default_factory=list, repr=False)
    """With ``select=True``, the choices of the path not taken: when round 0 was a near
    tie (the runner-up within :data:`ALTERNATIVE_GAP` × ``threshold`` of the leader), the
    selection was followed from the runner-up too, and its sets entered the
    probabilities; empty otherwise."""
    rounds: list[list[CandidateResult]] = field(default_factory=list, repr=False)
    """Every round's candidates (round 0 is :attr:`candidates`)."""
    joint: _JointFit | None = field(default=None, repr=False)
    """The joint refit of the selected set (two or more)."""
    path_steps: list[tuple[str, Comparison, float]] = field(default_factory=list, repr=False)
    """(label, comparison, score S) of baseline → + A → + A + B → joint refit."""
    separating: pl.DataFrame | None = field(default=None, repr=False)
    """With ``select=True``, the drop tests that would tell the most probable set from the
    runner-up (:func:`_separating_tests`: ``observable``, ``surface``, ``impact_speed``,
    ``top``, ``runner_up``, ``sigma``, ``z``), most separating first: what to measure to
    decide when P < :data:`DECISIVE`, or to check a claim that is; None without a fitted
    runner-up."""
    probabilities: pl.DataFrame | None = field(default=None, repr=False)
    """One row per candidate set considered ("nothing missing" included): ``set``,
    ``members``, ``k``, ``score``, ``bic``, ``delta_bic`` (against nothing missing),
    ``probability`` (BIC weights with a multiplicity prior, summing to 1; see
    :func:`_probabilities`), ``source`` (``fit``, ``screened``: the linear screening's Δχ²,
    ``joint``), most probable first."""
    settings: DiagnoseSettings | None = field(default=None, repr=False)
    """The settings the diagnosis ran with (the report's "Settings" section)."""
    run: RunOptions | None = field(default=None, repr=False)
    """How its simulations ran (revolutions, warmup, workers: the report's "Settings")."""

    @property
    def path(self) -> pl.DataFrame:
        """The selection path, baseline → + A → + A + B (→ joint refit): ``step``,
        ``version``, ``score`` (S, lower is better), ``chi2_dof`` (plain, of the comparison)
        and ``nrmse``, the error falling at each step."""
        rows = []
        for i, (lbl, comp, sc) in enumerate(self.path_steps):
            rows.append(
                {
                    "step": i,
                    "version": lbl,
                    "score": float(sc),
                    "chi2_dof": comp.chi2_dof,
                    "nrmse": comp.nrmse,
                }
            )
        return pl.DataFrame(
            rows,
            schema={
                "step": pl.Int64,
                "version": pl.Utf8,
                "score": pl.Float64,
                "chi2_dof": pl.Float64,
                "nrmse": pl.Float64,
            },
        )

    @property
    def tracks_uncatalogued(self) -> dict[str, tuple[float, float]]:
        """The :attr:`tracks_terms` no catalog effect makes (:func:`pmill_rs.tracks.uncatalogued`):
        forces outside the catalog."""
        from ..tracks import uncatalogued

        return uncatalogued(self.tracks_terms or {})

    @property
    def multistable(self) -> list[EnsembleInfo]:
        """Conditions whose probe starts split into regimes."""
        return [e for e in self.ensembles.values() if e.multistable]

    @property
    def baseline_dof(self) -> int:
        return self.n

    @property
    def baseline_chi2_dof(self) -> float:
        return self.baseline_chi2 / self.n if self.n else math.nan

    @property
    def fitted_model(self) -> Any:
        """The model with every claim at its fitted value (None without a claim)."""
        if not self.claimed:
            return None
        return set_params(self.model, {c.path: c.value for c in self.claimed})

    @property
    def unexplained(self) -> dict[str, float]:
        """What misfit remains: χ², dof, χ²/dof and the excess χ² − dof of the best refined
        candidate (or the baseline without one), and the fraction of the baseline's excess
        it removed."""
        best = self.best or self._best_refined()
        chi2, dof = (best.chi2, best.dof) if best else (self.baseline_chi2, self.n)
        base_excess = self.baseline_chi2 - self.n
        frac = (self.baseline_chi2 - chi2) / base_excess if base_excess > 0 else math.nan
        return {
            "chi2": chi2,
            "dof": float(dof),
            "chi2_dof": chi2 / dof if dof else math.nan,
            "excess": chi2 - dof,
            "explained_fraction": frac,
        }

    def _best_refined(self) -> CandidateResult | None:
        ref = [c for c in self.candidates if c.refined and math.isfinite(c.chi2)]
        return max(ref, key=lambda c: c.delta_bic) if ref else None

    @property
    def ranking(self) -> pl.DataFrame:
        """One row per candidate, best first: refined candidates by ΔBIC, then the others by
        their screened Δχ². Columns: ``rank``, ``effect``, ``param``, ``linear_value``,
        ``linear_error``, ``linear_delta_chi2``, ``probe`` (the parameter value whose secant the
        screening read), ``refined``, ``value``, ``error``,
        ``chi2``, ``dof``, ``chi2_dof``, ``delta_chi2``, ``delta_aic``, ``delta_bic``,
        ``fixes``, ``worsens``, ``note``."""
        rows = []
        for i, c in enumerate(self.ordered()):
            fx, wo = self.fixes_worsens(c)
            rows.append(
                {
                    "rank": i + 1,
                    "effect": c.effect,
                    "param": c.path,
                    "linear_value": c.linear_value,
                    "linear_error": c.linear_error,
                    "linear_delta_chi2": c.linear_delta_chi2,
                    "probe": c.probe,
                    "refined": c.refined,
                    "value": c.value,
                    "error": c.error,
                    "chi2": c.chi2,
                    "dof": c.dof,
                    "chi2_dof": c.chi2_dof,
                    "delta_chi2": c.delta_chi2 if c.refined else math.nan,
                    "delta_aic": c.delta_aic if c.refined else math.nan,
                    "delta_bic": c.delta_bic if c.refined else math.nan,
                    "fixes": ", ".join(fx),
                    "worsens": ", ".join(wo),
                    "note": c.note,
                }
            )
        return pl.DataFrame(rows)

    def ordered(self) -> list[CandidateResult]:
        ref = sorted(
            (c for c in self.candidates if c.refined),
            key=lambda c: -(c.delta_bic if math.isfinite(c.chi2) else -math.inf),
        )
        rest = sorted(
            (c for c in self.candidates if not c.refined),
            key=lambda c: -np.nan_to_num(c.linear_delta_chi2, nan=-1.0),
        )
        return ref + rest

    def rank_of(self, effect: str) -> int:
        """1-based rank of ``effect`` in :attr:`ranking`."""
        for i, c in enumerate(self.ordered()):
            if c.effect == effect:
                return i + 1
        raise KeyError(effect)

    def candidate(self, effect: str) -> CandidateResult:
        for c in self.candidates:
            if c.effect == effect:
                return c
        raise KeyError(f"no candidate {effect!r} (have: {', '.join(c.effect for c in self.candidates)})")

    def by_observable(self, c: CandidateResult | None = None, *, plain: bool = False) -> pl.DataFrame:
        """χ² per observable (with the discrepancy term; ``plain``: without it, measurement
        and simulation σ only): baseline, and with candidate ``c`` fitted."""
        z = "z" if plain else "z_eff"
        scored = self._scored
        base_z = _z_by_observable(self.baseline_table, scored, z, None)
        base = pl.DataFrame(
            {
                "observable": list(base_z),
                "chi2_baseline": [_exact.sum_sq(v for v in zs if v is not None) for zs in base_z.values()],
                "n": [len(zs) for zs in base_z.values()],
            },
            schema={"observable": pl.Utf8, "chi2_baseline": pl.Float64, "n": pl.UInt32},
        )
        if c is None or c.table is None:
            return base
        fit_z = _z_by_observable(c.table, scored, z, 5.0)
        fit = pl.DataFrame(
            {
                "observable": list(fit_z),
                "chi2_fit": [_exact.sum_sq(v for v in zs if v is not None) for zs in fit_z.values()],
            },
            schema={"observable": pl.Utf8, "chi2_fit": pl.Float64},
        )
        return base.join(fit, on="observable", how="left", maintain_order="left")

    @property
    def _scored(self) -> list[int]:
        return self.baseline_table.filter(pl.col("used"))["row"].to_list()

    def fixes_worsens(self, c: CandidateResult) -> tuple[list[str], list[str]]:
        """Observables (and mill / drop-test condition groups) whose χ² the fitted candidate
        lowers by at least a third and by more than 4 (fixes), or raises by more than a half
        and by more than 4 (worsens). With the estimated discrepancy the yardstick is the
        plain χ² (measurement and simulation σ), since each fit has its own discrepancy
        scales and a baseline's inflated scale would hide what the candidate fixes."""
        if c.table is None:
            return [], []
        fixes, worse = [], []
        for r in self.by_observable(c, plain=self.discrepancy is not None).iter_rows(named=True):
            b, f = r["chi2_baseline"], r["chi2_fit"]
            if f is None:
                continue
            if b - f > 4 and f < b * 2 / 3:
                fixes.append(r["observable"])
            elif f - b > 4 and f > 1.5 * b:
                worse.append(r["observable"])
        return fixes, worse

    def history(self) -> pl.DataFrame:
        """The score history (plain χ² of :func:`pmill_rs.comparison.compare`): baseline → with
        the chosen effect at its screened value → recalibrated (the full fit)."""
        entries: list[tuple[str, Comparison]] = [("baseline", self.baseline)]
        best = self.best or self._best_refined()
        if best is not None and self.screened_comparison is not None:
            entries.append((f"+ {best.effect} (screened)", self.screened_comparison))
        if best is not None and best.comparison is not None:
            entries.append((f"+ {best.effect} (recalibrated)", best.comparison))
        return history(entries)

    def to_dict(self) -> dict[str, Any]:
        """The result as plain data (what ``pmill diagnose --json`` prints, less the wall
        time): the verdict, whether the model fits or the data lie outside the catalog (and the
        nearest candidate then), the claims, the camera tracks' terms, the ranking, the
        probabilities, the separating drop tests, the baseline's χ²/dof and the number of
        model variants simulated. The same
        data and settings give the same dict on every machine, bit for bit."""

        def rows(df: pl.DataFrame | None) -> list[dict[str, Any]] | None:
            return None if df is None else [dict(r) for r in df.iter_rows(named=True)]

        return {
            "verdict": self.verdict,
            "fits": self.fits,
            "outside_catalog": self.outside_catalog,
            "nearest": self.nearest,
            "claimed": [
                {"effect": c.effect, "path": c.path, "value": c.value, "error": c.error, "kind": c.kind}
                for c in self.claimed
            ],
            "tracks_terms": (
                {t: [c, e] for t, (c, e) in self.tracks_terms.items()}
                if self.tracks_terms is not None
                else None
            ),
            "ranking": rows(self.ranking),
            "probabilities": rows(self.probabilities.drop("members"))
            if self.probabilities is not None
            else None,
            "separating": rows(self.separating),
            "baseline_chi2_dof": self.baseline_chi2_dof,
            "model_variants": self.evaluations,
            "alternatives": list(self.alternatives),
            "robustness": [r.to_dict() for r in self.robustness],
            "partners": [p.to_dict() for p in self.partners],
            "measured": self.measured.to_dict() if self.measured is not None else None,
        }

    def summary(self) -> str:
        """The verdict and ranking as text."""
        return _report.summary(self)

    def __str__(self) -> str:
        return self.summary()

    @staticmethod
    def discrepancy_text(f: _disc.Fit) -> str:
        """The fitted discrepancy scales beside their prior centres τ0, as text."""
        return _report.discrepancy_text(f)

    def plot_signatures(self, path: str | Path | None = None, *, k: int | None = None) -> Any:
        """One panel per candidate (best first, ``k`` of them): the baseline's residual
        pattern z (black, in σ_eff) beside the change the candidate's signature predicts at
        its fitted (or screened) value, in the same units (colour), over the scored rows
        grouped by observable."""
        return _report.plot_signatures(self, path, k=k)

    def plot_fits(self, path: str | Path | None = None) -> Any:
        """χ² (with the floor) against the parameter for every refined candidate."""
        return _report.plot_fits(self, path)

    def report(self, directory: str | Path, *, title: str = "Diagnosis: which effect is missing?") -> Path:
        """Write ``diagnosis.md`` (verdict, settings, ranking table, per-observable χ² of the
        best candidates, error history), ``figures/signatures.png``, ``figures/fits.png``,
        ``figures/error_history.png``, ``ranking.csv`` and ``history.csv`` in
        ``directory``, plus the recalibrated comparison's own report under
        ``recalibrated/``. Returns the path of ``diagnosis.md``."""
        return _report.write_report(self, directory, title=title)


def _z_by_observable(
    table: pl.DataFrame, scored: list[int], z: str, fill: float | None
) -> dict[str, list[float | None]]:
    """The ``z`` column of the ``scored`` rows of ``table`` by observable (first-seen order;
    nulls replaced by ``fill`` unless it is None): the pieces of :meth:`Diagnosis.by_observable`'s
    χ², summed exactly rounded (:mod:`pmill_rs._exact`) rather than by polars."""
    sub = table.filter(pl.col("row").is_in(scored))
    out: dict[str, list[float | None]] = {}
    for o, v in zip(sub["observable"].to_list(), sub[z].to_list()):
        out.setdefault(o, []).append(fill if v is None else v)
    return out
